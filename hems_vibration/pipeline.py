"""ROS-free core of the live node graph, shared by the nodes and the offline twin.

The graph (DESIGN.md section 8) is a chain of stateful stream stages; each
stage lives here as a plain object fed :class:`~hems_vibration.signal_block.Block`
s, so the nodes are thin shells and ``replay`` computes the very same numbers
without DDS:

- hub-load sources (``model`` harmonic loads, ``strut_bag`` strut elongations
  -> equivalent hub forces, ``floor_bag`` recorded floor accelerations as they are);
- :class:`VehicleStream`: the vehicle ROM coupled with the subjects of the active
  layout, discretised once per layout (first-order hold), hub-load blocks in, floor
  acceleration blocks of the attachment points in use out; a layout change
  re-couples and keeps the vehicle states and those of unchanged subjects;
- :class:`SubjectFilter`: one subject's rating-point transmissibility applied to
  the floor channels it needs, gaps detected from ``first_sample_index`` and
  passed on, never filled;
- :class:`RaterBank`: one streaming ISO 2631 rater per subject, ratings per
  block, the vibration index per second of *data* time (so a replay gives the
  same numbers every time), gaps excluded from exposure;
- :func:`rank_layouts`: the candidate layouts ranked for an estimated hub-force
  phasor set; :func:`replay`: the offline twin.

Channel names follow the naming contract: floor accelerations ``3L.z:acc``,
hub forces ``hub.fx``, strut elongations ``strut1:elongation``, rating points
``seat.z:acc``. Time is data time: sample ``n`` is at ``n / sample_rate_hz``.

Discretisation is a first-order hold (see :data:`HOLD`). Rotor phase:
hub-load blocks carry a ``rotor.phase`` channel (Nb/rev phase, rad) next to
the forces, so phasor estimates downstream follow rotor-speed changes.
"""

from __future__ import annotations

import importlib
import importlib.util
import math
import sys
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field, replace
from fractions import Fraction
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration import iso2631
from hems_vibration.errors import InputError
from hems_vibration.layouts.cost import TABLE6, vibration_index
from hems_vibration.layouts.evaluate import Excitation, Plant, attached_floor_acc, plant_compliance
from hems_vibration.rating_stream import ChannelRating, StreamingRater
from hems_vibration.signal_block import Block, sample_time_ns
from hems_vibration.simulate import StreamingSimulator
from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import FeedbackElement, impedance, transmissibility
from hems_vibration.vehicle.flight_test import ROTOR_SPEED, unit_factor
from hems_vibration.vehicle.sources import (G0, HUB_FORCES, equivalent_hub_loads,  # noqa: F401 (G0 re-exported)
                                            harmonic_phasors, table5_hub_loads)

PHASE = "rotor.phase"   # Nb/rev phase, rad
SPEED = ROTOR_SPEED     # rotor speed, rad/s (recorded with strut data)
EU_ACTION = iso2631.EU_ACTION_A8
EU_LIMIT = iso2631.EU_LIMIT_A8
SOURCES = ("model", "strut_bag", "floor_bag")
#: paper Table 6: cost per role group (pilot, crew, patient, equipment)
COSTS: dict[str, dict[str, float]] = {cid: dict(w) for cid, (_label, w) in TABLE6.items()}


# =============================================================== layout spec

@dataclass(frozen=True)
class Placement:
    """One subject of a layout: id, role and attachment points (e.g. ``("3L", "3R")``)."""

    subject_id: str
    role: str
    points: tuple[str, ...]

    @property
    def location(self) -> str:
        return "-".join(self.points)


@dataclass(frozen=True)
class LayoutSpec:
    """A cabin layout: which subject sits on which attachment points."""

    layout_id: str
    placements: tuple[Placement, ...]

    def __post_init__(self) -> None:
        object.__setattr__(self, "placements", tuple(self.placements))
        if not self.layout_id:
            raise InputError("layout: layout_id must not be empty")
        ids = [p.subject_id for p in self.placements]
        if len(set(ids)) != len(ids):
            raise InputError(f"layout {self.layout_id!r}: subject ids {ids} are not unique")
        for p in self.placements:
            if not p.subject_id or "/" in p.subject_id or ":" in p.subject_id:
                raise InputError(f"layout {self.layout_id!r}: invalid subject id {p.subject_id!r}")
            if not p.points or any(not q or "." in q or "-" in q for q in p.points):
                raise InputError(f"layout {self.layout_id!r}: subject {p.subject_id!r} has invalid "
                                 f"location {p.location!r} (points joined with '-', no dots)")

    @classmethod
    def from_lists(cls, layout_id: str, subject_ids: Sequence[str], roles: Sequence[str],
                   locations: Sequence[str]) -> LayoutSpec:
        """From the three parallel arrays of a CabinLayout (locations like ``"3L-3R"``)."""
        if not (len(subject_ids) == len(roles) == len(locations)):
            raise InputError(f"layout {layout_id!r}: subject_ids ({len(subject_ids)}), roles ({len(roles)}) "
                             f"and locations ({len(locations)}) differ in length")
        return cls(str(layout_id), tuple(Placement(str(s), str(r), tuple(str(loc).split("-")))
                                         for s, r, loc in zip(subject_ids, roles, locations)))

    @property
    def subject_ids(self) -> tuple[str, ...]:
        return tuple(p.subject_id for p in self.placements)

    @property
    def roles(self) -> tuple[str, ...]:
        return tuple(p.role for p in self.placements)

    @property
    def locations(self) -> tuple[str, ...]:
        return tuple(p.location for p in self.placements)

    def placement(self, subject_id: str) -> Placement | None:
        return next((p for p in self.placements if p.subject_id == subject_id), None)

    def points(self) -> tuple[str, ...]:
        """Attachment points in use, in order of first appearance."""
        seen: dict[str, None] = {}
        for p in self.placements:
            for q in p.points:
                seen.setdefault(q, None)
        return tuple(seen)


def layout_from_mapping(d: Mapping[str, Any], where: str = "layout") -> LayoutSpec:
    """LayoutSpec from ``{layout_id, subjects: [{id, role, location}]}`` (YAML form)."""
    try:
        subs = d["subjects"]
        return LayoutSpec.from_lists(str(d["layout_id"]), [s["id"] for s in subs], [s["role"] for s in subs],
                                     [s["location"] for s in subs])
    except (KeyError, TypeError) as exc:
        raise InputError(f"{where}: needs layout_id and subjects: [{{id, role, location}}] ({exc})") from None


# =============================================================== models

ElementFactory = Callable[[Placement], FeedbackElement]


