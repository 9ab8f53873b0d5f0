"""Streaming ISO 2631-1 rating of many channels fed in blocks of any length.

:class:`StreamingRater` weights each channel with the digital filter of its
weighting (:func:`hems_vibration.weighting.digital_sos`), applies its factor
``k`` and carries every filter state and running integral across blocks, so
the results do not depend on where the block boundaries fall (the filters,
the exponential running rms and the cumulative sums behind the linear running
rms and a_w run sample by sample in a fixed order, so they are bit-identical;
only the VDV and MSDV totals add per-block partial sums, ~1e-15 relative).
A rater is not thread-safe: feed it from one thread.

Conventions:

- A block is ``[samples x channels]`` in m/s^2. A block holding NaN/Inf is
  rejected as a whole (:class:`InputError` naming channel and sample) and
  leaves the rater exactly as it was.
- ``gap(n)`` records that ``n`` samples were lost. Nothing is filled in: the
  metrics are those of the received samples joined end to end, and
  ``exposure_s`` counts received samples only.
- Clean start (``initial="steady"``): the first ``lead_in_s`` seconds
  (:data:`LEAD_IN_S`, 1 s) are held back, every filter starts in the steady
  state of their *mean* (per channel), and then those samples are filtered and
  rated like any other. An offset such as the 1 g of an accelerometer produces
  no start-up transient, and neither does the noise of one sample (starting
  from the first sample alone makes its noise a false step: on a stationary
  record the crest factor, MTVV, VDV and MSDV then rise by up to 2 orders of
  magnitude). The residual step is the lead-in mean's error, the noise divided
  by ``sqrt(lead-in samples)``. Until the lead-in is complete a result is
  provisional (``ChannelRating.settled`` False): it uses the mean of the
  samples received so far and is recomputed once the lead-in is complete.
  ``initial="zero"`` starts from rest, no lead-in. ``settle_s`` seconds at the
  start can further be run through the filters but left out of every metric
  and of the exposure; results are ``settled`` once both have passed.
- Sample rates at which the digital weighting is more than ``max_error``
  (5 %) off the analog one in its band are refused, naming the minimum rate.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration import iso2631
from hems_vibration.errors import InputError
from hems_vibration.weighting import (DEFAULT_MAX_ERROR, Weighting, check_sample_rate, digital_sos,
                                      get_weighting, sosfilt_rows, steady_state_zi)

__all__ = ["LEAD_IN_S", "ChannelRating", "Gap", "StreamingRater", "rate_record"]

# Linear running sums are cumulative from an epoch start that moves every
# _EPOCH_WINDOWS windows (at fixed sample indices, so still block-independent):
# this bounds the cancellation in S[i] - S[i-W] on day-long streams.
_EPOCH_WINDOWS = 64

# The cumulative sums live in a row buffer holding the last W sums and room for
# _RING_WINDOWS more windows of new ones: a block appends in place and the last W
# are moved back to the front only when the room is used up (every few seconds),
# not re-concatenated every block.
_RING_WINDOWS = 4

# Default lead-in (s) whose mean starts the filters: one running-rms window, so the
# first running rms (complete at tau = 1 s) is also the first settled one. It averages
# white noise down by sqrt(fs) (~30x at 1 kHz) and a tone at f to within ~1/(pi f 1 s).
LEAD_IN_S = 1.0


@dataclass(frozen=True)
class Gap:
    """``n_samples`` lost after ``at_sample`` received samples."""

    at_sample: int
    n_samples: int
    duration_s: float


@dataclass(frozen=True)
class ChannelRating:
    """Current ISO 2631-1 rating of one channel (weighted, times ``k``; SI units).

    ``running_rms`` / ``running_rms_exp``: value at the last sample (linear /
    exponential, tau = 1 s); ``mtvv`` / ``mtvv_exp``: their maxima; ``vdv`` in
    m/s^1.75; ``msdv`` (Wf, k = 1, m/s^1.5) or None when not requested;
    ``a8`` assumes the exposure of the day equals ``exposure_s``.
    ``startup_s``: received seconds before the rating is settled (the longer of
    the lead-in and ``settle_s``); ``settled`` False: fewer have been received, the
    filter start is provisional and the values will still be revised.
    """

    channel: str
    weighting: str
    k: float
    sample_rate_hz: float
    exposure_s: float
    aw: float
    running_rms: float
    running_rms_exp: float
    mtvv: float
    mtvv_exp: float
    vdv: float
    peak: float
    crest_factor: float
    msdv: float | None
    a8: float
    comfort: tuple[str, ...]
    flags: iso2631.ValidityFlags
    gaps: tuple[Gap, ...]
    gap_s: float
    settled: bool = True
    startup_s: float = 0.0


@dataclass(frozen=True)
class _Group:
    """Channels sharing one weighting: their column indices and the filter."""

    weighting: Weighting
    columns: np.ndarray
    sos: np.ndarray


class StreamingRater:
    """Stateful multi-channel ISO 2631-1 rater.

    ``channels``: names; ``weightings``: one name/:class:`Weighting` for all or
    one per channel; ``k``: scalar or one per channel; ``msdv``: also run Wf on
    every channel for the motion sickness dose value; ``lead_in_s``: seconds whose
    mean starts the filters (``initial="steady"``, see the module docstring).
    """

    def __init__(self, channels: Sequence[str], sample_rate_hz: float,
                 weightings: str | Weighting | Sequence[str | Weighting] = "Wk",
                 k: float | Sequence[float] = 1.0, *, tau_s: float = iso2631.TAU_S,
                 msdv: bool = False, settle_s: float = 0.0, initial: str = "steady",
                 lead_in_s: float = LEAD_IN_S, max_error: float = DEFAULT_MAX_ERROR, design: str = "optimized") -> None:
        self._channels = tuple(str(c) for c in channels)
        n_ch = len(self._channels)
        if n_ch == 0 or len(set(self._channels)) != n_ch:
            raise InputError(f"channels must be unique and non-empty, got {self._channels!r}")
        fs = float(sample_rate_hz)
        if not (math.isfinite(fs) and fs > 0):
            raise InputError(f"sample rate must be a positive number, got {sample_rate_hz!r}")
        if isinstance(weightings, (str, Weighting)):
            weightings = [weightings] * n_ch
        wlist = [get_weighting(w) for w in weightings]
        kk = np.full(n_ch, float(k)) if np.ndim(k) == 0 else np.asarray(k, dtype=float)
        if len(wlist) != n_ch or kk.shape != (n_ch,):
            raise InputError(f"need one weighting and one k per channel ({n_ch}), got {len(wlist)} and {kk.shape}")
        if not np.all(np.isfinite(kk)) or np.any(kk <= 0):
            raise InputError(f"k factors must be positive, got {kk.tolist()}")
        if initial not in ("steady", "zero"):
            raise ValueError(f"initial must be 'steady' or 'zero', got {initial!r}")
        used = list(dict.fromkeys(wlist)) + ([get_weighting("Wf")] if msdv else [])
        for w in used:
            check_sample_rate(w, fs, max_error, design)
        self._fs = fs
        self._weightings = tuple(wlist)
        self._k = kk
        self._scale = None if np.all(kk == 1.0) else kk
        self._groups = tuple(
            _Group(w, np.array([i for i, wi in enumerate(wlist) if wi == w]), digital_sos(w, fs, design))
            for w in dict.fromkeys(wlist))
        self._wf_sos = digital_sos("Wf", fs, design) if msdv else None
        if not (math.isfinite(settle_s) and settle_s >= 0):
            raise InputError(f"settle_s must be a non-negative number of seconds, got {settle_s!r}")
        if not (math.isfinite(lead_in_s) and lead_in_s >= 0):
            raise InputError(f"lead_in_s must be a non-negative number of seconds, got {lead_in_s!r}")
        self._initial = initial
        self._settle_n = int(round(settle_s * fs))
        # at least the first sample; from rest nothing needs to be held back
        self._lead_n = max(1, int(round(lead_in_s * fs))) if initial == "steady" else 1
        self._startup_n = max(self._lead_n if initial == "steady" else 0, self._settle_n)
        self._W = iso2631.window_samples(fs, tau_s)
        self._epoch = _EPOCH_WINDOWS * self._W
        alpha = iso2631.exponential_coefficient(fs, tau_s)
        # exponential running mean square e[i] = (1 - alpha) x2[i] + alpha e[i-1] as one
        # biquad section: the same products and sums as lfilter([1 - alpha], [1, -alpha])
        # (the zero coefficients add exact zeros), through the in-place cascade
        self._exp_sos = np.array([[1.0 - alpha, 0.0, 0.0, 1.0, -alpha, 0.0]])
        # --- state ---
        # Internally channel-major [channels x samples]: filters and reductions then run
        # along contiguous rows (reductions over axis 0 of [samples x 12] are ~10x slower).
        self._zi: list[np.ndarray] | None = None  # per group (n_group, n_sections, 2), see sosfilt_rows
        self._wf_zi: np.ndarray | None = None
        self._lead: list[np.ndarray] = []  # held-back lead-in blocks [channels x m] until the filters start
        self._lead_count = 0
        self._received = 0  # samples received (incl. settling and the held-back lead-in)
        self._filtered = 0  # samples run through the filters
        self._n = 0  # samples rated
        # S of rated samples, oldest first; the last W before column _ring_n are the window's history
        self._ring = np.zeros((n_ch, (1 + _RING_WINDOWS) * self._W))
        self._ring_n = self._W
        self._S = np.zeros(n_ch)  # cumulative sum of squares since the epoch start
        self._sumsq_epochs = np.zeros(n_ch)
        self._win_last = np.zeros(n_ch)
        self._win_max = np.zeros(n_ch)
        self._exp_zi = np.zeros((n_ch, 1, 2))
        self._exp_last = np.zeros(n_ch)
        self._exp_max = np.zeros(n_ch)
        self._sum4 = np.zeros(n_ch)
        self._peak = np.zeros(n_ch)
        self._wf_sumsq = np.zeros(n_ch)
        self._gaps: list[Gap] = []

    # --- properties ---
    @property
    def channels(self) -> tuple[str, ...]:
        return self._channels

    @property
    def sample_rate_hz(self) -> float:
        return self._fs

    @property
    def exposure_s(self) -> float:
        """Rated time: received samples after settling (held-back lead-in included), gaps excluded (s)."""
        return max(0, self._received - self._settle_n) / self._fs

    @property
    def startup_s(self) -> float:
        """Received seconds before results are settled: the longer of the lead-in and ``settle_s``."""
        return self._startup_n / self._fs

    @property
    def settled(self) -> bool:
        """Whether the start-up is over: the filter start is final and the settling left out."""
        return self._received >= self._startup_n

    @property
    def received_samples(self) -> int:
        return self._received

    @property
    def gaps(self) -> tuple[Gap, ...]:
        return tuple(self._gaps)

    # --- input ---
    def _checked(self, block: np.ndarray) -> np.ndarray:
        x = np.asarray(block, dtype=float)
        n_ch = len(self._channels)
        if x.ndim == 1 and n_ch == 1:
            x = x[:, None]
        if x.ndim != 2 or x.shape[1] != n_ch:
            raise InputError(f"block shape {x.shape}: expected [samples x {n_ch} channels] "
                             f"({', '.join(self._channels)})")
        # one reduction: any NaN/Inf makes the sum non-finite (a finite sum proves every sample finite);
        # only then look for the culprit, which a sum that merely overflowed does not have
        finite = True if math.isfinite(np.add.reduce(x, axis=None)) else np.isfinite(x)
        if finite is not True and not finite.all():
            i, j = np.argwhere(~finite)[0]
            raise InputError(
                f"block rejected, rater state unchanged: channel {self._channels[j]!r} sample {i} of the block "
                f"(stream sample {self._received + i}) is {float(x[i, j])!r}")
        return x

    def update(self, block: np.ndarray) -> None:
        """Feed ``[samples x channels]`` m/s^2 (1-D allowed for one channel). Empty blocks are no-ops."""
        x = self._checked(block)
        m = len(x)
        if m == 0:
            return
        # our own channel-major copy: the filters then run in place on it
        xt = np.array(x.T, order="C")
        self._received += m
        if self._zi is not None:
            self._filter(xt)
            return
        self._lead.append(xt)
        self._lead_count += m
        if self._lead_count >= self._lead_n:
            self._start()

    @property
    def rates_every_sample(self) -> bool:
        """Filters started and settled: every sample :meth:`update` gets from now on is rated at once."""
        return self._zi is not None and self._filtered >= self._settle_n

    def update_probed(self, block: np.ndarray, channel: str, at: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`update`, also returning ``channel``'s exponential running rms and a_w (m/s^2) just after
        each sample at the (sorted) offsets ``at`` of ``block``.

        The values :meth:`result` would give after an update up to and including that sample, bit
        for bit (the same sequential filter and running sums), without cutting the block there.
        Only once :attr:`rates_every_sample`; raises RuntimeError before.
        """
        if not self.rates_every_sample:
            raise RuntimeError("update_probed before the rater's lead-in and settling are over")
        j = self._index(channel)
        x = self._checked(block)
        at = np.asarray(at, dtype=np.int64)
        if len(at) and (at[0] < 0 or at[-1] >= len(x)):
            raise ValueError(f"probe offsets {at[0]}..{at[-1]} outside the block of {len(x)} samples")
        if len(x) == 0:
            return np.zeros(0), np.zeros(0)
        xt = np.array(x.T, order="C")
        self._received += len(x)
        out = self._filter(xt, (j, at))
        assert out is not None
        return out

    def _start(self) -> None:
        """Start the filters from the mean of the lead-in, then filter and rate every held-back sample.

        The mean is over exactly the first ``lead_n`` samples (or all received, when
        called early for a provisional result) and the held-back samples then pass the
        filters in order, so the outcome does not depend on how the lead-in was blocked.
        """
        xt = self._lead[0] if len(self._lead) == 1 else np.concatenate(self._lead, axis=1)
        self._lead, self._lead_count = [], 0
        self._init_filters(np.mean(xt[:, :self._lead_n], axis=1))
        self._filter(xt)

    def _filter(self, xt: np.ndarray, probe: tuple[int, np.ndarray] | None = None
                ) -> tuple[np.ndarray, np.ndarray] | None:
        """Weight ``xt`` [channels x m] with the running filters and rate what is past the settling
        (``probe``: see :meth:`_rate`; only when every sample of ``xt`` is rated)."""
        m = xt.shape[1]
        skip = min(m, max(0, self._settle_n - self._filtered))
        if self._wf_sos is not None:
            ywf = xt.copy()
            sosfilt_rows(self._wf_sos, ywf, self._wf_zi)
            self._wf_sumsq += np.einsum("ij,ij->i", ywf[:, skip:], ywf[:, skip:])
        if len(self._groups) == 1 and len(self._groups[0].columns) == len(xt):
            sosfilt_rows(self._groups[0].sos, xt, self._zi[0])
            y = xt
        else:
            y = np.empty_like(xt)
            for g_i, g in enumerate(self._groups):
                yg = xt[g.columns]  # a copy (fancy index), filtered in place
                sosfilt_rows(g.sos, yg, self._zi[g_i])
                y[g.columns] = yg
        self._filtered += m
        if skip < m:
            y = y[:, skip:]
            if self._scale is not None:
                y *= self._scale[:, None]
            return self._rate(y, probe)
        return None

    def gap(self, n_samples: int) -> None:
        """Record that ``n_samples`` were lost here; they are not filled and not counted as exposure."""
        n = int(n_samples)
        if n != n_samples or n < 0:
            raise InputError(f"gap length must be a non-negative whole number of samples, got {n_samples!r}")
        if n:
            self._gaps.append(Gap(self._received, n, n / self._fs))

    def _init_filters(self, x0: np.ndarray) -> None:
        """Filter states for input ``x0`` (one value per channel) held forever ("steady"), or rest ("zero")."""
        def zi(sos: np.ndarray, cols: np.ndarray | slice) -> np.ndarray:
            if self._initial == "steady":
                return np.ascontiguousarray(steady_state_zi(sos, x0[cols]).transpose(2, 0, 1))
            return np.zeros((len(x0[cols]), len(sos), 2))

        self._zi = [zi(g.sos, g.columns) for g in self._groups]
        if self._wf_sos is not None:
            self._wf_zi = zi(self._wf_sos, slice(None))

    def _rate(self, y: np.ndarray, probe: tuple[int, np.ndarray] | None = None
              ) -> tuple[np.ndarray, np.ndarray] | None:
        """Accumulate the metrics of rated weighted samples ``y`` [channels x m] (overwritten).

        ``probe = (j, at)``: also channel ``j``'s running rms (exponential) and a_w just after each
        sample at the sorted column offsets ``at``, as :meth:`_result` computes them.
        """
        # ufunc methods, not np.max/np.cumsum: the wrappers' argument handling is a large part of a 50 ms block
        vmax, vmin = np.maximum.reduce, np.minimum.reduce
        np.maximum(self._peak, np.maximum(vmax(y, axis=1), -vmin(y, axis=1)), out=self._peak)
        x2 = np.multiply(y, y, out=y)
        self._sum4 += np.einsum("ij,ij->i", x2, x2)
        e = x2.copy()
        sosfilt_rows(self._exp_sos, e, self._exp_zi)
        np.maximum(self._exp_max, vmax(e, axis=1), out=self._exp_max)
        self._exp_last = e[:, -1].copy()
        W, start, m = self._W, 0, x2.shape[1]
        if probe is not None:
            j, at = probe
            run_at = np.sqrt(np.maximum(e[j, at], 0.0))
            aw_at = np.empty(len(at))
        while start < m:
            n_abs = self._n + start
            stop = min(m, start + self._epoch - n_abs % self._epoch)
            seg = x2[:, start:stop]
            k = stop - start
            self._make_room(k)
            r = self._ring_n
            seg[:, 0] += self._S  # continue the sequential sum exactly where it stopped
            S = np.add.accumulate(seg, axis=1, out=self._ring[:, r:r + k])  # = np.cumsum
            # window sums S[i] - S[i-W]: the W sums before this segment sit just before it
            win = S - self._ring[:, r - W:r - W + k]
            if probe is not None:  # before the epoch's roll below rewrites the ring under S
                lo, hi = np.searchsorted(at, (start, stop))
                o = at[lo:hi]
                aw_at[lo:hi] = np.sqrt((self._sumsq_epochs[j] + S[j, o - start]) / (self._n + o + 1))
            self._ring_n = r + k
            np.maximum(self._win_max, vmax(win, axis=1), out=self._win_max)
            self._win_last = win[:, -1].copy()
            self._S = S[:, -1].copy()
            if (n_abs + k) % self._epoch == 0:
                self._ring[:, r + k - W:r + k] -= self._S[:, None]
                self._sumsq_epochs += self._S
                self._S[:] = 0.0
            start = stop
        self._n += m
        return (run_at, aw_at) if probe is not None else None

    def _make_room(self, k: int) -> None:
        """Ensure ``k`` free columns after ``_ring_n``, keeping the last W sums just before them."""
        W, r = self._W, self._ring_n
        if r + k <= self._ring.shape[1]:
            return
        if W + k > self._ring.shape[1]:  # a block longer than the room: grow once to fit it
            ring = np.empty((len(self._ring), W + max(k, _RING_WINDOWS * W)))
        else:
            ring = self._ring
        ring[:, :W] = self._ring[:, r - W:r]  # numpy copies overlapping ranges safely
        self._ring, self._ring_n = ring, W

    # --- output ---
    def result(self, channel: str) -> ChannelRating:
        """Current rating of one channel."""
        return self._result(self._index(channel))

    def aw(self, channel: str) -> float:
        """a_w so far of one channel (m/s^2): ``result(channel).aw`` without building the rest of the rating."""
        j = self._index(channel)
        if (self._zi is None and self._lead_count) or self._n == 0:
            return self._result(j).aw
        return math.sqrt((self._sumsq_epochs[j] + self._S[j]) / self._n)

    def _index(self, channel: str) -> int:
        try:
            return self._channels.index(channel)
        except ValueError:
            raise InputError(f"unknown channel {channel!r}; rater has {', '.join(self._channels)}") from None

    def results(self) -> tuple[ChannelRating, ...]:
        """Current ratings of all channels, in channel order."""
        view = self._started()
        return tuple(view._result(j) for j in range(len(self._channels)))

    def _started(self) -> StreamingRater:
        """This rater if its filters have started, else a copy started on the lead-in received so far.

        What a provisional result reports: the stream as if it ended now (a lead-in
        shorter than ``lead_in_s``). The rater itself keeps waiting for the full lead-in.
        """
        if self._zi is not None or self._lead_count == 0:
            return self
        view = copy.deepcopy(self)
        view._start()
        return view

    def _result(self, j: int) -> ChannelRating:
        if self._zi is None and self._lead_count:
            return self._started()._result(j)
        n, fs, W = self._n, self._fs, self._W
        settled, startup_s = self.settled, self.startup_s
        t = n / fs
        gaps = tuple(self._gaps)
        gap_s = float(sum(g.duration_s for g in gaps))
        wf = None if self._wf_sos is None else math.sqrt(self._wf_sumsq[j] / fs)
        if n == 0:
            flags = iso2631.ValidityFlags(False, False, False)
            return ChannelRating(self._channels[j], self._weightings[j].name, float(self._k[j]), fs, 0.0,
                                 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, math.nan, wf, 0.0, (), flags, gaps, gap_s,
                                 settled, startup_s)
        aw = math.sqrt((self._sumsq_epochs[j] + self._S[j]) / n)
        mtvv = math.sqrt(max(self._win_max[j], 0.0) / W)
        vdv = float((self._sum4[j] / fs) ** 0.25)
        peak = float(self._peak[j])
        crest = peak / aw if aw > 0 else math.nan
        return ChannelRating(
            channel=self._channels[j], weighting=self._weightings[j].name, k=float(self._k[j]),
            sample_rate_hz=fs, exposure_s=t, aw=aw,
            running_rms=math.sqrt(max(self._win_last[j], 0.0) / W),
            running_rms_exp=math.sqrt(max(self._exp_last[j], 0.0)),
            mtvv=mtvv, mtvv_exp=math.sqrt(max(self._exp_max[j], 0.0)), vdv=vdv, peak=peak,
            crest_factor=crest, msdv=wf, a8=float(iso2631.a8(aw, t)),
            comfort=iso2631.comfort_labels(aw),
            flags=iso2631.validity_flags(aw, crest, mtvv, vdv, t), gaps=gaps, gap_s=gap_s,
            settled=settled, startup_s=startup_s)


def rate_record(acc: np.ndarray, sample_rate_hz: float, channels: Sequence[str] | None = None,
                weightings: str | Weighting | Sequence[str | Weighting] = "Wk",
                k: float | Sequence[float] = 1.0, **options) -> tuple[ChannelRating, ...]:
    """Rate a whole record ``[samples x channels]`` (m/s^2) in one block; options as :class:`StreamingRater`."""
    x = np.asarray(acc, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    names = channels if channels is not None else [f"ch{i}" for i in range(x.shape[1])]
    rater = StreamingRater(names, sample_rate_hz, weightings, k, **options)
    rater.update(x)
    return rater.results()
