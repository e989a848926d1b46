"""The streams of an MCAP log whose topics the analysis read only in part, decoded when used.

Figure 9 and the step analysis need a handful of fields; the off-board loop's cycle alone has
about forty, two thirds of a log's bytes. :func:`replay.mcap_log.load_mcap` therefore decodes
only the fields its columns need, and :attr:`FlightLog.streams` (every numeric signal, for
rerun, CSV and sysid) is this mapping: topics decoded in full are held at once, the others are
read from the file, all of them in one pass, the first time one of them is looked up. The file
is the one ``load`` read; it is read again only at that first look-up.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping
from pathlib import Path

import numpy as np

from replay.flightlog import Clock, FloatArray, Stream
from replay.mcap_decode import Topic


def vehicle_times(topic: Topic, clock: Clock) -> FloatArray:
    """The topic's own ``vehicle_time_s`` where it has one, else its receive time mapped."""
    vt = topic.columns.get("vehicle_time_s")
    if vt is not None and bool(np.isfinite(vt).all()):
        return vt
    mapped = clock(topic.log_time_s)
    return mapped if vt is None else np.where(np.isfinite(vt), vt, mapped)


def stream_of(topic: Topic, clock: Clock, origin: float) -> Stream:
    """The topic as a :class:`Stream` on the log's time origin (its own vehicle-time column
    becomes the stream's time, shifted in place: the topic is not used afterwards)."""
    t = vehicle_times(topic, clock)
    if t is topic.columns.get("vehicle_time_s"):
        t -= origin
    else:
        t = t - origin
    cols = {k: v for k, v in topic.columns.items() if k != "vehicle_time_s"}
    return Stream(topic.name, t, cols)


class McapStreams(Mapping[str, Stream]):
    """Every numeric stream of an MCAP log: ``held`` ones at once, the ``deferred`` topics
    (decoded in part by the analysis) read in full from ``path`` at their first look-up."""

    def __init__(
        self,
        path: Path,
        names: Iterable[str],
        held: Mapping[str, Stream],
        deferred: Iterable[str],
        clock: Clock,
        origin: float,
    ) -> None:
        self.path = path
        self.names = tuple(names)
        self.held = dict(held)
        self.deferred = frozenset(deferred)
        self.clock = clock
        self.origin = origin
        self.loaded: dict[str, Stream] | None = None

    def __getitem__(self, name: str) -> Stream:
        if name in self.held:
            return self.held[name]
        if name not in self.deferred:
            raise KeyError(name)
        if self.loaded is None:
            self.loaded = self._read()
        return self.loaded[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self.names)

    def __len__(self) -> int:
        return len(self.names)

    def __contains__(self, name: object) -> bool:
        return name in self.held or name in self.deferred

    def _read(self) -> dict[str, Stream]:
        from replay.mcap_reader import read_mcap

        content = read_mcap(self.path, sorted(self.deferred), text_topics=())
        out: dict[str, Stream] = {}
        for name in self.deferred:
            topic = content.topics.get(name)
            if topic is None:  # the file changed since it was loaded
                topic = Topic(name, "", np.zeros(0), {})
            out[name] = stream_of(topic, self.clock, self.origin)
        return out