@dataclass(frozen=True, eq=False)
class Models:
    """The dynamic models the graph needs.

    vehicle: the ROM (inputs ``hub.f*``, ``<dof>:force``; outputs ``<dof>:disp/vel/acc``,
    ``strutN:elongation``); make_element: subject placement -> FeedbackElement;
    plant_elements: feedback elements that belong to the plant (absorbers of the
    modified plant), coupled in every layout; candidates: the candidate layouts
    (ranked by the advisor; the first is the baseline of the normalisation).
    """

    vehicle: StateSpace
    make_element: ElementFactory
    plant_elements: tuple[FeedbackElement, ...] = ()
    plant_id: str = "nominal"
    candidates: tuple[LayoutSpec, ...] = ()
    _elements: dict = field(default_factory=dict, repr=False)
    _coupled: dict = field(default_factory=dict, repr=False)

    def plant(self) -> Plant:
        """The vehicle with the plant elements, as the layout evaluation takes it."""
        return Plant(self.plant_id, self.vehicle, tuple(self.plant_elements))

    def nominal(self) -> Models:
        """The same vehicle and subjects without the plant elements (the paper's normalisation plant)."""
        if not self.plant_elements:
            return self
        return replace(self, plant_elements=(), plant_id="nominal", _coupled={})

    def coupled(self, layout: LayoutSpec) -> StateSpace:
        """The closed loop of the vehicle with ``layout``'s subjects and the plant elements (cached)."""
        key = tuple((p.subject_id, p.role, p.points) for p in layout.placements)
        T = self._coupled.get(key)
        if T is None:
            T = couple_elements(self.vehicle, layout_elements(self, layout))
            T.modal_form  # decompose once: every sub-model selected from T shares it
            self._coupled[key] = T
        return T

    def element(self, p: Placement) -> FeedbackElement:
        """The (cached) feedback element of a placement."""
        key = (p.subject_id, p.role, p.points)
        e = self._elements.get(key)
        if e is None:
            e = self.make_element(p)
            if e.element_id != p.subject_id:
                raise InputError(f"element factory returned id {e.element_id!r} for subject {p.subject_id!r}")
            if e.rating is not None:
                e.rating.modal_form  # shared by every selection of the rating model
            self._elements[key] = e
        return e


def resolve_callable(spec: str) -> Callable[..., Any]:
    """``"pkg.module:function"`` or ``"/path/file.py:function"`` -> the function."""
    if ":" not in spec:
        raise InputError(f"{spec!r}: expected 'module:function' or 'file.py:function'")
    mod_name, func = spec.rsplit(":", 1)
    if mod_name.endswith(".py"):
        path = Path(mod_name)
        if not path.is_file():
            raise InputError(f"{spec!r}: no such file {path}")
        name = f"_hems_plugin_{abs(hash(str(path.resolve())))}"
        mod = sys.modules.get(name)
        if mod is None:
            s = importlib.util.spec_from_file_location(name, path)
            assert s is not None and s.loader is not None
            mod = importlib.util.module_from_spec(s)
            sys.modules[name] = mod
            s.loader.exec_module(mod)
    else:
        try:
            mod = importlib.import_module(mod_name)
        except ImportError as exc:
            raise InputError(f"{spec!r}: cannot import {mod_name}: {exc}") from None
    try:
        return getattr(mod, func)
    except AttributeError:
        raise InputError(f"{spec!r}: module {mod_name} has no {func!r}") from None


_MODELS_CACHE: dict[tuple[str, bool], Models] = {}


def load_models(spec: str, vehicle: bool = True, **kwargs: Any) -> Models:
    """Models from a spec string.

    ``"demo"`` / ``"demo_modified"``: the project's demo helicopter and subject library
    (``hems_vibration.vehicle`` / ``hems_vibration.subjects``); ``"module:function"``
    or ``"file.py:function"``: a function returning :class:`Models` (called with
    ``vehicle=False`` by nodes that need only the subjects, so it may skip the vehicle).
    """
    key = (spec, vehicle)
    if not kwargs and key in _MODELS_CACHE:  # one process composing several nodes builds them once
        return _MODELS_CACHE[key]
    m = _load_models(spec, vehicle=vehicle, **kwargs)
    if not kwargs:
        _MODELS_CACHE[key] = m
    return m


def _load_models(spec: str, **kwargs: Any) -> Models:
    if spec in ("demo", "demo_modified"):
        return demo_models(modified=spec == "demo_modified", **kwargs)
    models = resolve_callable(spec)(**kwargs)
    if not isinstance(models, Models):
        raise InputError(f"models {spec!r}: returned {type(models).__name__}, not pipeline.Models")
    return models


def demo_models(modified: bool = False, vehicle: bool = True, cabin_path: str | Path | None = None) -> Models:
    """The demo helicopter, the demo cabin's subjects and its candidate layouts.

    Vehicle: :func:`hems_vibration.vehicle.demo_helicopter.load_demo_helicopter`; cabin:
    ``config/cabin/demo_cabin.yaml``, candidates from the layout enumerator (the
    paper's eight), elements from :func:`hems_vibration.layouts.elements.default_builder`;
    ``modified``: plus one tuned absorber per strut (:mod:`hems_vibration.vehicle.modified`).
    """
    from hems_vibration.layouts.cabin import load_cabin
    from hems_vibration.layouts.elements import default_builder
    from hems_vibration.resources import data_path
    from hems_vibration.layouts.enumerate import enumerate_layouts

    cabin = load_cabin(Path(cabin_path) if cabin_path else data_path("config/cabin/demo_cabin.yaml"))
    specs = {s.subject_id: s for s in cabin.subjects}
    cands = tuple(LayoutSpec.from_lists(lay.layout_id, list(lay.subject_ids),
                                        [specs[s].role for s in lay.subject_ids],
                                        [lay.location(s) for s in lay.subject_ids])
                  for lay in enumerate_layouts(cabin))

    def make(p: Placement) -> FeedbackElement:
        if p.subject_id not in specs:
            raise InputError(f"subject {p.subject_id!r} is not in the demo cabin ({', '.join(specs)})")
        return default_builder(cabin, specs[p.subject_id], p.points)

    veh = None
    plant: tuple[FeedbackElement, ...] = ()
    if vehicle:
        from hems_vibration.vehicle.demo_helicopter import load_demo_helicopter

        heli = load_demo_helicopter()
        veh = heli.rom
        if modified:
            from hems_vibration.vehicle.modified import strut_absorbers

            plant = strut_absorbers(heli)
    return Models(vehicle=veh, make_element=make, plant_elements=plant,  # type: ignore[arg-type]
                  plant_id="modified" if modified else "nominal", candidates=cands)


# =============================================================== coupling and simulation

