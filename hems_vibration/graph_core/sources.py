"""Hub-load sources of the graph: harmonic model loads, strut elongations -> equivalent hub
forces, recorded floor accelerations. Hub-load blocks carry a ``rotor.phase`` channel (Nb/rev
phase, rad) next to the forces, so phasor estimates downstream follow rotor-speed changes."""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models
from hems_vibration.signal_block import Block
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.flight_test import ROTOR_SPEED, unit_factor
from hems_vibration.vehicle.sources import HUB_FORCES, equivalent_hub_loads, harmonic_phasors, table5_hub_loads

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
    """The last ``window_s`` of samples and phases (restarted by a gap)."""

    def __init__(self, window_s: float) -> None:
        self.window_s = window_s
        self.x: np.ndarray | None = None
        self.ph = np.zeros(0)
        self.next: int | None = None
        self.fs = 0.0

    def add(self, x: np.ndarray, ph: np.ndarray, block: Block) -> None:
        keep = max(2, int(round(self.window_s * block.sample_rate_hz)))
        if self.x is None or self.next != block.first_sample_index or self.x.shape[1] != x.shape[1]:
            self.x, self.ph = np.zeros((0, x.shape[1])), np.zeros(0)
        self.x = np.vstack([self.x, x])[-keep:]
        self.ph = np.concatenate([self.ph, ph])[-keep:]
        self.next = block.next_sample_index
        self.fs = block.sample_rate_hz

    @property
    def duration_s(self) -> float:
        return 0.0 if self.x is None else self.x.shape[0] / self.fs

    def frequency_hz(self) -> float:
        """Mean Nb/rev frequency over the window (phase slope)."""
        return float((self.ph[-1] - self.ph[0]) / (len(self.ph) - 1) * self.fs / (2 * np.pi))

    def phasors(self) -> np.ndarray:
        assert self.x is not None
        return harmonic_phasors(self.x, self.ph)[0]

    def refine_frequency(self, span: float = 0.03, points: int = 61) -> None:
        """Without a recorded rotor speed: replace the nominal phase by the best-fitting constant
        Nb/rev frequency within +-``span`` (most signal power explained), so a rotor running
        1-2 % off nominal does not smear the window's phasors."""
        assert self.x is not None
        f0 = self.frequency_hz()
        n = (self.ph - self.ph[0]) / (2 * np.pi * f0) * self.fs  # sample offsets in the window
        x = self.x - self.x.mean(axis=0)

        def power(f: float) -> float:
            return float(np.sum(np.abs(harmonic_phasors(x, 2 * np.pi * f * n / self.fs)[0]) ** 2))

        grid = f0 * (1 + np.linspace(-span, span, points))
        best = grid[int(np.argmax([power(f) for f in grid]))]
        step = grid[1] - grid[0]
        for _ in range(20):  # golden-section polish within one grid step
            lo, hi = best - step, best + step
            a, b = hi - 0.618 * (hi - lo), lo + 0.618 * (hi - lo)
            best, step = (a, step * 0.618) if power(a) > power(b) else (b, step * 0.618)
        t0 = self.ph[0] / (2 * np.pi * f0)  # nominal phase = 2 pi f0 t: keep absolute time
        self.ph = 2 * np.pi * best * (t0 + n / self.fs)


class StrutToHub:
    """Strut elongations -> equivalent hub forces, block by block.

    Over the last ``window_s`` of data (block included) the Nb/rev phasor of every
    strut channel is estimated by least squares against the rotor phase, the
    hub-force phasors follow by least squares through the coupled model's strut
    response at the window's Nb/rev frequency
    (:func:`hems_vibration.vehicle.sources.equivalent_hub_loads`, forces only: four
    axial struts do not determine the moments well), and the block's hub forces
    are synthesised from them along the rotor phase. Output channels
    ``hub.fx/fy/fz`` and ``rotor.phase``.
    """

    def __init__(self, model: StateSpace, strut_channels: Sequence[str], scale: Sequence[float],
                 nb_rev_hz: float, window_s: float, blades: int = 5) -> None:
        self.model = model
        self.channels = tuple(strut_channels)
        self.scale = np.asarray(scale, dtype=float)
        self.phase = RotorPhase(nb_rev_hz, blades)
        self.window = _Window(window_s)
        self.phasors = np.zeros(3, dtype=complex)
        self.frequency_hz = nb_rev_hz
        self._H: dict[float, np.ndarray] = {}
        self._check(nb_rev_hz)

    def _check(self, f: float) -> None:
        equivalent_hub_loads(self.model, np.ones((1, len(self.channels))), [f], self.channels, moments=(),
                             warn=False)

    def __call__(self, block: Block) -> Block:
        x = block.select(self.channels) * self.scale[None, :]
        ph = self.phase(block)
        self.window.add(x, ph, block)
        f = self.window.frequency_hz()
        est = equivalent_hub_loads(self.model, self.window.phasors()[None, :], [f], self.channels,
                                   moments=(), warn=False)
        F = est.loads.phasors[0]
        self.phasors, self.frequency_hz = F, f
        hub = np.real(F[None, :] * np.exp(1j * ph)[:, None])
        return replace(block, data=np.column_stack([hub, ph]), channels=HUB_FORCES + (PHASE,),
                       units=("N",) * 3 + ("rad",))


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
