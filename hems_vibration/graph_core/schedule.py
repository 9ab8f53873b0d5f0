"""Scheduled streaming: the vehicle ROM follows the flight condition recorded with the stream.

A parametric vehicle (:mod:`hems_vibration.vehicle.parametric`, the demo family of
:mod:`hems_vibration.vehicle.demo_family`) gives a ROM per flight condition. The
stream carries the condition as channels next to its samples
(:data:`CONDITION_CHANNELS`: ``flight.gross_weight``, ``flight.airspeed``,
``rotor.speed``); :class:`Schedule` decides at which samples the interpolated
model is replaced:

* the condition is read at the stream's first sample and then on a fixed grid
  of data time, every ``period_s`` (sample indices that are multiples of
  ``round(period_s * fs)``), never at block ends, so where the model changes
  depends only on the data, not on how the stream is cut into blocks;
* at a grid sample the model is re-interpolated when a parameter the ROM
  depends on has moved from the active model's value by more than
  ``tolerance`` x that parameter's grid spacing (a slow weight change costs one
  update per ``tolerance`` x spacing, not one per grid sample);
* every parameter of the family present in the stream is range-checked at each
  grid sample: a condition outside the family is an :class:`InputError` naming
  the parameter, the value, the range, the channel and the sample.

The state is carried across an update in the family's consistent (MAC-tracked)
modal coordinates (see :class:`hems_vibration.graph_core.vehicle_stream.VehicleStream`).
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.graph_core.layout_spec import LayoutSpec
from hems_vibration.graph_core.models import Models, couple_elements, layout_elements
from hems_vibration.signal_block import Block
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.parametric import Parameter, ParametricModel

if TYPE_CHECKING:
    from hems_vibration.graph_core.config import GraphConfig

__all__ = ["CONDITION_CHANNELS", "VehicleFamily", "Schedule", "Update", "load_vehicle_family",
           "family_from_parametric", "family_from_demo", "condition_channels_of", "coupled_at", "schedule_of"]

#: family parameter -> (stream channel, SI unit of the channel); the project's channel names
#: (``rotor.speed`` is what ``import`` and ``synth-flight`` already record, in rad/s)
CONDITION_CHANNELS: dict[str, tuple[str, str]] = {
    "gross_weight_kg": ("flight.gross_weight", "kg"),
    "airspeed_m_s": ("flight.airspeed", "m/s"),
    "rotor_speed_rpm": ("rotor.speed", "rad/s"),
}

#: channel unit -> factor to the parameter's unit (kg, m/s, rpm)
_UNITS: dict[str, dict[str, float]] = {
    "gross_weight_kg": {"kg": 1.0, "lb": 0.45359237, "t": 1000.0},
    "airspeed_m_s": {"m/s": 1.0, "kt": 1852.0 / 3600.0, "km/h": 1.0 / 3.6},
    "rotor_speed_rpm": {"rad/s": 60.0 / (2 * np.pi), "rpm": 1.0, "Hz": 60.0},
}


@dataclass(frozen=True, eq=False)
class VehicleFamily:
    """A vehicle whose ROM depends on the flight condition.

    parameters: every condition parameter (name, unit, grid or range), each range-checked;
    model_parameters: the names the ROM depends on (the others, e.g. the demo's rotor speed
    and airspeed, act on the loads, which a recorded stream measures); model_at: condition
    (model parameters -> value) -> ROM in the family's consistent state coordinates.
    """

    name: str
    parameters: tuple[Parameter, ...]
    model_parameters: tuple[str, ...]
    model_at: Callable[[Mapping[str, float]], StateSpace]

    def parameter(self, name: str) -> Parameter:
        return next(p for p in self.parameters if p.name == name)

    def spacing(self, name: str) -> float:
        """Smallest grid step of a model parameter (inf for a one-point axis), in its unit."""
        v = np.asarray(self.parameter(name).values)
        return float(np.diff(v).min()) if v.size > 1 else float("inf")


def family_from_parametric(rom: ParametricModel, extra: Sequence[Parameter] = ()) -> VehicleFamily:
    """A :class:`ParametricModel` as a scheduled vehicle (every grid parameter changes the ROM);
    ``extra``: further range-checked parameters that do not."""

    @functools.lru_cache(maxsize=16)   # the strut conversion and the vehicle ask for the same condition
    def at(key: tuple[tuple[str, float], ...]) -> StateSpace:
        return rom.model_at(dict(key))

    return VehicleFamily(rom.name, tuple(rom.parameters) + tuple(extra), rom.parameter_names,
                         lambda cond: at(tuple((k, float(cond[k])) for k in rom.parameter_names)))


def family_from_demo(path: str | Path | None = None) -> VehicleFamily:
    """The demo helicopter family (``config/vehicle/demo_family.yaml`` or ``path``): ROM over
    gross weight; rotor speed (its +-3 % range) and airspeed (hover to VNE) range-checked.
    Kept on disk like the demo helicopter (:func:`hems_vibration.graph_core.models.cached_demo_family`)."""
    from hems_vibration.graph_core.models import cached_demo_family

    fam = cached_demo_family(path)
    return family_from_parametric(fam.rom, (
        Parameter("rotor_speed_rpm", "rpm", fam.rotor_speed_range_rpm, "rotor speed (moves Nb/rev)"),
        Parameter("airspeed_m_s", "m/s", (0.0, fam.vne_m_s), "true airspeed (sets the hub-load amplitude)")))


@functools.lru_cache(maxsize=4)
def load_vehicle_family(spec: str) -> VehicleFamily:
    """``demo``: the demo family; ``*.yaml``: a demo-family configuration; ``*.npz``: a family
    written by :func:`hems_vibration.vehicle.parametric.save_parametric` (cached per spec)."""
    if spec == "demo":
        return family_from_demo()
    p = Path(spec)
    if p.suffix in (".yaml", ".yml"):
        return family_from_demo(p)
    if p.suffix == ".npz":
        from hems_vibration.vehicle.parametric import load_parametric

        return family_from_parametric(load_parametric(p))
    raise InputError(f"vehicle_family {spec!r}: expected 'demo', a demo-family .yaml or a parametric .npz")


def schedule_of(cfg: GraphConfig) -> Schedule | None:
    """A fresh :class:`Schedule` of ``cfg``'s vehicle family (None without one): each consumer of
    the stream (vehicle, strut conversion, advisor) runs its own on the same blocks."""
    if not cfg.vehicle_family:
        return None
    return Schedule(load_vehicle_family(cfg.vehicle_family), cfg.schedule_period_s, cfg.schedule_tolerance)


def condition_channels_of(family: VehicleFamily, block: Block) -> tuple[str, ...]:
    """The condition channels of ``family`` that ``block`` carries (stream order)."""
    want = {CONDITION_CHANNELS[p.name][0] for p in family.parameters if p.name in CONDITION_CHANNELS}
    return tuple(c for c in block.channels if c in want)


@dataclass(frozen=True)
class Update:
    """A model update: at ``offset`` (sample within the block; absolute index ``index``) the ROM is
    interpolated at ``condition`` (model parameters -> value)."""

    offset: int
    index: int
    condition: Mapping[str, float]


class Schedule:
    """Where in a stream the scheduled ROM changes (see the module docstring).

    period_s: data-time grid of the condition checks, s; tolerance: re-interpolate when a
    model parameter moved by more than this fraction of its grid spacing. Two schedules fed
    the same samples decide the same updates whatever the blocks (the strut conversion and
    the vehicle each keep one).
    """

    def __init__(self, family: VehicleFamily, period_s: float, tolerance: float) -> None:
        if not (np.isfinite(period_s) and period_s > 0):
            raise InputError(f"schedule_period_s must be finite and > 0, got {period_s!r}")
        if not (np.isfinite(tolerance) and tolerance >= 0):
            raise InputError(f"schedule_tolerance must be finite and >= 0, got {tolerance!r}")
        self.family = family
        self.period_s = float(period_s)
        self.tolerance = float(tolerance)
        self.tol = {k: self.tolerance * family.spacing(k) for k in family.model_parameters}
        self.active: dict[str, float] | None = None   # condition of the model in use
        self.updates_done = 0
        self._cols: tuple[tuple[str, str, int, float], ...] | None = None   # parameter, channel, column, factor
        self._key: tuple[tuple[str, ...], tuple[str, ...]] | None = None

    def _columns(self, block: Block) -> tuple[tuple[str, str, int, float], ...]:
        key = (block.channels, block.units)
        if self._key != key:
            cols = []
            for p in self.family.parameters:
                if p.name not in CONDITION_CHANNELS:
                    if p.name in self.family.model_parameters:
                        raise InputError(f"vehicle family {self.family.name!r}: parameter {p.name!r} has no "
                                         f"flight-condition channel (known: {', '.join(CONDITION_CHANNELS)})")
                    continue
                ch, _si = CONDITION_CHANNELS[p.name]
                if ch not in block.channels:
                    if p.name in self.family.model_parameters:
                        raise InputError(f"scheduled vehicle {self.family.name!r}: the stream has no channel "
                                         f"{ch!r} ({p.name}, {p.unit}) to follow (channels: "
                                         f"{', '.join(block.channels)})")
                    continue
                i = block.channels.index(ch)
                unit = block.units[i]
                f = _UNITS[p.name].get(unit)
                if f is None:
                    raise InputError(f"channel {ch!r}: unit {unit!r} is not one of "
                                     f"{', '.join(_UNITS[p.name])}")
                cols.append((p.name, ch, i, f))
            self._cols, self._key = tuple(cols), key
        assert self._cols is not None
        return self._cols

    def condition_at(self, block: Block, offset: int = 0) -> dict[str, float]:
        """The model parameters' condition at sample ``offset`` of ``block`` (range-checked; no update)."""
        cond = self._condition(block, offset, self._columns(block))
        return {k: cond[k] for k in self.family.model_parameters}

    def grid_samples(self, fs: float) -> int:
        return max(1, int(round(self.period_s * fs)))

    def updates(self, block: Block) -> list[Update]:
        """The model updates within ``block`` (offsets ascending; the first sample of the stream always)."""
        if block.samples == 0:
            return []
        cols = self._columns(block)
        P = self.grid_samples(block.sample_rate_hz)
        s = block.first_sample_index
        first = -(-s // P) * P
        offsets = list(range(first - s, block.samples, P))
        if self.active is None and (not offsets or offsets[0] != 0):
            offsets.insert(0, 0)
        out = []
        for off in offsets:
            cond = self._condition(block, off, cols)
            if self.active is None or any(abs(cond[k] - self.active[k]) > self.tol[k] for k in self.tol):
                self.active = {k: cond[k] for k in self.family.model_parameters}
                self.updates_done += 1
                out.append(Update(off, s + off, dict(self.active)))
        return out

    def _condition(self, block: Block, off: int, cols: tuple[tuple[str, str, int, float], ...]) -> dict[str, float]:
        cond = {}
        n = block.first_sample_index + off
        for name, ch, i, f in cols:
            x = float(block.data[off, i]) * f
            p = self.family.parameter(name)
            lo, hi = p.range
            if not (np.isfinite(x) and lo <= x <= hi):
                raise InputError(f"flight condition at sample {n} ({n / block.sample_rate_hz:.3f} s of data): "
                                 f"{name} = {x:g} {p.unit} (channel {ch!r}) is outside the range of vehicle "
                                 f"family {self.family.name!r} [{lo:g}, {hi:g}] {p.unit}")
            cond[name] = x
        return cond


#: the last few closed loops (the strut conversion and the vehicle couple the same vehicle with
#: the same layout at an update, the conversion a block ahead; the decomposition is most of an
#: update's cost). Values pin the keyed objects, so their ids stay unique while cached.
_COUPLED: dict[tuple[int, int, tuple], tuple[Models, StateSpace, StateSpace]] = {}
#: entries kept: a block of 1 s on a 0.1 s grid has up to 11 updates (~3 MB each for the demo)
_COUPLED_MAX = 16


def coupled_at(models: Models, vehicle: StateSpace, layout: LayoutSpec) -> StateSpace:
    """Closed loop of ``vehicle`` (a family's ROM at a condition) with ``layout``'s subjects and
    ``models``' plant elements, decomposed (cached for the last few)."""
    key = (id(models), id(vehicle), tuple((p.subject_id, p.role, p.points) for p in layout.placements))
    hit = _COUPLED.get(key)
    if hit is not None:
        return hit[2]
    T = couple_elements(vehicle, layout_elements(models, layout))
    T.modal_form  # decompose once: the simulator and every selection share it
    if len(_COUPLED) >= _COUPLED_MAX:
        del _COUPLED[next(iter(_COUPLED))]
    _COUPLED[key] = (models, vehicle, T)
    return T
