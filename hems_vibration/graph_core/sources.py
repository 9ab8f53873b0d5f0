"""Hub-load sources of the graph: harmonic model loads, strut elongations -> equivalent hub
forces, recorded floor accelerations. Hub-load blocks carry a ``rotor.phase`` channel (Nb/rev
phase, rad) next to the forces, so phasor estimates downstream follow rotor-speed changes."""

from __future__ import annotations

from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING, Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models
from hems_vibration.signal_block import Block
from hems_vibration.statespace import StateSpace
from hems_vibration.recordings.record import unit_factor
from hems_vibration.vehicle.flight_test import ROTOR_SPEED
from hems_vibration.vehicle.sources import HUB_FORCES, harmonic_phasors, table5_hub_loads

if TYPE_CHECKING:
    from hems_vibration.graph_core.schedule import Schedule

PHASE = "rotor.phase"   # Nb/rev phase, rad
SPEED = ROTOR_SPEED     # rotor speed, rad/s (recorded with strut data)


@dataclass(frozen=True)
class HarmonicLoads:
    """Hub loads at one rotor harmonic: ``F_i(t) = A_i cos(phi(t) + phase_i)``.

    amplitudes_n: (fx, fy, fz) in N; phases_rad relative to the vertical one;
    frequency_hz: nominal Nb/rev; rpm_variation: fractional amplitude of a slow
    (0.1 Hz) sinusoidal rotor-speed variation; noise_fraction: white noise rms as
    a fraction of the vertical amplitude (seeded, reproducible).
    """

    amplitudes_n: tuple[float, float, float]
    phases_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)
    frequency_hz: float = 25.0
    rpm_variation: float = 0.0
    noise_fraction: float = 0.0
    seed: int = 0


def table5_loads(tow_kg: float = 6500.0, frequency_hz: float = 25.0, **kw: Any) -> HarmonicLoads:
    """Paper Table 5 hub loads at Nb/rev (:func:`hems_vibration.vehicle.sources.table5_hub_loads`:
    % of TOW weight in :data:`~hems_vibration.vehicle.sources.TABLE5_PERCENT_TOW`, phases 0)."""
    P = table5_hub_loads(tow_kg, frequency_hz).phasors[0]
    return HarmonicLoads(tuple(float(a) for a in np.abs(P)), tuple(float(p) for p in np.angle(P)),
                         frequency_hz=frequency_hz, **kw)


def model_source(loads: HarmonicLoads, sample_rate_hz: float, duration_s: float,
                 block_s: float, stream_start_ns: int = 0) -> Iterator[Block]:
    """Hub-force blocks ``hub.fx/fy/fz`` (+ ``rotor.phase``) of the harmonic loads; last block ends the stream."""
    n_total = int(round(duration_s * sample_rate_hz))
    nb = max(1, int(round(block_s * sample_rate_hz)))
    rng = np.random.default_rng(loads.seed)
    A = np.asarray(loads.amplitudes_n)
    ph = np.asarray(loads.phases_rad)
    w = 2 * np.pi * loads.frequency_hz
    seq = 0
    for s in range(0, n_total, nb):
        n = np.arange(s, min(s + nb, n_total))
        t = n / sample_rate_hz
        # rotor phase = integral of the (slowly varying) speed: exact closed form
        wv = 2 * np.pi * 0.1
        phi = w * t + (loads.rpm_variation * w / wv) * (1.0 - np.cos(wv * t)) if loads.rpm_variation else w * t
        F = A[None, :] * np.cos(phi[:, None] + ph[None, :])
        if loads.noise_fraction:
            F = F + rng.standard_normal(F.shape) * loads.noise_fraction * A[2]
        yield Block(np.column_stack([F, phi]), HUB_FORCES + (PHASE,), ("N",) * 3 + ("rad",), sample_rate_hz,
                    first_sample_index=s, sequence=seq, end_of_stream=s + nb >= n_total,
                    stream_start_ns=stream_start_ns)
        seq += 1


def harmonic_fit(t: np.ndarray, x: np.ndarray, frequency_hz: float) -> np.ndarray:
    """Least-squares phasors at one fixed frequency: ``x ~ c + Re(P e^{j w t})``, P [channels]."""
    return harmonic_phasors(x, 2 * np.pi * frequency_hz * np.asarray(t, dtype=float))[0]


