"""The demo helicopter across its flight envelope: a parametric family (``config/vehicle/demo_family.yaml``).

Three flight-condition parameters, each where the physics puts it:

- **gross weight** (kg) changes the airframe: fuel burned leaves the
  sub-floor tanks, so the mass matrix, the modes and the ROM change. The ROM
  family is a grid over gross weight, each grid point built by the demo
  builder (:func:`hems_vibration.vehicle.demo_helicopter.build_demo_helicopter`)
  with the fuel items scaled, modes tracked and sign-aligned by MAC and
  interpolated (:mod:`hems_vibration.vehicle.parametric`). Every grid point
  keeps the same number of elastic modes as the full-fuel reference (the
  50 Hz cut of the shipped model), so the state coordinates correspond;
  residual vectors complete each basis as in the shipped model.
- **rotor speed** (rpm) does not change the airframe ROM (the rotor is a mass
  on the hub; blade dynamics are not modelled), it moves the hub-load
  frequency Nb x rpm / 60 along the airframe's frequency response; its range
  is checked (+-3 % about nominal).
- **airspeed** (m/s) does not change the airframe ROM either; it sets the
  Nb/rev hub-load amplitude, a fraction of the paper's Table 5 (in % of the
  gross weight) by a shape-preserving (PCHIP) schedule whose maximum, 1.0 at
  VNE, is Table 5 itself. PCHIP has no overshoot, so no airspeed gets more
  than Table 5 and the bucket's minimum is the tabulated one.

So ``at(airspeed, rpm, weight)`` gives the interpolated ROM for the weight
and the hub loads (amplitude, frequency) for all three.
"""

from __future__ import annotations

import copy
import functools
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from hems_vibration import yamlio
from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.demo_helicopter import (DemoFE, DemoHelicopter, build_demo_helicopter,
                                                    default_config_path, read_config)
from hems_vibration.vehicle.parametric import Parameter, ParametricModel, mac_matrix
from hems_vibration.vehicle.sources import HubLoads, table5_hub_loads

if TYPE_CHECKING:  # imported on use (scipy.interpolate is a tenth of a second to import)
    from scipy.interpolate import PchipInterpolator

__all__ = [
    "SCHEMA",
    "FamilyConfig",
    "ConditionModel",
    "DemoFamily",
    "default_family_path",
    "read_family_config",
    "demo_variant",
    "track_elastic",
    "build_demo_family",
    "load_demo_family",
]

SCHEMA = "hems_vibration/vehicle/demo_family/1"


def default_family_path() -> Path:
    """``config/vehicle/demo_family.yaml`` next to the demo helicopter's configuration."""
    return default_config_path().with_name("demo_family.yaml")


@dataclass(frozen=True)
class FamilyConfig:
    """Parsed family configuration.

    base_path: demo helicopter YAML; fuel_items: names of the fuel masses;
    grid_kg: gross-weight grid (kg, increasing, last = the base's tow_kg at
    most); rotor_range_percent: +- % about the base's rotor speed; vne_m_s:
    never-exceed speed; schedule: (airspeed m/s, fraction of Table 5) knots.
    """

    name: str
    path: str
    base_path: str
    fuel_items: tuple[str, ...]
    grid_kg: tuple[float, ...]
    rotor_range_percent: float
    vne_m_s: float
    schedule: tuple[tuple[float, float], ...]
    tracking_min_mac: float = 0.8


def _num(v: object, src: str, where: str, lo: float | None = None) -> float:
    try:
        x = float(v)  # type: ignore[arg-type]
    except (TypeError, ValueError):
        raise InputError(f"{src}: field {where!r} must be a number, got {v!r}") from None
    if not np.isfinite(x) or (lo is not None and x <= lo):
        raise InputError(f"{src}: field {where!r} must be {'> %g' % lo if lo is not None else 'finite'}, got {v!r}")
    return x


