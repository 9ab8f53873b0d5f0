"""Glue between a study file and the vehicle / subject libraries.

- :func:`load_vehicle`: the vehicle model of a study (the demo helicopter for
  ``vehicle: {model: demo}``) with the geometry the layouts need;
- :func:`build_plants`: the nominal plant and plants with extra feedback
  elements (one tuned absorber per gearbox strut), never an edited vehicle;
- :func:`default_builder`: the subject factory for a subject placed on given
  points (spans from the point positions), cached per (model file, points).
"""

from __future__ import annotations

import functools
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.layouts._yaml import Where
from hems_vibration.resources import resolve_reference
from hems_vibration.layouts.cabin import Cabin, SubjectSpec
from hems_vibration.layouts.evaluate import Plant
from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import FeedbackElement

if TYPE_CHECKING:
    from hems_vibration.vehicle.demo_family import DemoFamily

__all__ = [
    "VehicleSetup",
    "StrutInfo",
    "load_vehicle",
    "check_positions",
    "build_plants",
    "default_builder",
    "POSITION_TOLERANCE_M",
]

POSITION_TOLERANCE_M = 1e-6


@dataclass(frozen=True)
class StrutInfo:
    """A gearbox strut: its two axial DOFs and axial stiffness (N/m)."""

    name: str
    gbx_dof: str
    af_dof: str
    stiffness_n_per_m: float


@dataclass(frozen=True, eq=False)
class VehicleSetup:
    """A vehicle model plus what the study needs from it."""

    model: StateSpace
    source: str
    positions: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    struts: tuple[StrutInfo, ...] = ()
    tow_kg: float | None = None
    nb_rev_hz: float | None = None
    gravity: float = 9.80665
    #: the vehicle across its flight envelope (``vehicle.family``), for flight conditions of missions
    family: DemoFamily | None = None


def load_vehicle(w: Where, data: Any, base_dir: Path) -> VehicleSetup:
    """The study's vehicle.

    ``{model: demo, config: <yaml>, family: <demo family yaml>}``: the demo helicopter
    (points, struts, TOW, Nb/rev from it), and optionally its family over the flight
    envelope (:mod:`hems_vibration.vehicle.demo_family`; its base must be that helicopter),
    which mission segments given as flight conditions need.
    ``{file: <.npz | .mat | modal data>, tow_kg: ..., nb_rev_hz: ...,
    struts: [{name, gbx, af, stiffness_n_per_m}]}``: a user's model file
    (:func:`hems_vibration.vehicle.model_files.load_model`); the attachment
    positions then come from the cabin file.
    """
    m = w.mapping(data, ("model", "config", "file", "tow_kg", "nb_rev_hz", "struts", "family"))
    if ("model" in m) == ("file" in m):
        raise w.error("give exactly one of 'model: demo' or 'file: <vehicle model file>'")
    if "file" in m:
        from hems_vibration.vehicle.model_files import load_model

        if "family" in m:
            raise (w / "family").error("a vehicle family is available for 'model: demo' only")

        path = Path(resolve_reference((w / "file").string(m["file"]), base_dir, str(w / "file")))
        if not path.is_file():
            raise (w / "file").error(f"vehicle model file {str(path)!r} does not exist")
        vm = load_model(path)
        struts = []
        for i, item in enumerate((w / "struts").sequence(m.get("struts", []))):
            sw = w / "struts" / i
            sm = sw.mapping(item, ("name", "gbx", "af", "stiffness_n_per_m"))
            struts.append(StrutInfo(
                (sw / "name").name(sw.required(sm, "name")),
                (sw / "gbx").string(sw.required(sm, "gbx")),
                (sw / "af").string(sw.required(sm, "af")),
                (sw / "stiffness_n_per_m").number(sw.required(sm, "stiffness_n_per_m"), positive=True),
            ))
        return VehicleSetup(
            model=vm.model,
            source=str(path),
            struts=tuple(struts),
            tow_kg=(w / "tow_kg").number(m["tow_kg"], positive=True) if "tow_kg" in m else None,
            nb_rev_hz=(w / "nb_rev_hz").number(m["nb_rev_hz"], positive=True) if "nb_rev_hz" in m else None,
        )
    kind = (w / "model").string(m["model"])
    if kind != "demo":
        raise (w / "model").error(f"unknown vehicle model {kind!r} (supported: demo; or give 'file')")
    # the built helicopter is kept on disk (graph_core.models): building it is ~1 s of CPU each run
    from hems_vibration.graph_core.models import cached_demo_helicopter

    cfg = None
    if "config" in m:
        cfg = Path(resolve_reference((w / "config").string(m["config"]), base_dir, str(w / "config")))
        if not cfg.is_file():
            raise (w / "config").error(f"vehicle config {str(cfg)!r} does not exist")
    h = cached_demo_helicopter(cfg)
    family = _demo_family(w / "family", m["family"], base_dir, Path(h.config_path)) if "family" in m else None
    struts = tuple(
        StrutInfo(s.name, f"{s.gbx_point}.axial", f"{s.af_point}.axial", float(s.stiffness_n_per_m))
        for s in h.struts
    )
    return VehicleSetup(
        model=h.rom,
        source=str(h.config_path),
        positions={k: tuple(float(x) for x in v) for k, v in h.point_positions.items()},
        struts=struts,
        tow_kg=float(h.tow_kg),
        nb_rev_hz=float(h.nb_rev_hz),
        gravity=float(h.gravity_m_s2),
        family=family,
    )