class RotorPhase:
    """Nb/rev phase (rad) of each sample of a stream.

    From a ``rotor.phase`` channel as it is; from a ``rotor.speed`` channel (rad/s)
    by trapezoidal integration carried across blocks (``blades`` turns the nominal
    Nb/rev frequency into the nominal rotor speed); else the nominal
    ``2 pi nb_rev_hz t``. A gap restarts the integration as if the speed had been
    constant over it.
    """

    def __init__(self, nb_rev_hz: float, blades: int = 5) -> None:
        self.nb_rev_hz = float(nb_rev_hz)
        self.omega0 = 2 * np.pi * nb_rev_hz / blades
        self._next: int | None = None
        self._last: tuple[float, float] | None = None  # (speed ratio, phase) of the last sample

    def __call__(self, block: Block) -> np.ndarray:
        n = block.first_sample_index + np.arange(block.samples)
        fs = block.sample_rate_hz
        if PHASE in block.channels:
            return np.array(block.channel(PHASE))
        if SPEED not in block.channels:
            return 2 * np.pi * self.nb_rev_hz * n / fs
        r = np.asarray(block.channel(SPEED)) / self.omega0
        if np.any(~np.isfinite(r)) or np.any(r <= 0):
            raise InputError(f"{SPEED}: rotor speed must be finite and > 0 (block {block.sequence})")
        w = 2 * np.pi * self.nb_rev_hz / fs
        if self._last is None or self._next != block.first_sample_index:
            r_prev, ph_prev = r[0], w * r[0] * (n[0] - 1)
        else:
            r_prev, ph_prev = self._last
        rr = np.concatenate([[r_prev], r])
        ph = ph_prev + np.cumsum(0.5 * (rr[1:] + rr[:-1]) * w)
        self._last = (float(r[-1]), float(ph[-1]))
        self._next = block.next_sample_index
        return ph


class _Window:
    """The last ``window_s`` of samples and phases, ending at the last sample added (restarted by a gap).

    Its content depends only on the samples added, never on how they were cut into calls of
    :meth:`add`, so an estimate computed from it at a given sample index is block-invariant.
    """

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self.x: np.ndarray | None = None
        self.ph = np.zeros(0)
        self.next: int | None = None
        self.fs = 0.0

    def samples(self, sample_rate_hz: float) -> int:
        """Window length in samples at ``sample_rate_hz``."""
        return window_samples(self.window_s, sample_rate_hz)

    def add(self, x: np.ndarray, ph: np.ndarray, first_sample_index: int, sample_rate_hz: float) -> None:
        """Append samples ``[first_sample_index, + len(x))``; a gap, a new rate or channel count restarts."""
        keep = self.samples(sample_rate_hz)
        if (self.x is None or self.next != first_sample_index or self.x.shape[1] != x.shape[1]
                or self.fs != sample_rate_hz):
            self.x, self.ph = np.zeros((0, x.shape[1])), np.zeros(0)
        if x.shape[0]:
            self.x = np.vstack([self.x, x])[-keep:]
            self.ph = np.concatenate([self.ph, ph])[-keep:]
        self.next = first_sample_index + x.shape[0]
        self.fs = sample_rate_hz

    @property
    def full(self) -> bool:
        return self.x is not None and self.x.shape[0] >= self.samples(self.fs)

    def frequency_hz(self) -> float:
        """Mean Nb/rev frequency over the window (phase slope)."""
        return float((self.ph[-1] - self.ph[0]) / (len(self.ph) - 1) * self.fs / (2 * np.pi))

    def phasors(self) -> np.ndarray:
        assert self.x is not None
        return harmonic_phasors(self.x, self.ph)[0]

    def refine_frequency(self, span: float = 0.03, points: int = 61) -> None:
        """Without a recorded rotor speed: replace the nominal phase by the best-fitting constant
        Nb/rev frequency within +-``span`` (most signal power explained), so a rotor running
        1-2 % off nominal does not smear the window's phasors.

        The power of each trial frequency is that of the least-squares phasors
        (:func:`phasors_from_sums`, the trial grid in one matrix product), then a
        golden-section polish within one grid step."""
        assert self.x is not None
        f0 = self.frequency_hz()
        n = (self.ph - self.ph[0]) / (2 * np.pi * f0) * self.fs  # sample offsets in the window
        x = self.x - self.x.mean(axis=0)

        def power(f: np.ndarray) -> np.ndarray:
            ph = 2 * np.pi * np.atleast_1d(f)[:, None] * n[None, :] / self.fs     # (trials, samples)
            c, s = np.cos(ph), np.sin(ph)
            P = phasors_from_sums(np.full(ph.shape[0], float(n.size)), c.sum(1), s.sum(1), (c * c).sum(1),
                                  (c * s).sum(1), np.broadcast_to(x.sum(0)[:, None], (x.shape[1], ph.shape[0])),
                                  (c @ x).T, (s @ x).T)
            return np.sum(np.abs(P) ** 2, axis=0)

        grid = f0 * (1 + np.linspace(-span, span, points))
        best = grid[int(np.argmax(power(grid)))]
        step = grid[1] - grid[0]
        for _ in range(20):  # golden-section polish within one grid step
            lo, hi = best - step, best + step
            a, b = hi - 0.618 * (hi - lo), lo + 0.618 * (hi - lo)
            pa, pb = power(np.array([a, b]))
            best, step = (a, step * 0.618) if pa > pb else (b, step * 0.618)
        t0 = self.ph[0] / (2 * np.pi * f0)  # nominal phase = 2 pi f0 t: keep absolute time
        self.ph = 2 * np.pi * best * (t0 + n / self.fs)