def couple_elements(G: StateSpace, elements: Sequence[FeedbackElement]) -> StateSpace:
    """Closed loop of ``G`` with ``elements`` (:func:`hems_vibration.coupling.couple`).

    States are stacked ``[vehicle, element 1, element 2, ...]``, which is what lets
    :class:`VehicleStream` carry states across a layout change.
    """
    from hems_vibration.coupling import couple

    return couple(G, list(elements)) if elements else G


#: input hold of every discretisation in the graph. Why not zero-order hold: a ZOH
#: model of sampled *continuous* signals lags by half a sample (4.5 degrees at
#: 25 Hz and 1 kHz) on its state path but not on its feedthrough ``D``
#: (accelerations), which skews phases between channels; the triangle hold has no
#: such delay and is still causal, so it streams block by block.
HOLD = "foh"


def streaming(ss: StateSpace, sample_rate_hz: float, x0: np.ndarray | None = None) -> StreamingSimulator:
    """The graph's block simulator of ``ss`` (first-order hold, modal; :mod:`hems_vibration.simulate`).

    Results do not depend on how a record is cut into blocks; the state carried is
    the causal FOH state (``scipy.signal.cont2discrete(method="foh")``'s).
    """
    return StreamingSimulator(ss, sample_rate_hz, x0=x0, hold=HOLD)


# =============================================================== hub-load sources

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


# =============================================================== vehicle stream

def layout_elements(models: Models, layout: LayoutSpec) -> list[FeedbackElement]:
    return [models.element(p) for p in layout.placements] + list(models.plant_elements)


def used_dofs(models: Models, layout: LayoutSpec) -> tuple[str, ...]:
    """Attachment DOFs the subjects of ``layout`` use, in layout order."""
    seen: dict[str, None] = {}
    for p in layout.placements:
        for d in models.element(p).dofs:
            seen.setdefault(d, None)
    return tuple(seen)


class VehicleStream:
    """Vehicle ROM coupled with the active layout: hub-force blocks -> floor acceleration blocks.

    Outputs ``<dof>:acc`` (m/s^2) of every attachment DOF of the layout's subjects.
    """

    def __init__(self, models: Models, layout: LayoutSpec, sample_rate_hz: float,
                 inputs: Sequence[str] = HUB_FORCES) -> None:
        self.models = models
        self.sample_rate_hz = float(sample_rate_hz)
        self.inputs = tuple(inputs)
        self.layout: LayoutSpec | None = None
        self._sim: StreamingSimulator | None = None
        self._blocks: dict[str, tuple[int, int]] = {}
        self.set_layout(layout)

    def set_layout(self, layout: LayoutSpec) -> None:
        """Re-couple for ``layout``; vehicle states and those of unchanged subjects carry on."""
        elems = layout_elements(self.models, layout)
        T = self.models.coupled(layout)
        self.dofs = used_dofs(self.models, layout)
        self.channels = tuple(f"{d}:acc" for d in self.dofs)
        sub = T.select(outputs=list(self.channels), inputs=list(self.inputs))
        x = np.zeros(T.n_states)
        nv = self.models.vehicle.n_states
        blocks: dict[str, tuple[int, int]] = {}
        pos = nv
        for p, e in zip(list(layout.placements) + [None] * len(self.models.plant_elements), elems):
            key = f"{e.element_id}@{'-'.join(e.dofs)}"
            blocks[key] = (pos, pos + e.ks.n_states)
            pos += e.ks.n_states
        if self._sim is not None:
            x_old = self._sim.state
            x[:nv] = x_old[:nv]
            for key, (a, b) in blocks.items():
                if key in self._blocks:
                    oa, ob = self._blocks[key]
                    x[a:b] = x_old[oa:ob]
        self._sim, self._blocks, self.layout = streaming(sub, self.sample_rate_hz, x), blocks, layout

    def step(self, hub: Block) -> Block:
        """Floor accelerations for one hub-force block (same indices, stamps, flags)."""
        if hub.sample_rate_hz != self.sample_rate_hz:
            raise InputError(f"hub-load block at {hub.sample_rate_hz} Hz, vehicle discretised at "
                             f"{self.sample_rate_hz} Hz")
        assert self._sim is not None
        y = self._sim.step(hub.select(self.inputs))
        return replace(hub, data=y, channels=self.channels, units=("m/s^2",) * len(self.channels))


# =============================================================== subject filter

@dataclass(frozen=True)
class Gap:
    """Samples lost before a block: ``[first_sample_index, first_sample_index + samples)``."""

    first_sample_index: int
    samples: int


class GapTracker:
    """Detects gaps (and restarts) in a stream from ``first_sample_index``."""

    def __init__(self) -> None:
        self.next_index: int | None = None
        self.lost_samples = 0
        self.gaps: list[Gap] = []

    def check(self, block: Block) -> Gap | None:
        gap = None
        if self.next_index is not None and block.first_sample_index > self.next_index:
            gap = Gap(self.next_index, block.first_sample_index - self.next_index)
            self.lost_samples += gap.samples
            self.gaps.append(gap)
        elif self.next_index is not None and block.first_sample_index < self.next_index:
            raise InputError(f"block sequence {block.sequence} starts at sample {block.first_sample_index}, "
                             f"before the end of the previous block ({self.next_index}): stream went back")
        self.next_index = block.next_sample_index
        return gap


class SubjectFilter:
    """One subject's rating-point transmissibility applied to floor acceleration blocks.

    Output channels are the element's rating outputs (``seat.z:acc`` ...). A gap in
    the input keeps the gap in the output (same ``first_sample_index``) — nothing is
    filled; the filter state carries over it (a continuous-signal assumption).
    """

    def __init__(self, element: FeedbackElement) -> None:
        if element.rating is None:
            raise InputError(f"subject {element.element_id!r} has no rating point")
        self.element = element
        self.inputs = tuple(element.rating.inputs)
        self.channels = tuple(r.output for r in element.rating_spec) or tuple(element.rating.outputs)
        self._sim: StreamingSimulator | None = None
        self.gaps = GapTracker()

    def step(self, floor: Block) -> tuple[Block, Gap | None]:
        gap = self.gaps.check(floor)
        if self._sim is None or self._sim.sample_rate_hz != floor.sample_rate_hz:
            # a new rate: the state carries over (same continuous model, same coordinates)
            x = None if self._sim is None else self._sim.state
            self._sim = streaming(self.element.rating.select(outputs=list(self.channels)), floor.sample_rate_hz, x)
        y = self._sim.step(floor.select(self.inputs))
        return replace(floor, data=y, channels=self.channels, units=("m/s^2",) * len(self.channels)), gap


# =============================================================== streaming rater

