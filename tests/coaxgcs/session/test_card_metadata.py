"""The card's metadata record, as ``coaxgcs fly`` and the console write it into real MCAP logs."""

from __future__ import annotations

import json
from pathlib import Path

from coaxgcs.config import CONFIG_DIR, load_airframe, load_controller
from coaxgcs.link.protocol import LinkConfig
from coaxgcs.link.runner import LinkRunner
from coaxgcs.recorder.repair import summarize
from coaxgcs.recorder.writer import Recorder
from coaxgcs.session.card import load_card
from coaxgcs.session.flight import card_metadata
from replay.schema import META_CARD

SHORT = CONFIG_DIR / "cards" / "short-roll-step.toml"


def test_card_metadata_reads_back_from_a_log_with_the_file_text_and_exact_rates(
    tmp_path: Path,
) -> None:
    card = load_card(SHORT)
    log = tmp_path / "meta.mcap"
    recorder = Recorder(log)
    recorder.add_metadata(META_CARD, card_metadata(card, SHORT))
    recorder.close()
    meta = summarize(log).metadata[META_CARD]
    assert meta["card_toml"] == SHORT.read_text()
    assert meta["path"] == str(SHORT) and meta["name"] == "short-roll-step"
    assert meta["mode"] == "offboard" and meta["disturbance"] == card.disturbance.kind
    assert float(meta["telemetry_rate_hz"]) == card.telemetry_rate_hz == 100.0
    assert float(meta["reference_rate_hz"]) == card.reference_rate_hz
    assert json.loads(meta["card_json"])["roll"][0]["duration_s"] == 1.5


def test_a_card_file_gone_since_loading_leaves_the_text_empty(tmp_path: Path) -> None:
    path = tmp_path / "gone.toml"
    path.write_text(SHORT.read_text())
    card = load_card(path)
    path.unlink()
    meta = card_metadata(card, path)
    assert meta["card_toml"] == "" and meta["name"] == "short-roll-step"


def test_the_console_writes_the_same_card_record_as_fly(tmp_path: Path) -> None:
    import dataclasses

    from coaxgcs.console.card_run import CardRun

    card = dataclasses.replace(load_card(SHORT), mode="onboard")  # no off-board loop to build
    link = LinkRunner("udpin:127.0.0.1:14550", link_config=LinkConfig(intervals_hz={}))
    run = CardRun(
        link,
        card,
        str(SHORT),
        log_path=tmp_path / "console-card.mcap",
        airframe=load_airframe(),
        controller_config=load_controller(),
        on_mark=lambda _m: None,
        on_reference=lambda *_a: None,
        on_done=lambda _r: None,
    )  # never started: only its log's metadata is looked at
    run.recorder.close()
    meta = summarize(tmp_path / "console-card.mcap").metadata[META_CARD]
    assert meta == card_metadata(card, SHORT)