def phasors_from_sums(n: np.ndarray, Sc: np.ndarray, Ss: np.ndarray, Scc: np.ndarray, Scs: np.ndarray,
                      Sx: np.ndarray, Sxc: np.ndarray, Sxs: np.ndarray) -> np.ndarray:
    """Least-squares phasors ``P`` of ``x ~ c + Re(P e^{j phi})`` from the sums over a window.

    Batched over a trailing axis ``b``: ``n`` samples, ``Sc = sum cos phi``, ``Ss = sum sin phi``,
    ``Scc = sum cos^2``, ``Scs = sum cos sin`` (all ``(b,)``), ``Sx = sum x``, ``Sxc = sum x cos``,
    ``Sxs = sum x sin`` (``(channels, b)``): the 3 x 3 normal equations of
    :func:`hems_vibration.vehicle.sources.harmonic_phasors`, well conditioned over a window of at
    least one period. Returns complex ``(channels, b)``.
    """
    # symmetric positive definite: Cholesky in closed form (np.linalg.solve made one LAPACK call
    # per sample, 0.5 ms per 1000-sample block); channels first, so that every entry is a
    # contiguous row (strided (b, 3, 3) views cost twice the arithmetic)
    _, c1, c2 = _cholesky_solve_3x3((n, Scc, n - Scc, Sc, Ss, Scs), (Sx, Sxc, Sxs))
    return c1 - 1j * c2


def window_samples(window_s: float, sample_rate_hz: float) -> int:
    """Samples in an estimation window of ``window_s`` (at least 2: a phase slope needs two)."""
    return max(2, int(round(window_s * sample_rate_hz)))


@dataclass(frozen=True)
class PhasorTrack:
    """Per-sample output of :class:`PhasorTracker` for one block.

    phasors: complex ``[samples x channels]``; frequency_hz: ``(samples,)`` Nb/rev from
    the phase slope over the window; count: ``(samples,)`` samples in each estimate's
    window (the window length once settled, fewer at a (re)start).
    """

    phasors: np.ndarray
    frequency_hz: np.ndarray
    count: np.ndarray