def weighting_gain(weighting: str, freqs_hz: float | np.ndarray) -> np.ndarray:
    """|W(f)| of the analog ISO weighting, shape of ``freqs_hz`` (at least 1-D)."""
    from hems_vibration.weighting import frequency_response

    return np.abs(frequency_response(weighting, np.atleast_1d(np.asarray(freqs_hz, dtype=float))))


@dataclass(frozen=True)
class Metrics:
    """Running ISO 2631 metrics of one weighted channel (m/s^2, VDV m/s^1.75, A(8) m/s^2).

    The SubjectRating view of a :class:`hems_vibration.rating_stream.ChannelRating`:
    running_rms: exponential, tau = 1 s (ISO 2631-1 Eq. 3); mtvv: its maximum so far;
    a8: daily exposure *projected* to an 8 h day at this a_w (SubjectRating.a8: equals a_w),
    what the EU action/limit values are checked against while the flight goes on.
    """

    exposure_s: float
    aw: float
    running_rms: float
    mtvv: float
    vdv: float
    crest_factor: float
    a8: float = 0.0
    lost_s: float = 0.0
    comfort: str = ""

    @classmethod
    def of(cls, r: ChannelRating | None) -> Metrics:
        """From a rater's current rating (None: nothing rated yet)."""
        if r is None:
            return cls(0, 0, 0, 0, 0, 0, comfort="; ".join(iso2631.comfort_labels(0.0)))
        crest = r.crest_factor if math.isfinite(r.crest_factor) else 0.0
        return cls(exposure_s=r.exposure_s, aw=r.aw, running_rms=r.running_rms_exp, mtvv=r.mtvv_exp,
                   vdv=r.vdv, crest_factor=crest, a8=r.aw, lost_s=r.gap_s, comfort="; ".join(r.comfort))


def make_rater(weighting: str, k: float, sample_rate_hz: float) -> StreamingRater:
    """A one-channel (``"a"``) streaming rater (weighting, posture factor k, at ``sample_rate_hz``)."""
    return StreamingRater(("a",), sample_rate_hz, weighting, k)


# =============================================================== rater bank

@dataclass(frozen=True)
class RatingValue:
    """SubjectRating content for one subject at data time ``stamp_ns``."""

    subject_id: str
    role: str
    location: str
    weighting: str
    k_factor: float
    stamp_ns: int
    metrics: Metrics

    @property
    def a8(self) -> float:
        return self.metrics.a8

    @property
    def comfort(self) -> str:
        return self.metrics.comfort

    def as_dict(self) -> dict[str, Any]:
        m = self.metrics
        return {"subject_id": self.subject_id, "role": self.role, "location": self.location,
                "weighting": self.weighting, "k_factor": self.k_factor, "exposure_s": m.exposure_s,
                "aw": m.aw, "running_rms": m.running_rms, "mtvv": m.mtvv, "vdv": m.vdv,
                "crest_factor": m.crest_factor, "a8": self.a8, "comfort": self.comfort, "lost_s": m.lost_s}


@dataclass(frozen=True)
class VIValue:
    """VibrationIndex content at data time ``stamp_ns`` (end of the second rated)."""

    layout_id: str
    cost_id: str
    stamp_ns: int
    vi: float
    subject_ids: tuple[str, ...]
    aw: tuple[float, ...]
    cost: tuple[float, ...]


def cost_vector(layout: LayoutSpec, cost: Mapping[str, float]) -> tuple[float, ...]:
    """Diagonal of W per subject from a cost per role (unknown roles cost 1)."""
    return tuple(float(cost.get(r, 1.0)) for r in layout.roles)


class _SubjectRater:
    def __init__(self, placement: Placement, weighting: str, k: float, channel: str) -> None:
        self.placement = placement
        self.weighting = weighting
        self.k = k
        self.channel = channel
        self.rater: Any = None
        self.gaps = GapTracker()
        self.stream_start_ns = 0
        self.fs = 0.0
        self.aw_at: dict[int, float] = {}  # second k -> a_w at data time (k+1) s
        self.ended = False

    def boundary(self, k: int) -> int:
        return math.ceil(Fraction(k + 1) * Fraction(self.fs))