def read_family_config(path: str | Path | None = None) -> FamilyConfig:
    """Read and check ``demo_family.yaml`` (errors name the file and field)."""
    p = Path(path) if path is not None else default_family_path()
    d = yamlio.load_mapping(p, "demo family configuration file")
    src = str(p)
    if d.get("schema") != SCHEMA:
        raise InputError(f"{src}: field 'schema' must be {SCHEMA!r}, got {d.get('schema')!r}")
    for key in ("base", "gross_weight", "rotor_speed", "airspeed"):
        if key not in d:
            raise InputError(f"{src}: missing field {key!r}")
    gw, rs, air = d["gross_weight"], d["rotor_speed"], d["airspeed"]
    for key, v in (("gross_weight", gw), ("rotor_speed", rs), ("airspeed", air)):
        if not isinstance(v, dict):
            raise InputError(f"{src}: field {key!r} must be a mapping, got {v!r}")
    items = gw.get("fuel_items")
    if not isinstance(items, list) or not items or not all(isinstance(s, str) for s in items):
        raise InputError(f"{src}: field 'gross_weight.fuel_items' must be a list of mass names, got {items!r}")
    grid = gw.get("grid_kg")
    if not isinstance(grid, list) or len(grid) < 2:
        raise InputError(f"{src}: field 'gross_weight.grid_kg' must be a list of >= 2 weights, got {grid!r}")
    g = tuple(_num(x, src, f"gross_weight.grid_kg[{k}]", 0.0) for k, x in enumerate(grid))
    if any(b <= a for a, b in zip(g[:-1], g[1:])):
        raise InputError(f"{src}: field 'gross_weight.grid_kg' must be strictly increasing, got {list(g)}")
    rng = _num(rs.get("range_percent"), src, "rotor_speed.range_percent", 0.0)
    vne = _num(air.get("vne_m_s"), src, "airspeed.vne_m_s", 0.0)
    sch = air.get("schedule")
    if not isinstance(sch, list) or len(sch) < 2:
        raise InputError(f"{src}: field 'airspeed.schedule' must be a list of >= 2 [airspeed_m_s, fraction]")
    knots = []
    for k, row in enumerate(sch):
        if not (isinstance(row, list) and len(row) == 2):
            raise InputError(f"{src}: field 'airspeed.schedule[{k}]' must be [airspeed_m_s, fraction], got {row!r}")
        v = _num(row[0], src, f"airspeed.schedule[{k}][0]")
        f = _num(row[1], src, f"airspeed.schedule[{k}][1]", 0.0)
        if f > 1.0:
            raise InputError(f"{src}: field 'airspeed.schedule[{k}][1]' = {f} exceeds 1 (Table 5 is the maximum)")
        knots.append((v, f))
    xs = [v for v, _ in knots]
    if xs[0] != 0.0 or xs[-1] != vne or any(b <= a for a, b in zip(xs[:-1], xs[1:])):
        raise InputError(f"{src}: field 'airspeed.schedule' airspeeds must increase from 0 (hover) to "
                         f"vne_m_s = {vne:g}, got {xs}")
    base = Path(str(d["base"]))
    base = base if base.is_absolute() else p.parent / base
    mm = _num(gw.get("tracking_min_mac", 0.8), src, "gross_weight.tracking_min_mac", 0.0)
    if mm > 1.0:
        raise InputError(f"{src}: field 'gross_weight.tracking_min_mac' must be in (0, 1], got {mm}")
    return FamilyConfig(str(d.get("name", "demo_family")), src, str(base), tuple(items), g, rng, vne,
                        tuple(knots), mm)


def _fuel_kg(base: Mapping, items: tuple[str, ...], src: str) -> float:
    names = [m.get("name") for m in base["masses"] if isinstance(m, dict)]
    missing = [i for i in items if i not in names]
    if missing:
        raise InputError(f"{src}: field 'gross_weight.fuel_items': no mass named {missing[0]!r} in the base "
                         f"configuration")
    return float(sum(float(m["kg"]) for m in base["masses"] if m.get("name") in items))


def demo_variant(gross_weight_kg: float, config: FamilyConfig | None = None,
                 select_elastic: Callable[[DemoFE], np.ndarray] | None = None) -> DemoHelicopter:
    """The demo helicopter built directly at ``gross_weight_kg`` (fuel burned from full).

    Fuel mass = full fuel - (tow_kg - gross_weight_kg), shared by the fuel
    items in proportion; ``tow_kg`` of the result is the gross weight.
    select_elastic: elastic-mode choice passed to the builder (default: the
    configuration's frequency cut).
    """
    cfg = config or read_family_config()
    base, bsrc = read_config(cfg.base_path)
    full = _fuel_kg(base, cfg.fuel_items, cfg.path)
    tow = float(base["mass_budget"]["tow_kg"])
    fuel = full - (tow - float(gross_weight_kg))
    if not 0.0 <= fuel <= full:
        raise InputError(f"{cfg.path}: gross weight {gross_weight_kg:g} kg needs {fuel:g} kg of fuel, outside "
                         f"[0, {full:g}] kg (gross weight {tow - full:g} .. {tow:g} kg)")
    d = copy.deepcopy(base)
    for m in d["masses"]:
        if m.get("name") in cfg.fuel_items:
            m["kg"] = float(m["kg"]) * fuel / full
    d["mass_budget"]["tow_kg"] = float(gross_weight_kg)
    return build_demo_helicopter(d, bsrc, select_elastic=select_elastic)