class PhasorTracker:
    """Causal Nb/rev phasor estimate at *every* sample: sliding-window least squares.

    At sample ``n`` the estimate is exactly :func:`hems_vibration.vehicle.sources.harmonic_phasors`
    over the window of the last ``N = round(window_s * fs)`` samples ending at ``n``
    (``x ~ c + Re(P e^{j phi})`` at the rotor phase ``phi``), a rectangular FIR window of
    ``window_s``: a constant input settles exactly after ``window_s`` of data. It is
    computed from moving sums of ``1, cos phi, sin phi, cos^2 phi, cos phi sin phi, x,
    x cos phi, x sin phi`` (3 x 3 normal equations per sample), the last ``N - 1`` rows of
    which are carried across blocks, so the output depends only on the samples, not on
    the blocks (to rounding, ~1e-15 relative).

    Why least squares rather than a plain demodulation ``2 <x e^{-j phi}>``: the constant
    term takes out a static offset (a strut carries the aircraft's weight) and the fit is
    exact for any speed, where the plain mean leaks the offset and the 2x image (up to
    ~0.6 % of the phasor for a 1 s window at a rotor 1.5 % off nominal, a non-whole
    number of cycles in the window).

    Start and gaps: the window restarts at the first sample and after a gap (or a change
    of sample rate or channel count) and grows until it holds ``N`` samples; meanwhile
    the estimate is the least squares over the samples seen so far (unbiased for a
    stationary input), and over less than one nominal Nb/rev period, where the fit is
    ill-conditioned, the demodulated mean ``2 <(x - <x>) e^{-j phi}>``. ``count`` says
    how many samples each estimate used; :attr:`unsettled` lists the sample spans whose
    window was not full.
    """

    def __init__(self, window_s: float, nb_rev_hz: float) -> None:
        self.window_s = float(window_s)
        self.nb_rev_hz = float(nb_rev_hz)
        self._tail: np.ndarray | None = None   # last <= N-1 columns of the moving-sum rows
        self._ph = np.zeros(0)                 # their phases
        self._next: int | None = None
        self._fs = 0.0
        self._start = 0                        # first sample index of the current window run
        #: ``[first, end)`` sample-index spans whose estimates used fewer than N samples
        self.unsettled: list[tuple[int, int]] = []

    @property
    def next_index(self) -> int:
        """Sample index after the last sample estimated (0 before any)."""
        return self._next or 0

    def settled_index(self) -> int | None:
        """First sample index of the current run whose estimate uses a full window (None: no data yet)."""
        if self._next is None:
            return None
        return self._start + window_samples(self.window_s, self._fs) - 1

    def update(self, x: np.ndarray, ph: np.ndarray, first_sample_index: int, sample_rate_hz: float) -> PhasorTrack:
        """Estimates at each sample of ``x`` [samples x channels] (rotor phase ``ph``, rad)."""
        x = np.asarray(x, dtype=float)
        B, nc = x.shape
        N = window_samples(self.window_s, sample_rate_hz)
        k_cols = 4 + 3 * nc
        if (self._tail is None or self._next != first_sample_index or self._fs != sample_rate_hz
                or self._tail.shape[0] != k_cols):
            self._tail, self._ph = np.zeros((k_cols, 0)), np.zeros(0)
            self._start, self._fs = first_sample_index, float(sample_rate_hz)
        c, s = np.cos(ph), np.sin(ph)
        m = self._tail.shape[1]
        # [tail | this block's rows cos, sin, cos^2, cos sin, x, x cos, x sin] and their running
        # sums, written in place (no stacking copies); one row per quantity, so that each sum
        # runs along contiguous memory and every quantity below is a contiguous row
        buf = np.empty((k_cols, m + B))
        buf[:, :m] = self._tail
        r = buf[:, m:]
        xt = x.T
        r[0], r[1] = c, s
        np.multiply(c, c, out=r[2])
        np.multiply(c, s, out=r[3])
        r[4:4 + nc] = xt
        np.multiply(xt, c, out=r[4 + nc:4 + 2 * nc])
        np.multiply(xt, s, out=r[4 + 2 * nc:])
        pb = np.concatenate([self._ph, ph])
        cs = np.empty((k_cols, m + B + 1))
        cs[:, 0] = 0.0
        np.cumsum(buf, axis=1, out=cs[:, 1:])
        a0 = m + 1 - N                        # first column of the first sample's window, if full
        if a0 >= 0:   # every window full (settled): contiguous slices, the same sums as the general case
            n = np.full(B, float(N))
            S = cs[:, m + 1:m + B + 1] - cs[:, a0:a0 + B]
            dph = pb[m:m + B] - pb[a0:a0 + B]
        else:
            k = m + np.arange(B)              # columns of this block's samples in buf
            lo = np.maximum(0, k + 1 - N)     # first column of each window (the tail holds only this run)
            n = (k + 1 - lo).astype(float)
            S = cs[:, k + 1] - cs[:, lo]
            dph = pb[k] - pb[lo]
        Sc, Ss, Scc, Scs = S[0], S[1], S[2], S[3]
        Sx, Sxc, Sxs = S[4:4 + nc], S[4 + nc:4 + 2 * nc], S[4 + 2 * nc:]
        ls = n >= sample_rate_hz / self.nb_rev_hz  # at least one nominal period: fit well posed
        if ls.all():
            P = phasors_from_sums(n, Sc, Ss, Scc, Scs, Sx, Sxc, Sxs)
        else:
            P = np.empty((nc, B), dtype=complex)
            if np.any(ls):
                P[:, ls] = phasors_from_sums(n[ls], Sc[ls], Ss[ls], Scc[ls], Scs[ls], Sx[:, ls], Sxc[:, ls],
                                             Sxs[:, ls])
            d = ~ls
            mean = Sx[:, d] / n[d]
            P[:, d] = 2 * ((Sxc[:, d] - mean * Sc[d]) - 1j * (Sxs[:, d] - mean * Ss[d])) / n[d]
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(n > 1, dph / (n - 1) * sample_rate_hz / (2 * np.pi), self.nb_rev_hz)
        first_full = self._start + N - 1
        if first_sample_index < first_full:
            end = min(first_full, first_sample_index + B)
            if self.unsettled and self.unsettled[-1][1] == first_sample_index:
                self.unsettled[-1] = (self.unsettled[-1][0], end)
            else:
                self.unsettled.append((first_sample_index, end))
        self._tail, self._ph = buf[:, -(N - 1):], pb[-(N - 1):]
        self._next = first_sample_index + B
        return PhasorTrack(P.T, f, n.astype(int))