class RaterBank:
    """One streaming rater per subject of the active layout, VI per second of data.

    ``feed`` a subject's rating-point block; it returns that subject's rating after
    the block. ``pop_vi`` returns the VI values of every second of data that all
    subjects have completed; ``final_vi`` the VI at the end of the stream.
    """

    def __init__(self, models: Models, layout: LayoutSpec, cost: Mapping[str, float],
                 cost_id: str = "equal") -> None:
        self.models = models
        self.cost = dict(cost)
        self.cost_id = cost_id
        self.raters: dict[str, _SubjectRater] = {}
        self._next_second = 0
        self._last_vi: VIValue | None = None
        self.layout = layout
        self.set_layout(layout)

    def set_layout(self, layout: LayoutSpec) -> None:
        """Unchanged subjects (same id and location) keep their raters; moved or new ones start anew."""
        new: dict[str, _SubjectRater] = {}
        for p in layout.placements:
            old = self.raters.get(p.subject_id)
            if old is not None and old.placement == p:
                new[p.subject_id] = old
                continue
            e = self.models.element(p)
            if not e.rating_spec:
                raise InputError(f"subject {p.subject_id!r}: no rating point to rate")
            r = e.rating_spec[0]
            new[p.subject_id] = _SubjectRater(p, r.weighting, float(r.k), r.output)
        self.raters, self.layout = new, layout

    def feed(self, subject_id: str, block: Block) -> RatingValue:
        sr = self.raters.get(subject_id)
        if sr is None:
            raise InputError(f"rater: subject {subject_id!r} is not in layout {self.layout.layout_id!r}")
        if sr.rater is None:
            sr.rater = make_rater(sr.weighting, sr.k, block.sample_rate_hz)
            sr.fs = block.sample_rate_hz
            sr.stream_start_ns = block.stream_start_ns
            if block.first_sample_index:
                # joined mid-stream: seconds already past are not this subject's
                sr.gaps.next_index = block.first_sample_index
        gap = sr.gaps.check(block)
        if gap is not None:
            self._advance(sr, gap.first_sample_index, gap.samples, None)
            sr.rater.gap(gap.samples)
        x = block.channel(sr.channel)
        self._advance(sr, block.first_sample_index, block.samples, x)
        if block.end_of_stream:
            sr.ended = True
        return self.rating(subject_id, block.end_ns)

    def _advance(self, sr: _SubjectRater, start: int, n: int, x: np.ndarray | None) -> None:
        """Feed samples [start, start+n) (``x`` None: a gap), recording a_w at every second crossed."""
        pos = 0
        while pos < n:
            sec = int(Fraction(start + pos) / Fraction(sr.fs))
            b = sr.boundary(sec)
            if b <= start + pos:  # exactly on a boundary: it belongs to the next second
                sec += 1
                b = sr.boundary(sec)
            take = min(n - pos, b - (start + pos))
            if x is not None:
                sr.rater.update(x[pos:pos + take])
            pos += take
            if start + pos == b:
                sr.aw_at[sec] = sr.rater.result("a").aw

    def rating(self, subject_id: str, stamp_ns: int) -> RatingValue:
        sr = self.raters[subject_id]
        m = Metrics.of(sr.rater.result("a") if sr.rater is not None else None)
        p = sr.placement
        return RatingValue(p.subject_id, p.role, p.location, sr.weighting, sr.k, stamp_ns, m)

    def pop_vi(self) -> list[VIValue]:
        """VI of each second all current subjects have completed, oldest first.

        A subject has completed second ``k`` once its data (or a declared gap) reached
        the end of that second; a subject that joined later counts with the a_w it had.
        """
        out = []
        cost = cost_vector(self.layout, self.cost)
        rs = list(self.raters.values())
        while rs and all(r.rater is not None and r.gaps.next_index is not None
                         and r.gaps.next_index >= r.boundary(self._next_second) for r in rs):
            k = self._next_second
            aws = tuple(r.aw_at.get(k, 0.0) for r in rs)
            stamp = sample_time_ns(rs[0].stream_start_ns, rs[0].boundary(k), rs[0].fs)
            out.append(self._vi(stamp, aws, cost))
            for r in rs:
                r.aw_at.pop(k, None)
            self._next_second += 1
        return out

    def _vi(self, stamp_ns: int, aws: tuple[float, ...], cost: tuple[float, ...]) -> VIValue:
        vi = float(sum(c * a * a for c, a in zip(cost, aws)))
        v = VIValue(self.layout.layout_id, self.cost_id, stamp_ns, vi, self.layout.subject_ids, aws, cost)
        self._last_vi = v
        return v

    @property
    def ended(self) -> bool:
        return bool(self.raters) and all(r.ended for r in self.raters.values())

    def final_vi(self) -> VIValue:
        """VI of the whole exposure so far (at the latest data time any subject reached)."""
        aws = tuple((r.rater.result("a").aw if r.rater is not None else 0.0) for r in self.raters.values())
        ends = [sample_time_ns(r.stream_start_ns, r.gaps.next_index, r.fs)
                for r in self.raters.values() if r.rater is not None and r.gaps.next_index is not None]
        return self._vi(max(ends, default=0), aws, cost_vector(self.layout, self.cost))

    def final_ratings(self) -> list[RatingValue]:
        out = []
        for sid, r in self.raters.items():
            end = sample_time_ns(r.stream_start_ns, r.gaps.next_index or 0, r.fs) if r.fs else 0
            out.append(self.rating(sid, end))
        return out


# =============================================================== ranking

@dataclass(frozen=True)
class LayoutScoreValue:
    layout_id: str
    subject_ids: tuple[str, ...]
    locations: tuple[str, ...]
    vi: float
    vi_normalized: float
    aw: tuple[float, ...]


@dataclass(frozen=True)
class RankingValue:
    plant_id: str
    cost_id: str
    baseline_layout_id: str
    layouts: tuple[LayoutScoreValue, ...]  # best first


def predict_aw(models: Models, layout: LayoutSpec, hub_phasors: np.ndarray, frequency_hz: float) -> np.ndarray:
    """a_w per subject of ``layout`` (its first rating point) for hub-force phasors (N) at one harmonic."""
    return layouts_aw(models, [layout], hub_phasors, frequency_hz)[0]


def layouts_aw(models: Models, layouts: Sequence[LayoutSpec], hub_phasors: np.ndarray,
               frequency_hz: float) -> list[np.ndarray]:
    """a_w per subject (first rating point) of each layout for hub-force phasors (N) at one harmonic.

    The layout evaluation of :mod:`hems_vibration.layouts.evaluate` (paper Eq. 6): the
    plant's compliance once over every DOF the layouts use, each layout's subject
    impedances attached, each subject's transmissibility in series and
    :func:`hems_vibration.iso2631.harmonic_aw`. Impedance and transmissibility of an
    element are computed once (``method="dense"``: the stretcher model is stiff).
    """
    f = np.array([float(frequency_hz)])
    dofs = tuple(dict.fromkeys(d for lay in layouts for d in used_dofs(models, lay)))
    exc = Excitation("hub", f, HUB_FORCES, np.asarray(hub_phasors, dtype=complex).reshape(1, 1, -1))
    comp = plant_compliance(models.plant(), dofs, exc)
    pos = {d: i for i, d in enumerate(dofs)}
    resp: dict[int, tuple[np.ndarray, np.ndarray]] = {}

    def response(e: FeedbackElement) -> tuple[np.ndarray, np.ndarray]:
        """(impedance [1 x d x d], primary rating row of the transmissibility [d]) at f."""
        if id(e) not in resp:
            row = e.rating.outputs.index(e.rating_spec[0].output)  # type: ignore[union-attr]
            resp[id(e)] = (impedance(e, f, method="dense"), transmissibility(e, f, method="dense")[0, row])
        return resp[id(e)]

    out = []
    for lay in layouts:
        elems = [models.element(p) for p in lay.placements]
        acc = attached_floor_acc(comp, elems, [response(e)[0] for e in elems])[0, :, 0]
        out.append(np.array([float(iso2631.harmonic_aw(f, np.array([response(e)[1] @ acc[[pos[d] for d in e.dofs]]]),
                                                       e.rating_spec[0].weighting, e.rating_spec[0].k))
                             for e in elems]))
    return out


def layout_vi(layout: LayoutSpec, cost: Mapping[str, float], aw: Sequence[float] | np.ndarray) -> float:
    """VI = y^T W y (:func:`hems_vibration.layouts.cost.vibration_index`), W diagonal by role."""
    return float(vibration_index(np.asarray(aw, dtype=float), np.diag(cost_vector(layout, cost))))


