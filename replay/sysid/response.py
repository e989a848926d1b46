"""Frequency response from input to rate by Welch's cross-spectral method, with coherence.

Per segment ``scipy.signal.csd`` / ``welch`` with a Hann window and 50 % overlap (the usual pair:
Hann's side lobes are low and at 50 % overlap the averages are nearly independent), each window
detrended linearly (a rate under an integrating plant drifts within a window). The window is
chosen once per axis: a third of the longest segment, i.e. five averages at that overlap. The
trade: fewer averages bias the coherence up and scatter the estimate, a shorter window starts
the band higher, where inertia and lag are harder to tell apart (on the SITL at 0.7x inertia a
quarter gave inertia 6-8 % low, a third within 2 %). Segments shorter than a window are left
out.
The spectra of every segment are summed weighted by their number of averages, then
``H = G_uy / G_uu`` (the H1 estimate: unbiased by output noise) and
``coherence = |G_uy|² / (G_uu G_yy)``. (The reference as an instrument, ``G_ry / G_ru``, was
tried against closed-loop bias and was worse on the SITL: inertia 7-17 % off against 1-2 %.)
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy import signal

from replay.flightlog import FloatArray
from replay.sysid.errors import SysidError
from replay.sysid.model import ComplexArray
from replay.sysid.signals import SegmentSignals

#: The band to fit: coherence at least this.
COHERENCE_MIN = 0.6
#: The band's upper end as a share of the sample rate: above a fifth of it the sampled log
#: departs from the continuous model by more than 2 % (aliasing of the held input).
MAX_SHARE_OF_RATE = 0.2
#: Lowest bins left out, in bins: a Hann window's main lobe carries the trend into them.
LOW_BINS_SKIPPED = 2
#: Input standard deviation (after removing a line) below which there is no excitation.
MIN_INPUT_STD = 1e-4
OVERLAP = 0.5


@dataclass(frozen=True)
class FrequencyResponse:
    """A measured frequency response: ``h`` at ``f_hz`` with its ``coherence``."""

    f_hz: FloatArray
    h: ComplexArray
    coherence: FloatArray
    window_s: float
    averages: int
    segments_used: tuple[str, ...]
    sample_rate_hz: float
    #: The highest frequency the segments used are meant to excite (see Segment).
    excited_to_hz: float = float("inf")

    @property
    def band(self) -> NDArray[np.bool_]:
        """Mask of the frequencies to fit: coherence at least :data:`COHERENCE_MIN`, above the
        window's first :data:`LOW_BINS_SKIPPED` bins, below :data:`MAX_SHARE_OF_RATE` of
        the sample rate and within the band the segments excite."""
        return np.asarray(
            (self.coherence >= COHERENCE_MIN)
            & (self.f_hz > (LOW_BINS_SKIPPED + 0.5) / self.window_s)
            & (self.f_hz <= MAX_SHARE_OF_RATE * self.sample_rate_hz)
            & (self.f_hz <= self.excited_to_hz)
            & np.isfinite(self.h),
            dtype=bool,
        )


def _detrended_std(x: FloatArray) -> float:
    return float(np.std(signal.detrend(x, type="linear")))


def check_excitation(sig: SegmentSignals) -> None:
    """Refuse a segment whose input does not move."""
    std = _detrended_std(sig.u)
    if not std > MIN_INPUT_STD:
        raise SysidError(
            f"{sig.segment.label}: no excitation in the input ({sig.input_source}: "
            f"std {std:.2g} after removing a line, expected more than {MIN_INPUT_STD:g})"
        )


def window_samples(pieces: Sequence[SegmentSignals]) -> int:
    """Samples per Welch window for these segments (see the module docstring)."""
    longest = max(p.u.size for p in pieces)
    return min(max(16, longest // 3), longest)


@dataclass(frozen=True)
class SegmentSpectra:
    """One segment's Welch spectra, each already multiplied by its number of averages."""

    label: str
    f_hz: FloatArray
    guu: FloatArray
    gyy: FloatArray
    guy: ComplexArray
    averages: int
    high_frequency_hz: float
    window_s: float
    sample_rate_hz: float


def segment_spectra(pieces: Sequence[SegmentSignals], n: int) -> list[SegmentSpectra]:
    """The spectra of every piece at least ``n`` samples long (``n``-sample Hann windows)."""
    out = []
    for p in pieces:
        if p.u.size < n:
            continue
        fs = 1.0 / p.period_s
        noverlap = int(n * OVERLAP)
        k = 1 + (p.u.size - n) // (n - noverlap)
        kw: dict[str, Any] = {
            "fs": fs, "nperseg": n, "noverlap": noverlap, "window": "hann", "detrend": "linear"
        }  # fmt: skip
        f, puu = signal.welch(p.u, **kw)
        _, pyy = signal.welch(p.y, **kw)
        _, puy = signal.csd(p.u, p.y, **kw)
        out.append(
            SegmentSpectra(
                p.segment.label,
                np.asarray(f),
                k * puu,
                k * pyy,
                k * puy,
                k,
                p.segment.high_frequency_hz,
                n / fs,
                fs,
            )
        )
    return out


def combine(spectra: Sequence[SegmentSpectra]) -> FrequencyResponse:
    """Sum the segments' spectra; ``H = G_uy / G_uu`` and the coherence of the sums."""
    if not spectra:
        raise SysidError("no segment as long as the Welch window")
    guu = np.sum([s.guu for s in spectra], axis=0)
    gyy = np.sum([s.gyy for s in spectra], axis=0)
    guy = np.sum([s.guy for s in spectra], axis=0)
    with np.errstate(divide="ignore", invalid="ignore"):
        h = guy / guu
        coh = np.abs(guy) ** 2 / (guu * gyy)
    first = spectra[0]
    return FrequencyResponse(
        first.f_hz,
        np.asarray(h),
        np.asarray(np.nan_to_num(np.clip(coh, 0.0, 1.0))),
        first.window_s,
        sum(s.averages for s in spectra),
        tuple(s.label for s in spectra),
        first.sample_rate_hz,
        max(s.high_frequency_hz for s in spectra),
    )


def estimate(pieces: Sequence[SegmentSignals], nperseg: int | None = None) -> FrequencyResponse:
    """The summed Welch estimate over ``pieces`` (segments of one axis and one sample period)."""
    if not pieces:
        raise SysidError("no segment to estimate a frequency response from")
    n = nperseg or window_samples(pieces)
    spectra = segment_spectra(pieces, n)
    if not spectra:
        raise SysidError(f"every segment is shorter than the {n}-sample window")
    return combine(spectra)