#: relative spacing of the frequency grid on which :class:`StrutToHub` evaluates the strut
#: response ``H(f)`` (nodes ``nb_rev_hz * (1 + k * step)``, computed once each, when first
#: needed); between nodes ``H`` is interpolated by a 4-point cubic, which is within ~1e-5 of
#: the exact response for modes damped >= 1 % (error ~ (step / zeta)^4; tested against
#: the exact response). 1e-3 is 0.025 Hz at 25 Hz: a flight within +-2 % of the nominal
#: rotor speed needs ~40 nodes (one frequency response each), not one per sample.
H_GRID_STEP = 1e-3
#: a rotor frequency this far off ``nb_rev_hz`` (relative) is an input error, not a grid to fill
MAX_SPEED_OFFSET = 0.2


class StrutToHub:
    """Strut elongations -> equivalent hub forces, sample by sample.

    At every sample the Nb/rev phasor of each strut channel is the sliding-window least
    squares of :class:`PhasorTracker` (window ``window_s``, carried across blocks) at the
    rotor phase; the hub-force phasors follow by least squares through the coupled
    model's strut response ``H(f)`` at that sample's Nb/rev frequency (forces only: four
    axial struts do not determine the moments well), and the hub forces are synthesised
    at the sample's rotor phase. Output channels ``hub.fx/fy/fz`` and ``rotor.phase``.

    ``H(f)`` comes from a grid in frequency fixed by ``nb_rev_hz`` (:data:`H_GRID_STEP`,
    cubic interpolation between nodes): each node is computed once, so a dense frequency
    response costs once per node, not once per sample, and the value at a sample depends
    only on its frequency, not on block ends. It is inverted per sample by column-scaled
    least squares whose condition number is checked as in
    :func:`hems_vibration.vehicle.sources.equivalent_hub_loads` (limit 30): the normal
    equations in closed form (:func:`_cholesky_solve_3x3`, :func:`_condition_3x3`).

    Settling: estimates of the first ``window_s`` of data (and after a gap) come from a
    partial window; :attr:`settled_index` / :attr:`unsettled` name them.
    """

    COND_LIMIT = 30.0

    def __init__(self, model: StateSpace, strut_channels: Sequence[str], scale: Sequence[float],
                 nb_rev_hz: float, window_s: float, blades: int = 5, schedule: Schedule | None = None,
                 model_at: Callable[[Mapping[str, float]], StateSpace] | None = None) -> None:
        """schedule, model_at: a scheduled vehicle (:mod:`hems_vibration.graph_core.schedule`): the strut
        response is that of ``model_at(condition)`` (hub forces -> struts) from each of the schedule's
        updates on, ``model`` being the one at the stream's first sample; the flight-condition channels
        are passed on with the hub forces, for the vehicle to follow."""
        if (schedule is None) != (model_at is None):
            raise InputError("StrutToHub: a schedule needs model_at, and model_at a schedule")
        self.schedule, self.model_at = schedule, model_at
        self.model = model
        self.channels = tuple(strut_channels)
        self.scale = np.asarray(scale, dtype=float)
        self.nb_rev_hz = float(nb_rev_hz)
        self.phase = RotorPhase(nb_rev_hz, blades)
        self.tracker = PhasorTracker(window_s, nb_rev_hz)
        self.phasors = np.zeros(3, dtype=complex)   # of the latest sample
        self.frequency_hz = nb_rev_hz               # of the latest sample
        self.sample_rate_hz = 0.0
        self._sub = model.select(outputs=list(self.channels), inputs=list(HUB_FORCES))
        self._nodes: dict[int, np.ndarray] = {}
        self.hub_phasors(np.zeros((1, len(self.channels)), dtype=complex), np.array([self.nb_rev_hz]))  # checks

    @property
    def settled_index(self) -> int | None:
        return self.tracker.settled_index()

    @property
    def unsettled(self) -> list[tuple[int, int]]:
        return self.tracker.unsettled

    @property
    def tracker_next(self) -> int:
        """Sample index after the last sample converted (0 before any)."""
        return self.tracker.next_index

    def response(self, frequency_hz: np.ndarray) -> np.ndarray:
        """Strut response per hub force ``H(f)`` [samples x struts x 3] from the grid (see class doc)."""
        return self._response_rows(np.asarray(frequency_hz, dtype=float)).transpose(2, 0, 1)

    def _response_rows(self, f: np.ndarray) -> np.ndarray:
        """:meth:`response` as complex ``(struts, 3, samples)``: one contiguous row per entry."""
        r = f / self.nb_rev_hz - 1.0
        r_lo, r_hi = r.min(), r.max()          # NaN in either: refused below
        if not (-MAX_SPEED_OFFSET <= r_lo and r_hi <= MAX_SPEED_OFFSET):
            bad = f[int(np.argmax(~(np.abs(r) <= MAX_SPEED_OFFSET)))]
            raise InputError(f"rotor Nb/rev frequency {bad:.6g} Hz is more than {100 * MAX_SPEED_OFFSET:g} % off "
                             f"nb_rev_hz = {self.nb_rev_hz:g} Hz (wrong nb_rev_hz or rotor speed channel?)")
        u = r / H_GRID_STEP
        k = np.floor(u).astype(int)
        t = u - k
        lo, hi = int(np.floor(r_lo / H_GRID_STEP)) - 1, int(np.floor(r_hi / H_GRID_STEP)) + 2
        missing = [j for j in range(lo, hi + 1) if j not in self._nodes]
        if missing:
            j = np.array(missing)
            for jj, Hj in zip(missing, self._sub.freqresp(self.nb_rev_hz * (1.0 + j * H_GRID_STEP))):
                self._nodes[jj] = Hj
        nodes = np.stack([self._nodes[j] for j in range(lo, hi + 1)])   # (nodes, struts, 3)
        shape = nodes.shape[1:]
        flat = nodes.reshape(nodes.shape[0], -1)
        table = np.concatenate([flat.real, flat.imag], axis=1).T          # (2 struts 3, nodes)
        i = k - 1 - lo                                                   # index of node k-1
        # the Lagrange weights of nodes k-1..k+2 as a sparse-in-effect [nodes x samples] matrix:
        # one real product for the real and imaginary parts of the few nodes a block spans (a
        # gather of 4 nodes per sample and 1000 tiny products cost 3x more)
        B = f.shape[0]
        W = np.zeros(nodes.shape[0] * B)
        at = i * B + np.arange(B)                                        # W[k-1, sample], flat
        tm1, tm2, tp1 = t - 1, t - 2, t + 1
        a, b = t * tm1, tp1 * tm2
        W[at] = a * tm2 / -6
        W[at + B] = b * tm1 / 2
        W[at + 2 * B] = b * t / -2
        W[at + 3 * B] = a * tp1 / 6
        R = table @ W.reshape(nodes.shape[0], B)
        H = np.empty((flat.shape[1], f.shape[0]), dtype=complex)
        H.real, H.imag = R[:flat.shape[1]], R[flat.shape[1]:]
        return H.reshape(*shape, f.shape[0])

    def hub_phasors(self, strut_phasors: np.ndarray, frequency_hz: np.ndarray, where: str = "") -> np.ndarray:
        """Least-squares hub-force phasors [samples x 3] for strut phasors [samples x struts] at per-sample frequencies."""
        f = np.asarray(frequency_hz, dtype=float)
        H = self._response_rows(f)                                    # (struts, 3, B)
        Hc = H.conj()
        # H^H H per sample, entry by entry over contiguous rows (a batched (B, 3, 4) @ (B, 4, 3)
        # product cost 3x more): the squared column norms, then the lower triangle
        d = (H.real * H.real + H.imag * H.imag).sum(axis=0)          # (3, B)
        cn = np.sqrt(d)                                               # column norms
        if not np.all(cn > 0):
            raise InputError(f"{where}the strut channels {', '.join(self.channels)} do not respond to every hub force")
        # the Gram matrix of the column-scaled H (unit diagonal): scaled after the product, which
        # is A^H A for A = H / cn without forming A
        gd = d / (cn * cn)
        g = (gd[0], gd[1], gd[2], (Hc[:, 1] * H[:, 0]).sum(axis=0) / (cn[1] * cn[0]),
             (Hc[:, 2] * H[:, 0]).sum(axis=0) / (cn[2] * cn[0]), (Hc[:, 2] * H[:, 1]).sum(axis=0) / (cn[2] * cn[1]))
        cond = np.sqrt(_condition_3x3(g))
        if not np.all(cond <= self.COND_LIMIT):
            i = int(np.argmax(~(cond <= self.COND_LIMIT)))
            raise InputError(f"{where}the strut channels {', '.join(self.channels)} do not determine the three "
                             f"hub forces at {f[i]:.6g} Hz (scaled condition number {cond[i]:.3g} > "
                             f"{self.COND_LIMIT:g}); more or other struts are needed")
        # the normal equations, solved per sample in closed form: with the scaled condition number
        # at most 30 they lose at most 30^2 eps (1e-13) against the SVD, which on 1000 4x3 matrices
        # per block took 70 % of a strut-bag replay (one LAPACK call per sample)
        rhs = (Hc * np.asarray(strut_phasors).T[:, None, :]).sum(axis=0) / cn   # (H^H p) / cn, (3, B)
        x = _cholesky_solve_3x3(g, (rhs[0], rhs[1], rhs[2]))
        return np.stack(x, axis=1) / cn.T

    def _set_model(self, model: StateSpace) -> None:
        """Strut response of another model from here on (a scheduled update): the grid starts anew."""
        self.model = model
        self._sub = model.select(outputs=list(self.channels), inputs=list(HUB_FORCES))
        self._nodes = {}

    def __call__(self, block: Block) -> Block:
        x = block.select(self.channels) * self.scale[None, :]
        ph = self.phase(block)
        extra: tuple[str, ...] = ()
        if self.schedule is not None:
            from hems_vibration.graph_core.schedule import condition_channels_of

            extra = condition_channels_of(self.schedule.family, block)
        chans = HUB_FORCES + (PHASE,) + extra
        units = ("N",) * 3 + ("rad",) + tuple(block.units[block.channels.index(c)] for c in extra)
        if block.samples == 0:
            return replace(block, data=np.zeros((0, len(chans))), channels=chans, units=units)
        ups = self.schedule.updates(block) if self.schedule is not None else []
        tr = self.tracker.update(x, ph, block.first_sample_index, block.sample_rate_hz)
        where = f"block {block.sequence}: "
        if not ups:
            F = self.hub_phasors(tr.phasors, tr.frequency_hz, where)
        else:   # each piece through the strut response of the model in effect there
            assert self.model_at is not None
            F = np.empty((block.samples, 3), dtype=complex)
            pos = 0
            for up in ups:
                if up.offset > pos:
                    F[pos:up.offset] = self.hub_phasors(tr.phasors[pos:up.offset], tr.frequency_hz[pos:up.offset],
                                                        where)
                    pos = up.offset
                self._set_model(self.model_at(up.condition))
            F[pos:] = self.hub_phasors(tr.phasors[pos:], tr.frequency_hz[pos:], where)
        self.phasors, self.frequency_hz = F[-1], float(tr.frequency_hz[-1])
        self.sample_rate_hz = block.sample_rate_hz
        hub = np.real(F * np.exp(1j * ph)[:, None])
        return replace(block, data=np.column_stack([hub, ph] + ([block.select(extra)] if extra else [])),
                       channels=chans, units=units)