def _demo_family(w: Where, value: Any, base_dir: Path, heli_config: Path) -> DemoFamily:
    """The demo family of ``vehicle.family``; its base must be the study's demo helicopter."""
    from hems_vibration.graph_core.models import cached_demo_family
    from hems_vibration.vehicle.demo_family import read_family_config

    path = Path(resolve_reference(w.string(value), base_dir, str(w)))
    if not path.is_file():
        raise w.error(f"vehicle family file {str(path)!r} does not exist")
    try:
        cfg = read_family_config(path)
    except InputError as exc:
        raise w.error(str(exc)) from None
    if Path(cfg.base_path).resolve() != heli_config.resolve():
        raise w.error(f"the family {str(path)!r} is built on {cfg.base_path!r}, not on the study's vehicle "
                      f"{str(heli_config)!r}")
    return cached_demo_family(path)


def check_positions(cabin: Cabin, positions: Mapping[str, Sequence[float]]) -> None:
    """Every cabin point must exist on the vehicle, at the same position."""
    if not positions:
        return
    for p in cabin.points:
        if p.label not in positions:
            raise InputError(f"{cabin.source}: attachment point {p.label!r} is not on the vehicle model")
        d = float(np.linalg.norm(np.subtract(p.position, positions[p.label])))
        if d > POSITION_TOLERANCE_M:
            raise InputError(
                f"{cabin.source}: attachment point {p.label!r} at {list(p.position)} is "
                f"{d:.3g} m from the vehicle's {list(positions[p.label])}"
            )


def build_plants(w: Where, data: Any, base_dir: Path, vehicle: VehicleSetup) -> tuple[Plant, ...]:
    """Plants of a study; the first one is the nominal (normalising) plant."""
    out = []
    for i, item in enumerate(w.sequence(data)):
        pw = w / i
        pm = pw.mapping(item, ("id", "label", "absorbers"))
        pid = (pw / "id").name(pw.required(pm, "id"))
        label = (pw / "label").string(pm.get("label", pid))
        elements: tuple[FeedbackElement, ...] = ()
        if "absorbers" in pm:
            elements = _absorbers(pw / "absorbers", pm["absorbers"], base_dir, vehicle)
        out.append(Plant(plant_id=pid, vehicle=vehicle.model, elements=elements, label=label))
    if not out:
        raise w.error("needs at least one plant (the first is the nominal one)")
    ids = [p.plant_id for p in out]
    if len(set(ids)) != len(ids):
        raise w.error(f"duplicate plant ids in {ids}")
    return tuple(out)


def _absorbers(w: Where, data: Any, base_dir: Path, vehicle: VehicleSetup) -> tuple[FeedbackElement, ...]:
    from hems_vibration.subjects import absorber as ab

    m = w.mapping(data, ("model", "struts"))
    model = Path(resolve_reference((w / "model").string(w.required(m, "model")), base_dir, str(w / "model")))
    if not model.is_file():
        raise (w / "model").error(f"absorber parameter file {str(model)!r} does not exist")
    names = m.get("struts", "all")
    struts = vehicle.struts if names == "all" else tuple(
        next((s for s in vehicle.struts if s.name == n), None) or _no_strut(w / "struts", n, vehicle)
        for n in (w / "struts").names(names)
    )
    if not struts:
        raise w.error("the vehicle model has no gearbox struts")
    # tuned to the vehicle's Nb/rev when it gives one (as vehicle.modified.strut_absorbers does)
    return tuple(
        ab.tuned_absorber(f"absorber_{s.name}", s.gbx_dof, s.af_dof, s.stiffness_n_per_m, params=model,
                          tuning_hz=vehicle.nb_rev_hz)
        for s in struts
    )


def _no_strut(w: Where, name: str, vehicle: VehicleSetup):
    raise w.error(f"no strut {name!r} (struts: {', '.join(s.name for s in vehicle.struts)})")


@functools.lru_cache(maxsize=4096)
def _cached_element(model: str, role: str, dofs: tuple[str, ...],
                    positions: tuple[tuple[float, float, float], ...]) -> FeedbackElement:
    from hems_vibration.subjects.factory import element_from_file

    return element_from_file(model, element_id=role, role=role, dofs=dofs, positions=positions)


def default_builder(cabin: Cabin, spec: SubjectSpec, points: tuple[str, ...]) -> FeedbackElement:
    """The subject's feedback element on ``points`` (from its parameter file),
    spans from the point positions. Built once per (file, role, points) and
    renamed per subject: the crew and the pilots share one model."""
    import dataclasses

    dofs = tuple(cabin.dof(p) for p in points)
    positions = tuple(tuple(float(x) for x in cabin.point(p).position) for p in points)
    el = _cached_element(spec.model, spec.role, dofs, positions)
    return el if el.element_id == spec.subject_id else dataclasses.replace(el, element_id=spec.subject_id)