def rank_layouts(models: Models, candidates: Sequence[LayoutSpec], hub_phasors: np.ndarray,
                 frequency_hz: float, cost: Mapping[str, float], cost_id: str = "equal",
                 baseline_vi: float | None = None) -> RankingValue:
    """Candidates ranked by VI, best first; normalised by ``baseline_vi`` (default: the first candidate's VI).

    ``baseline_layout_id`` names the first candidate (of the nominal plant when the
    caller passes its VI as ``baseline_vi``).
    """
    if not candidates:
        raise InputError("ranking: no candidate layouts")
    scores = [(lay, layout_vi(lay, cost, aw), aw)
              for lay, aw in zip(candidates, layouts_aw(models, candidates, hub_phasors, frequency_hz))]
    base = baseline_vi if baseline_vi is not None else scores[0][1]
    ranked = sorted(scores, key=lambda s: s[1])
    return RankingValue(models.plant_id, cost_id, candidates[0].layout_id, tuple(
        LayoutScoreValue(lay.layout_id, lay.subject_ids, lay.locations, vi, vi / base if base else 0.0,
                         tuple(float(a) for a in aw)) for lay, vi, aw in ranked))


class PhasorEstimator:
    """Nb/rev phasors of a block stream over a sliding window of data (``window_s``).

    The rotor phase comes from the block (``rotor.phase`` / ``rotor.speed``) or is
    the nominal one; those channels are not estimated themselves.
    """

    def __init__(self, frequency_hz: float, window_s: float, blades: int = 5) -> None:
        self.window = _Window(window_s)
        self.phase = RotorPhase(frequency_hz, blades)
        self.channels: tuple[str, ...] = ()
        self.nominal = True

    def add(self, block: Block) -> None:
        chans = tuple(c for c in block.channels if c not in (PHASE, SPEED))
        self.window.add(block.select(chans), self.phase(block), block)
        self.channels = chans
        self.nominal = PHASE not in block.channels and SPEED not in block.channels

    @property
    def full(self) -> bool:
        return self.window.x is not None and self.window.duration_s >= self.window.window_s * (1 - 1e-9)

    def estimate(self) -> tuple[np.ndarray, float]:
        """(phasors [channels], Nb/rev frequency in Hz) of the current window."""
        w = self.window
        if self.nominal:
            # on a copy: the window keeps the nominal phases it is built from
            w = _Window(self.window.window_s)
            w.x, w.ph, w.fs, w.next = self.window.x, self.window.ph.copy(), self.window.fs, self.window.next
            w.refine_frequency()
        return w.phasors(), w.frequency_hz()


def hub_phasors_from_floor(models: Models, layout: LayoutSpec, floor_phasors: np.ndarray,
                           channels: Sequence[str], frequency_hz: float) -> np.ndarray:
    """Least-squares hub-force phasors from floor acceleration phasors through the coupled model
    of the aircraft as flown (the nominal plant with ``layout``)."""
    T = models.nominal().coupled(layout)
    H = T.select(outputs=list(channels), inputs=list(HUB_FORCES)).freqresp([frequency_hz])[0]
    F, *_ = np.linalg.lstsq(H, np.asarray(floor_phasors, dtype=complex), rcond=None)
    return F


class Advisor:
    """Layout advisor core: hub-force estimate -> ranking; re-rank on a move > threshold."""

    def __init__(self, models: Models, candidates: Sequence[LayoutSpec], frequency_hz: float,
                 window_s: float, threshold: float, cost: Mapping[str, float], cost_id: str) -> None:
        self.models = models
        self.candidates = tuple(candidates)
        self.frequency_hz = frequency_hz   # of the latest estimate (the window's Nb/rev)
        self.threshold = threshold
        self.cost, self.cost_id = dict(cost), cost_id
        self.estimator = PhasorEstimator(frequency_hz, window_s)
        self.ranked_for: np.ndarray | None = None
        self.ranking: RankingValue | None = None

    def add(self, block: Block, layout: LayoutSpec) -> RankingValue | None:
        """Add a hub-load block (``hub.f*``) or a floor block (``<dof>:acc``); a new ranking or None."""
        self.estimator.add(block)
        if not self.estimator.full:
            return None
        P, f = self.estimator.estimate()
        if all(c in self.estimator.channels for c in HUB_FORCES):
            F = P[[self.estimator.channels.index(c) for c in HUB_FORCES]]
        else:
            F = hub_phasors_from_floor(self.models, layout, P, self.estimator.channels, f)
        if self.ranked_for is not None:
            move = np.linalg.norm(F - self.ranked_for) / max(np.linalg.norm(self.ranked_for), 1e-300)
            if move <= self.threshold:
                return None
        self.ranked_for, self.frequency_hz = F, f
        base = None
        if self.models.plant_elements:  # normalise by the nominal plant's baseline layout (paper)
            nom = self.models.nominal()
            base = layout_vi(self.candidates[0], self.cost, predict_aw(nom, self.candidates[0], F, f))
        self.ranking = rank_layouts(self.models, self.candidates, F, f, self.cost, self.cost_id, baseline_vi=base)
        return self.ranking

    def predicted_vi(self, layout: LayoutSpec) -> float | None:
        if self.ranked_for is None:
            return None
        return layout_vi(layout, self.cost, predict_aw(self.models, layout, self.ranked_for, self.frequency_hz))


# =============================================================== configuration