#: the six entries ``(g11, g22, g33, g21, g31, g32)`` of Hermitian (or real symmetric) 3x3
#: matrices, each an array over the same batch shape: the diagonal real, the lower triangle
#: complex or real (the upper is its conjugate)
Entries3x3 = tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]


def _condition_3x3(g: Entries3x3) -> np.ndarray:
    """Condition numbers ``lambda_max / lambda_min`` of Hermitian positive semi-definite 3x3
    matrices given by their entries ``g`` (:data:`Entries3x3`), closed form (the trigonometric
    solution of the characteristic cubic); inf where a matrix is singular."""
    g11, g22, g33, g21, g31, g32 = g
    g11, g22, g33 = np.real(g11), np.real(g22), np.real(g33)
    a21, a31, a32 = _abs2(g21), _abs2(g31), _abs2(g32)
    q = (g11 + g22 + g33) / 3.0
    a, b, c = g11 - q, g22 - q, g33 - q
    p = np.sqrt((a * a + b * b + c * c + 2.0 * (a21 + a31 + a32)) / 6.0)
    det = a * b * c + 2.0 * np.real(g21 * g32 * _conj(g31)) - a * a32 - b * a31 - c * a21   # det(G - q I), real
    with np.errstate(divide="ignore", invalid="ignore"):
        r = np.where(p > 0, det / (2.0 * p ** 3), 0.0)
        phi = np.arccos(np.clip(r, -1.0, 1.0)) / 3.0
        lo = q + 2.0 * p * np.cos(phi + 2.0 * np.pi / 3.0)            # smallest eigenvalue
        hi = q + 2.0 * p * np.cos(phi)                                # largest
        return np.where(lo > 0, hi / lo, np.inf)