def track_elastic(previous: np.ndarray, where: str, min_mac: float = 0.8) -> Callable[[DemoFE], np.ndarray]:
    """Elastic-mode selection following ``previous`` FE shapes [n_dof x n_kept] by mass-weighted MAC.

    Returns the builder hook: indices of the FE's elastic modes that match the
    previous ones one to one (optimal assignment), in the previous order; a
    match below ``min_mac`` is an error naming ``where`` and the mode.
    """
    def select(dfe: DemoFE) -> np.ndarray:
        n = previous.shape[1]
        pool = dfe.elastic_shapes[:, :min(dfe.elastic_shapes.shape[1], n + 12)]
        mac = mac_matrix(previous, pool, dfe.frame.M)
        from scipy.optimize import linear_sum_assignment  # on use, as in parametric.py

        rows, cols = linear_sum_assignment(-mac)
        idx = cols[np.argsort(rows)]
        got = mac[np.arange(n), idx]
        if got.min() < min_mac:
            k = int(np.argmin(got))
            raise InputError(f"demo family: elastic mode {k + 1} at {where} matches the neighbouring grid point's "
                             f"only with MAC {got[k]:.3f} < {min_mac} (weight grid too coarse)")
        return idx

    return select


@dataclass(frozen=True, eq=False)
class ConditionModel:
    """The vehicle at one flight condition: interpolated ROM and the hub loads that drive it."""

    model: StateSpace
    hub_loads: HubLoads
    airspeed_m_s: float
    rotor_speed_rpm: float
    gross_weight_kg: float
    load_fraction: float


@dataclass(frozen=True, eq=False)
class DemoFamily:
    """Demo helicopter family: ROM over gross weight, rotor-speed range, hub-load schedule.

    rom: parametric ROM (parameter ``gross_weight_kg``); nominal_rpm, n_blades:
    rotor; rotor_speed_range_rpm: allowed (min, max); schedule_m_s /
    schedule_fraction: hub-load knots; vne_m_s; max_gross_weight_kg: weight at
    which the fraction 1.0 equals Table 5; gravity_m_s2.
    """

    rom: ParametricModel
    config: FamilyConfig
    nominal_rpm: float
    n_blades: int
    rotor_speed_range_rpm: tuple[float, float]
    schedule_m_s: tuple[float, ...]
    schedule_fraction: tuple[float, ...]
    vne_m_s: float
    max_gross_weight_kg: float
    gravity_m_s2: float
    mode_frequencies_hz: np.ndarray   # [grid x n_modes] aligned, for documentation/plots
    grid_roms: tuple[StateSpace, ...] = ()   # the builder's ROM per grid point, as built (for checks)

    @functools.cached_property
    def _pchip(self) -> PchipInterpolator:
        from scipy.interpolate import PchipInterpolator

        return PchipInterpolator(np.asarray(self.schedule_m_s), np.asarray(self.schedule_fraction))

    def hub_load_fraction(self, airspeed_m_s: float | np.ndarray) -> np.ndarray:
        """Nb/rev hub-load amplitude / Table 5 (at the same gross weight); 0 .. VNE only."""
        v = np.asarray(airspeed_m_s, dtype=float)
        if np.any(~np.isfinite(v)) or np.any(v < 0) or np.any(v > self.vne_m_s):
            bad = v[(~np.isfinite(v)) | (v < 0) | (v > self.vne_m_s)].reshape(-1)[0]
            raise InputError(f"demo family: airspeed_m_s = {bad:g} m/s is outside the range [0, {self.vne_m_s:g}] "
                             f"m/s (hover to VNE)")
        return self._pchip(v)

    def nb_rev_hz(self, rotor_speed_rpm: float) -> float:
        lo, hi = self.rotor_speed_range_rpm
        x = float(rotor_speed_rpm)
        if not (np.isfinite(x) and lo <= x <= hi):
            raise InputError(f"demo family: rotor_speed_rpm = {x:g} rpm is outside the range [{lo:g}, {hi:g}] rpm")
        return self.n_blades * x / 60.0

    def at(self, airspeed_m_s: float, rotor_speed_rpm: float, gross_weight_kg: float,
           two_nb: bool = False) -> ConditionModel:
        """ROM and Nb/rev hub loads at one flight condition (every parameter range-checked)."""
        frac = float(self.hub_load_fraction(airspeed_m_s))
        f = self.nb_rev_hz(rotor_speed_rpm)
        model = self.rom.model_at({"gross_weight_kg": gross_weight_kg})
        loads = table5_hub_loads(float(gross_weight_kg), f, two_nb=two_nb,
                                 gravity_m_s2=self.gravity_m_s2).scaled(frac)
        return ConditionModel(model, loads, float(airspeed_m_s), float(rotor_speed_rpm), float(gross_weight_kg),
                              frac)