@dataclass(frozen=True)
class GraphConfig:
    """Everything the graph and the offline twin need (units SI, times in s of data).

    models: spec for :func:`load_models`; layout_id: initial layout among the
    candidates ("" = the first; ``layout`` overrides it); source: ``model`` |
    ``strut_bag`` | ``floor_bag``; bag_path/bag_topic for the bag sources ("" =
    ``/hems/strut_elongation`` or ``/hems/floor_accel``); sample_rate_hz/duration_s
    for ``model`` (duration 0 = endless, live only); block_s: block length;
    nb_rev_hz: blade-passage frequency; tow_kg, rpm_variation, noise_fraction, seed:
    the model source's loads; hub_window_s: phasor window of the strut conversion;
    advisor_window_s and rerank_threshold (relative change of the hub phasors) for the
    advisor; cost_id one of :data:`COSTS`.
    """

    models: str = "demo"
    layout_id: str = ""
    source: str = "model"
    bag_path: str = ""
    bag_topic: str = ""
    sample_rate_hz: float = 1000.0
    duration_s: float = 10.0
    block_s: float = 1.0
    nb_rev_hz: float = 25.0
    tow_kg: float = 6500.0
    rpm_variation: float = 0.0
    noise_fraction: float = 0.0
    seed: int = 0
    hub_window_s: float = 1.0
    advisor_window_s: float = 2.0
    rerank_threshold: float = 0.05
    cost_id: str = "equal"
    layout: LayoutSpec | None = None

    def __post_init__(self) -> None:
        if self.source not in SOURCES:
            raise InputError(f"source must be one of {', '.join(SOURCES)}, got {self.source!r}")
        if self.source != "model" and not self.bag_path:
            raise InputError(f"source {self.source!r} needs bag_path")
        for name in ("sample_rate_hz", "block_s", "nb_rev_hz", "hub_window_s", "advisor_window_s"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InputError(f"{name} must be finite and > 0, got {v!r}")
        if self.cost_id not in COSTS:
            raise InputError(f"cost_id {self.cost_id!r} unknown (known: {', '.join(COSTS)})")

    @property
    def cost(self) -> dict[str, float]:
        return dict(COSTS[self.cost_id])

    @property
    def topic(self) -> str:
        return self.bag_topic or ("/hems/floor_accel" if self.source == "floor_bag" else "/hems/strut_elongation")

    def initial_layout(self, models: Models) -> LayoutSpec:
        if self.layout is not None:
            return self.layout
        if not models.candidates:
            raise InputError("no layout: the models have no candidate layouts")
        if not self.layout_id:
            return models.candidates[0]
        for c in models.candidates:
            if c.layout_id == self.layout_id:
                return c
        raise InputError(f"layout_id {self.layout_id!r} is not among the candidates "
                         f"({', '.join(c.layout_id for c in models.candidates)})")


SCALAR_FIELDS = tuple(f for f in GraphConfig.__dataclass_fields__ if f != "layout")


def config_from_mapping(d: Mapping[str, Any], where: str = "config") -> GraphConfig:
    """GraphConfig from a flat mapping; unknown keys are errors naming ``where``."""
    bad = sorted(set(d) - set(SCALAR_FIELDS))
    if bad:
        raise InputError(f"{where}: unknown key(s) {', '.join(bad)} (known: {', '.join(SCALAR_FIELDS)})")
    kw = {}
    for k, v in d.items():
        default = GraphConfig.__dataclass_fields__[k].default
        try:
            kw[k] = type(default)(v) if not isinstance(v, bool) else v
        except (TypeError, ValueError):
            raise InputError(f"{where}: {k} = {v!r} is not a {type(default).__name__}") from None
    if "bag_path" in kw:
        kw["bag_path"] = resolve_bag_path(kw["bag_path"])
    return GraphConfig(**kw)


def load_params_file(path: str | Path, nodes: Sequence[str] = ()) -> dict[str, Any]:
    """Parameters of a ROS 2 params file: the ``/**`` section, then each node's section in ``nodes``."""
    import yaml

    from hems_vibration.yamlio import safe_load

    p = Path(path)
    if not p.is_file():
        raise InputError(f"config file {str(p)!r} does not exist")
    try:
        doc = safe_load(p.read_text()) or {}
    except yaml.YAMLError as exc:
        raise InputError(f"{p}: not valid YAML: {exc}") from None
    if not isinstance(doc, Mapping):
        raise InputError(f"{p}: expected a mapping of node sections at the top level")
    out: dict[str, Any] = {}
    for key in ("/**", *nodes, *(f"/{n}" for n in nodes)):
        sec = doc.get(key)
        if sec is None:
            continue
        if not isinstance(sec, Mapping) or not isinstance(sec.get("ros__parameters"), Mapping):
            raise InputError(f"{p}: section {key!r} needs a 'ros__parameters' mapping")
        out.update(sec["ros__parameters"])
    return out


def config_from_params_file(path: str | Path, nodes: Sequence[str] = ("vehicle",)) -> GraphConfig:
    """GraphConfig from the graph fields of a ROS 2 params file (other node parameters ignored)."""
    params = load_params_file(path, nodes)
    return config_from_mapping({k: v for k, v in params.items() if k in SCALAR_FIELDS}, str(path))


# =============================================================== offline twin

def resolve_bag_path(path: str) -> str:
    """A relative bag path as given (cwd), else relative to the source tree / installed share dir."""
    from hems_vibration.resources import data_path

    p = Path(path)
    if not path or p.is_absolute() or p.exists():
        return path
    try:
        return str(data_path(p))
    except FileNotFoundError:
        return path  # reported by check_source, naming the path as given


def check_source(cfg: GraphConfig) -> None:
    """Fail early, naming bag and topic, for a missing/unreadable bag or a topic of the wrong type."""
    if cfg.source == "model":
        return
    from hems_vibration import bagio

    have = bagio.topics(cfg.bag_path)
    if cfg.topic not in have:
        raise InputError(f"{cfg.bag_path}: no topic {cfg.topic!r} in the bag (topics: {', '.join(sorted(have)) or 'none'})")
    if have[cfg.topic] != bagio.SIGNAL_BLOCK:
        raise InputError(f"{cfg.bag_path}: topic {cfg.topic!r} has message type {have[cfg.topic]}, "
                         f"expected {bagio.SIGNAL_BLOCK}")


def hub_blocks(cfg: GraphConfig, models: Models, layout: LayoutSpec) -> tuple[Iterator[Block], Any]:
    """Source blocks for ``cfg`` and the converter state (StrutToHub or None).

    ``model`` and ``strut_bag`` give hub-force blocks; ``floor_bag`` floor blocks.
    """
    from hems_vibration import bagio

    if cfg.source == "model":
        loads = table5_loads(cfg.tow_kg, cfg.nb_rev_hz, rpm_variation=cfg.rpm_variation,
                             noise_fraction=cfg.noise_fraction, seed=cfg.seed)
        return model_source(loads, cfg.sample_rate_hz, cfg.duration_s, cfg.block_s), None
    topic = cfg.topic
    raw = rechunk(bagio.read_blocks(cfg.bag_path, topic), cfg.block_s)
    if cfg.source == "floor_bag":
        return (floor_channels(b) for b in raw), None
    state: dict[str, Any] = {}

    def convert() -> Iterator[Block]:
        where = f"{cfg.bag_path}: topic {topic!r}"
        for b in raw:
            if "conv" not in state:
                # the equivalent hub forces are those of the cabin flown: the initial layout
                chans = strut_channels_of(b, where)
                scale = [unit_factor(b.units[b.channels.index(c)], "length", f"{where}: channel {c!r}")
                         for c in chans]
                state["conv"] = StrutToHub(strut_model(models, layout, chans), chans, scale, cfg.nb_rev_hz,
                                           cfg.hub_window_s)
            yield state["conv"](b)
    return convert(), state


def rechunk(blocks: Iterable[Block], block_s: float) -> Iterator[Block]:
    """Re-cut a stream into blocks of ``block_s``; a gap or channel change flushes (sequence renumbered).

    Cuts depend only on sample indices, so the graph and the replay see the same blocks;
    gaps stay gaps (the next block starts at the later ``first_sample_index``).
    """
    seq = 0
    nb = 0
    pending: Block | None = None

    def emit(b: Block, eos: bool) -> Block:
        nonlocal seq
        out = replace(b, sequence=seq, end_of_stream=eos)
        seq += 1
        return out

    for b in blocks:
        if nb == 0:
            nb = max(1, int(round(block_s * b.sample_rate_hz)))
        if pending is not None and (b.first_sample_index != pending.next_sample_index
                                    or b.channels != pending.channels or b.units != pending.units):
            yield emit(pending, False)
            pending = None
        pending = b if pending is None else replace(pending, data=np.vstack([pending.data, b.data]))
        while pending is not None and pending.samples >= nb:
            head = replace(pending, data=pending.data[:nb])
            rest = pending.data[nb:]
            if rest.shape[0] == 0:
                yield emit(head, b.end_of_stream)
                pending = None
            else:
                yield emit(head, False)
                pending = replace(pending, data=rest, first_sample_index=pending.first_sample_index + nb)
        if b.end_of_stream and pending is not None:
            yield emit(pending, True)
            pending = None
    if pending is not None:
        yield emit(pending, True)


@dataclass(frozen=True)
class ReplayResult:
    """Final ratings, VI history and ranking of an offline run."""

    layout: LayoutSpec
    ratings: tuple[RatingValue, ...]
    vi: tuple[VIValue, ...]          # per second of data
    final_vi: VIValue
    ranking: RankingValue | None
    hub_phasors: np.ndarray | None
    floor: tuple[Block, ...] = ()    # floor blocks, when keep_floor

    def as_dict(self) -> dict[str, Any]:
        return {"layout_id": self.layout.layout_id,
                "ratings": [r.as_dict() for r in self.ratings],
                "vi": self.final_vi.vi, "vi_subject_ids": list(self.final_vi.subject_ids),
                "vi_aw": list(self.final_vi.aw), "vi_history": [v.vi for v in self.vi],
                "ranking": None if self.ranking is None else [
                    {"layout_id": s.layout_id, "vi": s.vi, "vi_normalized": s.vi_normalized}
                    for s in self.ranking.layouts]}


class Pipeline:
    """The whole graph as one synchronous chain (what ``replay`` runs)."""

    def __init__(self, cfg: GraphConfig, models: Models) -> None:
        self.cfg = cfg
        self.models = models
        self.layout = cfg.initial_layout(models)
        self.vehicle: VehicleStream | None = None
        self.filters: dict[str, SubjectFilter] = {}
        self.bank = RaterBank(models, self.layout, cfg.cost, cfg.cost_id)
        self.advisor = Advisor(models, models.candidates or (self.layout,), cfg.nb_rev_hz, cfg.advisor_window_s,
                               cfg.rerank_threshold, cfg.cost, cfg.cost_id)
        self._set_filters()

    def _set_filters(self) -> None:
        new = {}
        for p in self.layout.placements:
            f = self.filters.get(p.subject_id)
            new[p.subject_id] = f if f is not None and f.element is self.models.element(p) \
                else SubjectFilter(self.models.element(p))
        self.filters = new

    def set_layout(self, layout: LayoutSpec) -> None:
        self.layout = layout
        if self.vehicle is not None:
            self.vehicle.set_layout(layout)
        self._set_filters()
        self.bank.set_layout(layout)

    def floor_block(self, src: Block) -> Block:
        if self.cfg.source == "floor_bag":
            return src
        if self.vehicle is None:
            self.vehicle = VehicleStream(self.models, self.layout, src.sample_rate_hz)
        return self.vehicle.step(src)

    def run(self, blocks: Iterable[Block], layout_changes: Mapping[int, LayoutSpec] | None = None,
            keep_floor: bool = False, progress: Callable[[Block], None] | None = None) -> ReplayResult:
        """Run source blocks through; ``layout_changes``: block sequence -> layout applied before it."""
        vis: list[VIValue] = []
        floors: list[Block] = []
        for src in blocks:
            if layout_changes and src.sequence in layout_changes:
                self.set_layout(layout_changes[src.sequence])
            floor = self.floor_block(src)
            if keep_floor:
                floors.append(floor)
            self.advisor.add(src if self.cfg.source != "floor_bag" else floor, self.layout)
            for sid, f in self.filters.items():
                acc, _gap = f.step(floor)
                self.bank.feed(sid, acc)
            vis.extend(self.bank.pop_vi())
            if progress is not None:
                progress(src)
        return ReplayResult(self.layout, tuple(self.bank.final_ratings()), tuple(vis), self.bank.final_vi(),
                            self.advisor.ranking, self.advisor.ranked_for, tuple(floors))


class Progress:
    """A one-line progress bar on stderr (data seconds done / total)."""

    def __init__(self, total_s: float | None, stream: Any = None) -> None:
        self.total_s = total_s
        self.stream = stream if stream is not None else sys.stderr
        self.done_s = 0.0

    def __call__(self, b: Block) -> None:
        self.done_s = b.next_sample_index / b.sample_rate_hz
        if self.total_s:
            frac = min(1.0, self.done_s / self.total_s)
            bar = "#" * int(30 * frac)
            self.stream.write(f"\rreplay [{bar:<30}] {100 * frac:5.1f}% {self.done_s:8.1f} s of data")
        else:
            self.stream.write(f"\rreplay {self.done_s:8.1f} s of data")
        self.stream.flush()

    def close(self) -> None:
        self.stream.write("\n")
        self.stream.flush()


def bag_duration_s(path: str | Path, topic: str) -> float | None:
    """Data duration of ``topic`` in a bag from its metadata (None when unknown)."""
    try:
        from rosbags.highlevel import AnyReader

        from hems_vibration import bagio

        with AnyReader([Path(path)], default_typestore=bagio.typestore()) as r:
            return (r.end_time - r.start_time) / 1e9 or None
    except Exception:
        return None


def replay(bag_path: str | Path | None, cfg: GraphConfig, models: Models | None = None,
           progress: bool = True, keep_floor: bool = False,
           layout_changes: Mapping[int, LayoutSpec] | None = None) -> ReplayResult:
    """The offline twin: ratings, VI and ranking from a bag (or the model source) without DDS."""
    if bag_path is not None:
        cfg = replace(cfg, bag_path=str(bag_path),
                      source=cfg.source if cfg.source != "model" else "strut_bag")
    check_source(cfg)
    models = models if models is not None else load_models(cfg.models)
    pipe = Pipeline(cfg, models)
    blocks, _state = hub_blocks(cfg, models, pipe.layout)
    bar = None
    if progress:
        total = cfg.duration_s if cfg.source == "model" else bag_duration_s(cfg.bag_path, cfg.topic)
        bar = Progress(total)
    try:
        return pipe.run(blocks, layout_changes=layout_changes, keep_floor=keep_floor, progress=bar)
    finally:
        if bar is not None:
            bar.close()