def _cholesky_solve_3x3(g: Entries3x3, b: tuple[np.ndarray, np.ndarray, np.ndarray]
                        ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``G x = b`` for Hermitian (or real symmetric) positive definite 3x3 ``G`` given by its
    entries ``g`` (:data:`Entries3x3`, batch shape ``(B,)``) and ``b = (b1, b2, b3)``, each
    ``(B,)`` or ``(K, B)`` (K right-hand sides), per batch element, by Cholesky ``G = L L^H`` in
    closed form (vectorised over B; LAPACK per 3x3 costs more in calls than in arithmetic).
    Returns ``(x1, x2, x3)``, each shaped like ``b``'s entries."""
    g11, g22, g33, g21, g31, g32 = g
    l11 = np.sqrt(np.real(g11))
    l21 = g21 / l11
    l31 = g31 / l11
    l22 = np.sqrt(np.real(g22) - _abs2(l21))
    c21, c31 = _conj(l21), _conj(l31)
    l32 = (g32 - l31 * c21) / l22
    l33 = np.sqrt(np.real(g33) - _abs2(l31) - _abs2(l32))
    b1, b2, b3 = b
    y1 = b1 / l11                                                     # L y = b
    y2 = (b2 - l21 * y1) / l22
    y3 = (b3 - l31 * y1 - l32 * y2) / l33
    x3 = y3 / l33                                                     # L^H x = y
    x2 = (y2 - _conj(l32) * x3) / l22
    x1 = (y1 - c21 * x2 - c31 * x3) / l11
    return x1, x2, x3


def _abs2(z: np.ndarray) -> np.ndarray:
    """``|z|^2`` without the square root of ``np.abs`` (z real or complex)."""
    if np.iscomplexobj(z):
        return z.real * z.real + z.imag * z.imag
    return z * z


def _conj(z: np.ndarray) -> np.ndarray:
    """``conj(z)``; a real ``z`` itself (no copy)."""
    return z.conj() if np.iscomplexobj(z) else z


def strut_model(models: Models, layout: LayoutSpec, strut_channels: Sequence[str]) -> StateSpace:
    """Hub forces -> strut elongations of the aircraft as flown: the *nominal* plant with ``layout``.

    Recorded strut data come from the aircraft without absorbers; the equivalent hub
    loads estimated through it then drive whichever plant is studied.
    """
    return models.nominal().coupled(layout).select(outputs=list(strut_channels), inputs=list(HUB_FORCES))


def strut_response(models: Models, layout: LayoutSpec, strut_channels: Sequence[str],
                   frequency_hz: float) -> np.ndarray:
    """Strut elongation per hub force at ``frequency_hz`` of the coupled model, [struts x 3]."""
    return strut_model(models, layout, strut_channels).freqresp([frequency_hz])[0]


def strut_channels_of(block: Block, where: str) -> tuple[str, ...]:
    chans = tuple(c for c in block.channels if c.endswith(":elongation"))
    if not chans:
        raise InputError(f"{where}: no '<strut>:elongation' channel (channels: {', '.join(block.channels)})")
    return chans


def floor_channels(block: Block) -> Block:
    """Recorded floor block with channels named ``<dof>:acc`` in m/s^2 (``rotor.*`` kept as they are)."""
    f = np.array([1.0 if c.startswith("rotor.") else unit_factor(u, "accel", f"floor_bag: channel {c!r}")
                  for c, u in zip(block.channels, block.units)])
    names = tuple(c if c.startswith("rotor.") or c.endswith(":acc") else f"{c}:acc" for c in block.channels)
    units = tuple(u if c.startswith("rotor.") else "m/s^2" for c, u in zip(block.channels, block.units))
    if np.all(f == 1.0) and names == block.channels and units == block.units:
        return block
    return replace(block, data=block.data * f[None, :], channels=names, units=units)
