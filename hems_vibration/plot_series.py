"""Plottable series of a stream: anti-aliased decimation on the absolute sample index.

A SignalBlock interleaves samples and channels, so a plot tool gets one point
per block from it. The graph therefore also publishes *series*: one point per
message at a plot rate (:func:`hems_vibration.nodes.common.subject_plot_topic`,
:func:`~hems_vibration.nodes.common.floor_plot_topic`). This module is their
numerical core (no ROS):

* :class:`Decimator` -- a streaming anti-aliased decimator by an integer factor
  ``q``: the 8th-order Chebyshev type I low-pass of ``scipy.signal.decimate``
  (0.05 dB ripple, cut-off at 0.8 x the new Nyquist frequency), run with its state
  carried from block to block, then the samples whose *absolute* index is a
  multiple of ``q`` are kept. Where the blocks fall does not matter: the output is
  the one filter run over the whole record, sampled at fixed indices.
* :func:`decimation_factor` -- the integer ``q`` of a plot rate, or an InputError
  naming the parameter when the rate does not divide the sample rate.
* :func:`instants` -- the absolute sample indices of the plot points in a span
  (shared with the rating series of :class:`hems_vibration.graph_core.rater_bank.RaterBank`,
  which samples the rater's own running rms and a_w there).

Decimation delay: the IIR low-pass is causal; its group delay at low
frequencies is :func:`group_delay_s` (24 ms at q = 10, 1 kHz). A point is
stamped with the time of its sample (not shifted by the delay): the series
equals ``sosfilt`` of the whole record taken at those samples, which is what the
tests compare.

Start and gaps: the filter starts in the steady state of the first sample (an
offset such as 1 g then gives no start-up ringing; scipy's ``decimate`` starts
from rest, the same for a record starting at 0). A gap in the sample index
(lost blocks) restarts it the same way at the first sample after the gap: the
filter never bridges lost data, and no point is made inside a gap.

Alias rejection: a component at ``f`` folds into the pass band ``[0, 0.8 f_N]``
(``f_N`` = plot rate / 2) only from ``f >= 1.2 f_N``, where the low-pass
attenuates by at least :data:`ALIAS_REJECTION_DB` (40 dB; measured 41.6 dB at q = 20,
42.1 dB at q = 10, 44.0 dB at q = 5; over 66 dB from 1.6 f_N).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from fractions import Fraction

import numpy as np

from hems_vibration import disk_cache
from hems_vibration.errors import InputError
from hems_vibration.weighting import sosfilt_rows, unit_steady_state_zi

#: order and pass-band ripple (dB) of the anti-aliasing low-pass (those of scipy.signal.decimate)
ORDER = 8
RIPPLE_DB = 0.05
#: cut-off as a fraction of the new Nyquist frequency
CUTOFF = 0.8
#: guaranteed attenuation (dB) of every component that folds into the pass band (f >= 1.2 f_N)
ALIAS_REJECTION_DB = 40.0


def antialias_sos(q: int) -> np.ndarray:
    """SOS of the anti-aliasing low-pass for decimation by ``q`` (as ``scipy.signal.decimate``'s IIR)."""
    if q < 1:
        raise ValueError(f"decimation factor must be >= 1, got {q}")
    return _antialias_kept(int(q)).copy()


@functools.lru_cache(maxsize=16)
def _antialias_kept(q: int) -> np.ndarray:
    """The design of :func:`antialias_sos`, kept on disk (the pickle is bit-identical) and in memory."""
    def design() -> np.ndarray:
        # imported on use: importing scipy.signal takes more than a second, most of a node's
        # time to its first plot point
        from scipy import signal

        return signal.cheby1(ORDER, RIPPLE_DB, CUTOFF / q, output="sos")
    key = disk_cache.content_key((__name__,), f"{ORDER} {RIPPLE_DB!r} {CUTOFF!r} {q}".encode())
    return disk_cache.cached(f"antialias_q{q}", key, disk_cache.cache_dir(), design,
                             lambda sos: isinstance(sos, np.ndarray) and sos.ndim == 2 and sos.shape[1] == 6)


def group_delay_s(q: int, sample_rate_hz: float) -> float:
    """Group delay of the low-pass at 0 Hz (s): what a slow feature lags in a series."""
    if q == 1:
        return 0.0
    # -dphase/domega near 0 from the sections themselves (sos2tf of an 8th-order filter is ill-conditioned)
    from scipy import signal

    w = np.array([1e-5, 2e-5])  # rad/sample
    _w, h = signal.sosfreqz(antialias_sos(q), worN=w)
    phase = np.unwrap(np.angle(h))
    return float(-(phase[1] - phase[0]) / (w[1] - w[0])) / sample_rate_hz


def decimation_factor(sample_rate_hz: float, rate_hz: float, what: str = "plot_rate_hz") -> int:
    """``sample_rate_hz / rate_hz`` as an integer; InputError naming ``what`` when it is not one.

    Exact in rational arithmetic (1000 / 100 is 10, 1024 / 100 is refused), so the
    points fall on fixed sample indices.
    """
    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InputError(f"{what} = {rate_hz!r}: must be a positive rate, Hz")
    q = Fraction(sample_rate_hz) / Fraction(rate_hz)
    if q.denominator != 1 or q < 1:
        divisors = [d for d in range(1, 101) if Fraction(sample_rate_hz) / d == int(Fraction(sample_rate_hz) / d)]
        hint = ", ".join(f"{float(Fraction(sample_rate_hz) / d):g}" for d in divisors[:8])
        raise InputError(f"{what} = {rate_hz:g} Hz does not divide the sample rate {sample_rate_hz:g} Hz "
                         f"into whole samples (sample rate / {what} = {float(q):g}); e.g. {hint} Hz would")
    return int(q)


def sample_times_ns(stream_start_ns: int, indices: np.ndarray, sample_rate_hz: float) -> list[int]:
    """:func:`~hems_vibration.signal_block.sample_time_ns` of many sample indices (same values).

    A rate that divides 1e9 ns (1 kHz, 2 kHz, 500 Hz ...) is a whole number of ns per sample:
    exact integer arithmetic, one int64 product for every point while the times fit in it
    (a point costs less than its publish).
    """
    from hems_vibration.signal_block import NS_PER_S, sample_time_ns

    p, q = float(sample_rate_hz).as_integer_ratio()   # the rate's exact value (a Fraction costs ~10 us)
    ns, rem = divmod(NS_PER_S * q, p) if p > 0 else (0, 1)
    idx = np.asarray(indices, dtype=np.int64)
    if rem == 0:
        start = int(stream_start_ns)
        top = int(idx.max()) * ns if idx.size else 0
        if idx.size and 0 <= int(idx.min()) and max(abs(start), abs(start + top)) < 2 ** 62:
            return (start + idx * ns).tolist()   # in int64, exactly: no element-wise Python products
        return [start + int(i) * ns for i in idx.tolist()]
    return [sample_time_ns(stream_start_ns, int(i), sample_rate_hz) for i in idx.tolist()]


def instants(first_index: int, n: int, q: int) -> np.ndarray:
    """Absolute sample indices ``i`` in ``[first_index, first_index + n)`` with ``i % q == 0``."""
    off = (-int(first_index)) % q
    return np.arange(int(first_index) + off, int(first_index) + int(n), q, dtype=np.int64)


class Decimator:
    """Streaming anti-aliased decimation by ``q`` of ``n_channels`` channels (see the module doc).

    :meth:`feed` takes a block ``[samples x channels]`` with the absolute index of its
    first sample and returns the points it completes: their absolute sample indices
    and values ``[points x channels]``. Not thread-safe.
    """

    def __init__(self, q: int, n_channels: int) -> None:
        self.q = int(q)
        self.n_channels = int(n_channels)
        self.sos = antialias_sos(self.q)
        self._zi_unit = unit_steady_state_zi(self.sos)  # steady state of a unit input, (sections, 2)
        self._zi: np.ndarray | None = None
        self.next_index: int | None = None
        self.restarts = 0  # filter starts (1 + gaps bridged by a restart)

    def feed(self, first_index: int, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x = np.asarray(x, dtype=float)
        if x.ndim == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != self.n_channels:
            raise InputError(f"decimator: block of shape {x.shape}, expected [samples x {self.n_channels}]")
        m = len(x)
        if m == 0:
            return np.zeros(0, dtype=np.int64), np.zeros((0, self.n_channels))
        if self.next_index is None or first_index != self.next_index:
            # first block, or lost samples before this one: never filter across the hole
            self._zi = self._zi_unit[None, :, :] * x[0][:, None, None]  # (channels, sections, 2)
            self.restarts += 1
        self.next_index = int(first_index) + m
        idx = instants(first_index, m, self.q)
        if self.q == 1:
            return idx, x[idx - int(first_index)]
        # the compiled cascade without sosfilt's per-call checks and axis moves (more than the
        # filtering of a 50-sample block); the same arithmetic. A copy always: filtered in place, and
        # the transpose of a one-sample block is already contiguous (a view of the caller's data)
        yt = np.array(x.T, order="C")
        sosfilt_rows(self.sos, yt, self._zi)
        return idx, yt[:, idx - int(first_index)].T


@dataclass(frozen=True)
class MetricPoint:
    """A rating series point: the rater's values just after sample ``sample_index``.

    ``running_rms``: exponential running rms, tau = 1 s (ISO 2631-1 Eq. 3), m/s^2;
    ``aw``: a_w of the exposure so far, m/s^2 (both weighted, times k).
    ``stamp_ns``: data time of the sample.
    """

    sample_index: int
    stamp_ns: int
    running_rms: float
    aw: float


AXES = ("x", "y", "z")


def axis_of(channel: str) -> tuple[str, int] | None:
    """``(point, axis index 0/1/2)`` of a channel named ``<point>.<x|y|z>[:<kind>]``; None for any other.

    ``1L.z:acc`` -> ``("1L", 2)``, ``seat.z:acc`` -> ``("seat", 2)``; a rotation or an
    unnamed channel (``a``) is not an axis of a Vector3 point.
    """
    name = channel.split(":", 1)[0]
    point, dot, axis = name.rpartition(".")
    if not dot or not point or axis not in AXES:
        return None
    return point, AXES.index(axis)


def vector_groups(channels: tuple[str, ...] | list[str]) -> dict[str, tuple[tuple[int, int], ...]]:
    """point -> ((column, axis), ...) of the channels that are axes of a point, in channel order.

    Two channels on the same axis of one point are an error (one Vector3 cannot hold both).
    """
    out: dict[str, list[tuple[int, int]]] = {}
    for col, ch in enumerate(channels):
        pa = axis_of(ch)
        if pa is None:
            continue
        group = out.setdefault(pa[0], [])
        if any(a == pa[1] for _c, a in group):
            raise InputError(f"channels {list(channels)!r}: two channels on axis {AXES[pa[1]]} of point {pa[0]!r}")
        group.append((col, pa[1]))
    return {p: tuple(g) for p, g in out.items()}


def as_vectors(values: np.ndarray, group: tuple[tuple[int, int], ...]) -> np.ndarray:
    """``[points x 3]`` x/y/z of one point from ``values`` ``[points x channels]``; NaN on axes it lacks."""
    out = np.full((len(values), 3), np.nan)
    for col, axis in group:
        out[:, axis] = values[:, col]
    return out
