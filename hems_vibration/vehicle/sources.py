"""Vibration sources: main-rotor hub loads at rotor harmonics, and strut data <-> hub loads.

Hub loads are phasors at multiples of the blade-passage frequency
(``order`` 1 = Nb/rev, 2 = 2Nb/rev): ``F_c(t) = Re(P_c exp(j phi(t)))`` with
``phi`` the harmonic's phase (``order * Nb * rotor angle``), amplitudes as
peak values in N (N m for moments), phases relative to the vertical
component in the REP 103 body frame at the hub (docs/dynamics.md).

Defaults follow the paper's Table 5 (maximum estimated Nb/rev hub forces in %
of the take-off *weight*): longitudinal 3.6, lateral 1.4, vertical 16.4,
phases 0 (not available in the paper, assumed 0 there too). The 2Nb/rev set
is optional and invented (a quarter of the Nb/rev amplitudes by default).

Through a vehicle model (any :class:`~hems_vibration.statespace.StateSpace`
with ``hub.*`` inputs and ``strutN:elongation`` outputs, nominal or coupled):

- :func:`forward_phasors`: hub loads -> any outputs (e.g. strut elongations);
- :func:`equivalent_hub_loads`: strut elongation phasors -> equivalent hub
  loads by least squares at each harmonic, as the paper did with measured
  strut data. Forces are required to be determined; each hub moment is
  added only where the strut set determines it (scaled condition number
  below a limit), else it is left out with a :class:`HubLoadWarning`;
- :func:`harmonic_phasors`: least-squares phasors of sampled signals;
- :func:`harmonic_response_series`: sampled outputs for slowly varying rotor
  speed and load amplitude (quasi-steady harmonic synthesis).
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace

__all__ = [
    "G0",
    "HUB_FORCES",
    "HUB_MOMENTS",
    "TABLE5_PERCENT_TOW",
    "HubLoads",
    "HubLoadEstimate",
    "HubLoadWarning",
    "table5_hub_loads",
    "forward_phasors",
    "equivalent_hub_loads",
    "harmonic_phasors",
    "rotor_phase",
    "harmonic_response_series",
]

G0 = 9.80665
HUB_FORCES = ("hub.fx", "hub.fy", "hub.fz")
HUB_MOMENTS = ("hub.mx", "hub.my", "hub.mz")
#: paper Table 5: maximum estimated Nb/rev hub force, % of take-off weight (phase 0)
TABLE5_PERCENT_TOW = (3.6, 1.4, 16.4)

Profile = float | np.ndarray | Callable[[np.ndarray], np.ndarray] | None


class HubLoadWarning(UserWarning):
    """Part of the hub load is not determined by the measurements (left out of the estimate)."""


def _units(channels: Sequence[str]) -> tuple[str, ...]:
    return tuple("N m" if c in HUB_MOMENTS else "N" for c in channels)


@dataclass(frozen=True, eq=False)
class HubLoads:
    """Hub loads at rotor harmonics.

    orders: ``(n_h,)`` harmonic orders (1 = Nb/rev); nb_rev_hz: blade-passage
    frequency at nominal rotor speed; channels: ``hub.fx`` ... (``hub.mx`` ...);
    phasors: complex ``[n_h x n_channels]`` peak amplitudes (N, N m).
    """

    orders: tuple[int, ...]
    nb_rev_hz: float
    channels: tuple[str, ...]
    phasors: np.ndarray
    units: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        P = np.array(self.phasors, dtype=complex, copy=True)
        if P.ndim != 2 or P.shape != (len(self.orders), len(self.channels)):
            raise InputError(f"hub loads: phasors must be [{len(self.orders)} harmonics x "
                             f"{len(self.channels)} channels], got shape {P.shape}")
        if not np.all(np.isfinite(P)):
            raise InputError("hub loads: phasors must be finite")
        if not (math.isfinite(self.nb_rev_hz) and self.nb_rev_hz > 0):
            raise InputError(f"hub loads: nb_rev_hz must be > 0, got {self.nb_rev_hz}")
        for c in self.channels:
            if c not in HUB_FORCES + HUB_MOMENTS:
                raise InputError(f"hub loads: unknown channel {c!r} (use {', '.join(HUB_FORCES + HUB_MOMENTS)})")
        if len(set(self.orders)) != len(self.orders) or any(int(o) <= 0 for o in self.orders):
            raise InputError(f"hub loads: harmonic orders must be unique positive integers, got {self.orders}")
        P.setflags(write=False)
        object.__setattr__(self, "phasors", P)
        object.__setattr__(self, "orders", tuple(int(o) for o in self.orders))
        object.__setattr__(self, "channels", tuple(self.channels))
        object.__setattr__(self, "units", tuple(self.units) or _units(self.channels))

    @property
    def frequencies_hz(self) -> np.ndarray:
        """Harmonic frequencies at nominal rotor speed, ``(n_h,)`` Hz."""
        return np.asarray(self.orders, dtype=float) * self.nb_rev_hz

    def amplitudes(self) -> np.ndarray:
        """Peak amplitudes ``[n_h x n_channels]``."""
        return np.abs(self.phasors)

    def scaled(self, factor: float) -> HubLoads:
        return HubLoads(self.orders, self.nb_rev_hz, self.channels, self.phasors * factor, self.units)

    def sample(self, sample_rate_hz: float, n_samples: int, first_sample_index: int = 0,
               speed_ratio: Profile = None, amplitude_scale: Profile = None, noise_rms: float = 0.0,
               seed: int | None = 0) -> np.ndarray:
        """Sampled hub loads ``[samples x channels]``.

        speed_ratio: rotor speed / nominal (float, ``(samples,)`` array or
        callable of time in s); amplitude_scale: factor on the loads (float,
        ``(samples,)`` or ``[samples x n_h]`` or callable of time returning
        either); noise_rms: white Gaussian noise added to every channel (N).
        Time of sample ``n`` is ``(first_sample_index + n) / sample_rate_hz``.
        """
        t = _time(sample_rate_hz, n_samples, first_sample_index)
        phi = rotor_phase(t, self.nb_rev_hz, speed_ratio)          # Nb/rev phase
        a = _amplitude(t, amplitude_scale, len(self.orders))
        out = np.zeros((t.size, len(self.channels)))
        for h, order in enumerate(self.orders):
            e = np.exp(1j * order * phi)
            out += a[:, h:h + 1] * np.real(self.phasors[h][None, :] * e[:, None])
        if noise_rms:
            out += np.random.default_rng(seed).standard_normal(out.shape) * noise_rms
        return out


def table5_hub_loads(tow_kg: float = 6500.0, nb_rev_hz: float = 25.0,
                     percent_tow: Sequence[float] = TABLE5_PERCENT_TOW,
                     phases_deg: Sequence[float] = (0.0, 0.0, 0.0), two_nb: bool = False,
                     two_nb_percent_tow: Sequence[float] | None = None,
                     two_nb_phases_deg: Sequence[float] = (0.0, 0.0, 0.0),
                     gravity_m_s2: float = G0) -> HubLoads:
    """Hub forces ``hub.fx/fy/fz`` at Nb/rev (and optionally 2Nb/rev) from % of TOW weight.

    percent_tow: (longitudinal, lateral, vertical), paper Table 5 by default;
    phases_deg: relative to the vertical component (default 0 as in the paper).
    two_nb_percent_tow: 2Nb/rev amplitudes (default: a quarter of the Nb/rev
    ones, an assumption of this project, not the paper's).
    """
    if not (tow_kg > 0 and math.isfinite(tow_kg)):
        raise InputError(f"hub loads: tow_kg must be > 0, got {tow_kg}")
    w = tow_kg * gravity_m_s2 / 100.0

    def phasor(pct: Sequence[float], ph: Sequence[float], what: str) -> np.ndarray:
        pct, ph = np.asarray(pct, dtype=float), np.asarray(ph, dtype=float)
        if pct.shape != (3,) or ph.shape != (3,):
            raise InputError(f"hub loads: {what} needs 3 values (longitudinal, lateral, vertical)")
        return pct * w * np.exp(1j * np.deg2rad(ph))

    rows = [phasor(percent_tow, phases_deg, "percent_tow/phases_deg")]
    orders = [1]
    if two_nb:
        pct2 = np.asarray(percent_tow, float) / 4.0 if two_nb_percent_tow is None else two_nb_percent_tow
        rows.append(phasor(pct2, two_nb_phases_deg, "two_nb_percent_tow/two_nb_phases_deg"))
        orders.append(2)
    return HubLoads(tuple(orders), nb_rev_hz, HUB_FORCES, np.vstack(rows))


# --------------------------------------------------------------------------- time helpers

def _time(sample_rate_hz: float, n_samples: int, first_sample_index: int = 0) -> np.ndarray:
    if not (math.isfinite(sample_rate_hz) and sample_rate_hz > 0):
        raise InputError(f"sample_rate_hz must be finite and > 0, got {sample_rate_hz}")
    return (first_sample_index + np.arange(int(n_samples))) / float(sample_rate_hz)


def _profile(t: np.ndarray, p: Profile, what: str) -> np.ndarray:
    if p is None:
        return np.ones_like(t)
    v = p(t) if callable(p) else p
    v = np.asarray(v, dtype=float)
    if v.ndim == 0:
        v = np.full(t.shape, float(v))
    if v.shape[0] != t.size:
        raise InputError(f"{what}: {v.shape[0]} values for {t.size} samples")
    if not np.all(np.isfinite(v)):
        raise InputError(f"{what}: values must be finite")
    return v


def _amplitude(t: np.ndarray, p: Profile, n_h: int) -> np.ndarray:
    a = _profile(t, p, "amplitude_scale")
    if a.ndim == 1:
        a = np.repeat(a[:, None], n_h, axis=1)
    if a.shape != (t.size, n_h):
        raise InputError(f"amplitude_scale: expected (samples,) or [samples x {n_h}], got {a.shape}")
    return a


def rotor_phase(t: np.ndarray, nb_rev_hz: float, speed_ratio: Profile = None) -> np.ndarray:
    """Nb/rev phase (rad) at times ``t``: ``2 pi nb_rev_hz * integral of the speed ratio``.

    Constant ratio: exact; varying ratio: trapezoidal integration from ``t[0]``
    (phase 0 at ``t = 0`` for a constant ratio).
    """
    t = np.asarray(t, dtype=float)
    r = _profile(t, speed_ratio, "speed_ratio")
    if speed_ratio is None or np.ndim(speed_ratio) == 0 and not callable(speed_ratio):
        return 2 * np.pi * nb_rev_hz * r * t
    if np.any(r <= 0):
        raise InputError("speed_ratio must be > 0")
    inc = np.concatenate([[0.0], 0.5 * (r[1:] + r[:-1]) * np.diff(t)])
    return 2 * np.pi * nb_rev_hz * (r[0] * t[0] + np.cumsum(inc))


# --------------------------------------------------------------------------- maps through a model

def forward_phasors(model: StateSpace, loads: HubLoads, outputs: Sequence[str],
                    speed_ratio: float = 1.0) -> np.ndarray:
    """Output phasors ``[n_h x n_outputs]`` (complex) of the hub loads through ``model``."""
    G = model.select(outputs=list(outputs), inputs=list(loads.channels)).freqresp(
        loads.frequencies_hz * speed_ratio)
    return np.einsum("hoi,hi->ho", G, loads.phasors)


@dataclass(frozen=True, eq=False)
class HubLoadEstimate:
    """Equivalent hub loads estimated from strut data.

    loads: the estimate (channels actually determined); undetermined: hub load
    channels left out (assumed zero: their effect is absorbed by the others);
    condition: ``(n_h,)`` condition number of the column-scaled strut
    response used; residual: ``(n_h,)`` relative least-squares residual of the
    strut phasors (a measure of how well the model explains the data).
    """

    loads: HubLoads
    undetermined: tuple[str, ...]
    condition: np.ndarray
    residual: np.ndarray
    strut_channels: tuple[str, ...]


def _scaled_cond(H: np.ndarray) -> float:
    n = np.linalg.norm(H, axis=0)
    if np.any(n == 0):
        return math.inf
    s = np.linalg.svd(H / n, compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else math.inf


def equivalent_hub_loads(model: StateSpace, strut_phasors: np.ndarray, frequencies_hz: Sequence[float],
                         strut_channels: Sequence[str], orders: Sequence[int] | None = None,
                         nb_rev_hz: float | None = None, moments: Sequence[str] = HUB_MOMENTS,
                         cond_limit: float = 30.0, warn: bool = True) -> HubLoadEstimate:
    """Least-squares equivalent hub loads from strut elongation phasors.

    strut_phasors: complex ``[n_h x n_struts]`` at ``frequencies_hz``
    (actual frequencies, e.g. Nb/rev at the measured rotor speed);
    strut_channels: the model outputs they correspond to. The three hub forces
    must be determined (full column rank, column-scaled condition number
    <= ``cond_limit`` at every harmonic) or :class:`InputError` is raised. Each
    candidate moment is then added, best conditioned first, only if the strut
    set still determines everything at every harmonic; the others are
    reported in ``undetermined`` (and with a :class:`HubLoadWarning`).
    """
    P = np.atleast_2d(np.asarray(strut_phasors, dtype=complex))
    f = np.atleast_1d(np.asarray(frequencies_hz, dtype=float))
    chans = tuple(strut_channels)
    if P.shape != (f.size, len(chans)):
        raise InputError(f"strut phasors must be [{f.size} harmonics x {len(chans)} struts], got {P.shape}")
    if not np.all(np.isfinite(P)):
        raise InputError("strut phasors must be finite")
    cand = list(HUB_FORCES) + [m for m in moments]
    Hall = model.select(outputs=list(chans), inputs=cand).freqresp(f)   # (n_h, n_s, n_c)
    col = {c: k for k, c in enumerate(cand)}

    def worst_cond(names: Sequence[str]) -> float:
        idx = [col[n] for n in names]
        if len(idx) > len(chans):
            return math.inf
        return max(_scaled_cond(Hall[h][:, idx]) for h in range(f.size))

    chosen = list(HUB_FORCES)
    c0 = worst_cond(chosen)
    if not c0 <= cond_limit:
        raise InputError(
            f"the strut channels {', '.join(chans)} do not determine the three hub forces "
            f"(scaled condition number {c0:.3g} > {cond_limit:g}); more or other struts are needed")
    remaining = [m for m in moments]
    while remaining:
        scored = sorted((worst_cond(chosen + [m]), m) for m in remaining)
        c, m = scored[0]
        if c > cond_limit:
            break
        chosen.append(m)
        remaining.remove(m)
    undetermined = tuple(m for m in moments if m not in chosen)
    if undetermined and warn:
        warnings.warn(
            f"hub moment(s) {', '.join(undetermined)} not determined by the strut set {', '.join(chans)} "
            f"(condition number > {cond_limit:g} when added): left out, i.e. assumed zero; the equivalent "
            "hub loads absorb their effect", HubLoadWarning, stacklevel=2)
    idx = [col[n] for n in chosen]
    X = np.zeros((f.size, len(chosen)), dtype=complex)
    cond = np.zeros(f.size)
    resid = np.zeros(f.size)
    for h in range(f.size):
        H = Hall[h][:, idx]
        X[h], *_ = np.linalg.lstsq(H, P[h], rcond=None)
        cond[h] = _scaled_cond(H)
        nrm = np.linalg.norm(P[h])
        resid[h] = np.linalg.norm(H @ X[h] - P[h]) / nrm if nrm > 0 else 0.0
    if orders is None:
        orders = tuple(range(1, f.size + 1))
    if nb_rev_hz is None:
        nb_rev_hz = float(f[0] / orders[0])
    loads = HubLoads(tuple(orders), float(nb_rev_hz), tuple(chosen), X)
    return HubLoadEstimate(loads, undetermined, cond, resid, chans)


def harmonic_phasors(x: np.ndarray, phase: np.ndarray, orders: Sequence[int] = (1,)) -> np.ndarray:
    """Least-squares phasors of ``x ~ c + sum_h Re(P_h exp(j order_h phase))``.

    x: ``[samples x channels]``; phase: ``(samples,)`` Nb/rev phase in rad (see
    :func:`rotor_phase`; the recorded rotor speed makes it exact under speed
    changes). Returns complex ``[n_h x channels]``.
    """
    x = np.asarray(x, dtype=float)
    if x.ndim == 1:
        x = x[:, None]
    ph = np.asarray(phase, dtype=float).reshape(-1)
    if ph.size != x.shape[0]:
        raise InputError(f"harmonic_phasors: {ph.size} phase values for {x.shape[0]} samples")
    cols = [np.ones_like(ph)]
    for o in orders:
        cols += [np.cos(o * ph), np.sin(o * ph)]
    X = np.column_stack(cols)
    coef, *_ = np.linalg.lstsq(X, x, rcond=None)
    return np.array([coef[1 + 2 * k] - 1j * coef[2 + 2 * k] for k in range(len(orders))])


def harmonic_response_series(model: StateSpace, loads: HubLoads, outputs: Sequence[str], sample_rate_hz: float,
                             n_samples: int, first_sample_index: int = 0, speed_ratio: Profile = None,
                             amplitude_scale: Profile = None, grid_step: float = 5e-4) -> np.ndarray:
    """Outputs ``[samples x outputs]`` for hub loads with slowly varying speed and amplitude.

    Quasi-steady harmonic synthesis: each harmonic passes through the model's
    frequency response at its *instantaneous* frequency (linear interpolation on
    a grid of relative step ``grid_step``), valid when speed and amplitude change
    slowly compared with the settling time of the lightly damped modes
    (``1/(zeta omega)`` ~ 0.4 s at 25 Hz for 1.5 %). No start-up transient.
    """
    t = _time(sample_rate_hz, n_samples, first_sample_index)
    r = _profile(t, speed_ratio, "speed_ratio")
    phi = rotor_phase(t, loads.nb_rev_hz, speed_ratio)
    a = _amplitude(t, amplitude_scale, len(loads.orders))
    sub = model.select(outputs=list(outputs), inputs=list(loads.channels))
    y = np.zeros((t.size, len(outputs)))
    for h, order in enumerate(loads.orders):
        f_inst = order * loads.nb_rev_hz * r
        lo, hi = float(f_inst.min()), float(f_inst.max())
        if hi - lo <= grid_step * lo:
            gp = sub.freqresp([0.5 * (lo + hi)])[0] @ loads.phasors[h]
            resp = np.broadcast_to(gp, (t.size, len(outputs)))
        else:
            n = int(math.ceil((hi - lo) / (grid_step * lo))) + 1
            grid = np.linspace(lo, hi, n)
            Gp = sub.freqresp(grid) @ loads.phasors[h]                   # (n, n_out)
            resp = np.empty((t.size, len(outputs)), dtype=complex)
            for k in range(len(outputs)):
                resp[:, k] = np.interp(f_inst, grid, Gp[:, k].real) + 1j * np.interp(f_inst, grid, Gp[:, k].imag)
        y += a[:, h:h + 1] * np.real(resp * np.exp(1j * order * phi)[:, None])
    return y