def build_demo_family(path: str | Path | None = None, min_mac: float | None = None) -> DemoFamily:
    """Build the family from ``demo_family.yaml`` (one FE build per weight grid point; no caching).

    min_mac: mode-tracking acceptance (default: the file's ``tracking_min_mac``).
    """
    cfg = read_family_config(path)
    min_mac = cfg.tracking_min_mac if min_mac is None else min_mac
    base, _ = read_config(cfg.base_path)
    tow = float(base["mass_budget"]["tow_kg"])
    if cfg.grid_kg[-1] > tow:
        raise InputError(f"{cfg.path}: field 'gross_weight.grid_kg': {cfg.grid_kg[-1]:g} kg exceeds the base "
                         f"tow_kg {tow:g} kg (full fuel)")
    ref = len(cfg.grid_kg) - 1          # heaviest point: the shipped model's cut defines the mode set
    helis = {ref: demo_variant(cfg.grid_kg[ref], cfg)}
    ref_heli = helis[ref]
    n_el = sum(1 for m in ref_heli.modes if m.kind == "elastic")
    for k in range(ref - 1, -1, -1):    # walk away from the reference, each point following its neighbour
        prev = helis[k + 1].modal_basis[:, 6:6 + n_el]
        helis[k] = demo_variant(cfg.grid_kg[k], cfg,
                                track_elastic(prev, f"gross weight {cfg.grid_kg[k]:g} kg", min_mac))
    param = Parameter("gross_weight_kg", "kg", cfg.grid_kg, "gross weight (fuel burned from full)")
    # signs, and the order of the residual pseudo-modes (static shapes with no physical identity,
    # so not held to min_mac), are tracked on the full FE shapes, mass-weighted
    rom = ParametricModel.from_models(
        [param], {(k,): h.rom for k, h in helis.items()}, name=cfg.name, reference=(ref,), min_mac=min_mac,
        provenance={"source": cfg.path, "base": cfg.base_path, "n_elastic_modes": n_el,
                    "builder": "hems_vibration.vehicle.demo_family.build_demo_family"},
        tracking={(k,): h.modal_basis for k, h in helis.items()}, weight=ref_heli.fe.frame.M,
        checked=range(6 + n_el))
    freqs = np.sqrt(rom.omega2) / (2 * np.pi)
    rpm = float(ref_heli.rotor_speed_rpm)
    r = cfg.rotor_range_percent / 100.0
    return DemoFamily(rom, cfg, rpm, ref_heli.n_blades, (rpm * (1 - r), rpm * (1 + r)),
                      tuple(v for v, _ in cfg.schedule), tuple(f for _, f in cfg.schedule), cfg.vne_m_s,
                      cfg.grid_kg[-1], ref_heli.gravity_m_s2, freqs,
                      tuple(helis[k].rom for k in range(len(cfg.grid_kg))))


@functools.lru_cache(maxsize=4)
def _cached(path: str) -> DemoFamily:
    return build_demo_family(path)


def load_demo_family(path: str | Path | None = None) -> DemoFamily:
    """The demo family (default ``config/vehicle/demo_family.yaml``), cached per file."""
    p = Path(path) if path is not None else default_family_path()
    return _cached(str(p.resolve()))
