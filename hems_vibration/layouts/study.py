"""A ranking study: cabin + vehicle plants + flight conditions + costs -> ranked layouts.

The study file is the cabin YAML (``config/cabin/demo_cabin.yaml``) with, next
to ``cabin``, the sections:

- ``vehicle``: ``{model: demo, config: <demo helicopter YAML>}``;
- ``plants``: the first is the *nominal* plant that normalises every result;
  others add feedback elements, e.g. ``absorbers: {model: <absorber YAML>,
  struts: all}`` for one tuned absorber per gearbox strut (the vehicle model
  is never edited);
- ``conditions``: flight conditions, each with hub loads per rotor harmonic
  (order x Nb/rev) in % of take-off weight or in N / N m, phases in degrees
  relative to the vertical force;
- ``costs``: a costs file or mapping (:mod:`hems_vibration.layouts.cost`);
- ``baseline``: the normalising layout (``first``, ``L3`` or placements);
- ``limits``: per-subject or per-role a_w limits (constraints);
- ``robustness``: ``{phase_samples: N, seed: S}`` sampled hub-load phases;
- ``groups``: subject groups (roles) for the Pareto set and the sensitivity;
- ``missions``: sequences of conditions with durations, ranked on their
  exposure beside the conditions (:mod:`hems_vibration.layouts.mission`).

``cabin`` may also name another study file whose ``cabin`` section is used
(``cabin: demo_cabin.yaml``), so several studies share one cabin.
"""

from __future__ import annotations

import concurrent.futures as cf
import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.layouts._yaml import Where, load_yaml
from hems_vibration.layouts.cabin import Cabin, parse_cabin
from hems_vibration.layouts.cost import CostMatrix, group_vi, load_costs, parse_costs, vibration_index
from hems_vibration.layouts.enumerate import LayoutSet, enumerate_layouts
from hems_vibration.layouts.evaluate import (
    ElementBuilder,
    Excitation,
    Plant,
    RatingColumn,
    plant_compliance,
    subject_tables,
)
from hems_vibration.layouts.executor import DEFAULT_CHUNK, Progress, SweepTask, sweep
from hems_vibration.layouts.mission import FlightPoint, Mission, MissionResult, exposure_arrays, parse_missions
from hems_vibration.layouts.robustness import (
    Limit,
    PhaseRobustness,
    Sensitivity,
    limit_violations,
    pareto_front,
    phase_robustness,
    rank_order,
    weight_sensitivity,
)

__all__ = [
    "Study",
    "StudyResult",
    "Ranking",
    "load_study",
    "parse_conditions",
    "run_study",
    "DEFAULT_GROUPS",
]

DEFAULT_GROUPS = ("pilot", "crew", "patient", "equipment")
_TOP_FIELDS = ("cabin", "vehicle", "plants", "conditions", "costs", "baseline", "limits", "robustness",
               "groups", "description", "missions")


@dataclass(frozen=True, eq=False)
class Study:
    """Everything a ranking needs; ``plants[0]`` is the nominal plant. ``missions``: their
    segments are among ``conditions``; ``flight_points``: condition id -> its point of the
    vehicle family (that condition's vehicle model in every plant)."""

    source: str
    cabin: Cabin
    layouts: LayoutSet
    plants: tuple[Plant, ...]
    conditions: tuple[Excitation, ...]
    costs: tuple[CostMatrix, ...]
    builder: ElementBuilder
    baseline: int = 0
    limits: tuple[Limit, ...] = ()
    phase_samples: int = 0
    seed: int = 0
    groups: tuple[str, ...] = DEFAULT_GROUPS
    positions: Mapping[str, tuple[float, float, float]] = field(default_factory=dict)
    missions: tuple[Mission, ...] = ()
    flight_points: Mapping[str, FlightPoint] = field(default_factory=dict)

    def plant_at(self, plant: Plant, condition_id: str) -> Plant:
        """``plant`` with the vehicle model of the condition (its flight point's ROM, else the plant's)."""
        fp = self.flight_points.get(condition_id)
        return plant if fp is None else dataclasses.replace(plant, vehicle=fp.model)


@dataclass(frozen=True, eq=False)
class Ranking:
    """One plant x condition (or mission: ``condition_id`` is then the mission id) x cost:
    ``order`` (layout indices, best first, feasible ones first), ``vi`` [L] (m^2/s^4),
    ``vi_norm`` [L] (by the nominal plant's baseline layout, same condition and cost),
    ``best`` index, robustness and sensitivity."""

    plant_id: str
    condition_id: str
    cost_id: str
    order: np.ndarray
    vi: np.ndarray
    vi_norm: np.ndarray
    baseline_vi: float
    best: int
    robustness: PhaseRobustness | None
    sensitivity: tuple[Sensitivity, ...]


@dataclass(frozen=True, eq=False)
class StudyResult:
    """``aw`` [n_plant x n_cond x n_case x L x n_cols] (m/s^2); case 0 = nominal phases.
    ``violations`` [n_plant x n_cond x n_case x L x n_limits]; ``pareto``
    [n_plant x n_cond x L]; ``rankings`` keyed (plant, condition, cost);
    ``free_floor_acc`` (plant, condition) -> [n_h x n_att] complex floor
    acceleration with no cabin subject (nominal phases); ``missions``: mission id ->
    its exposure and rankings."""

    study: Study
    columns: tuple[RatingColumn, ...]
    primary: tuple[int, ...]
    aw: np.ndarray
    violations: np.ndarray
    pareto: np.ndarray
    rankings: Mapping[tuple[str, str, str], Ranking]
    free_floor_acc: Mapping[tuple[str, str], np.ndarray]
    missions: Mapping[str, MissionResult] = field(default_factory=dict)

    def ranking(self, plant_id: str, condition_id: str, cost_id: str) -> Ranking:
        return self.rankings[(plant_id, condition_id, cost_id)]

    def aw_primary(self, p: int, c: int, case: int = 0) -> np.ndarray:
        """a_w used in the VI [L x n_subjects]."""
        return self.aw[p, c, case][:, list(self.primary)]


# ---------------------------------------------------------------------------- loading
G0 = 9.80665


def parse_conditions(data: Any, w: Where, tow_kg: float | None, nb_rev_hz: float | None,
                     gravity: float = G0) -> tuple[Excitation, ...]:
    """Flight conditions -> :class:`Excitation` list (nominal phases)."""
    out = []
    for i, item in enumerate(w.sequence(data)):
        cw = w / i
        cm = cw.mapping(item, ("id", "label", "nb_rev_hz", "tow_kg", "harmonics", "hub_loads"))
        cid = (cw / "id").name(cw.required(cm, "id"))
        f0 = (cw / "nb_rev_hz").number(cm["nb_rev_hz"], positive=True) if "nb_rev_hz" in cm else nb_rev_hz
        tow = (cw / "tow_kg").number(cm["tow_kg"], positive=True) if "tow_kg" in cm else tow_kg
        if f0 is None:
            raise cw.error("needs 'nb_rev_hz' (the vehicle does not give it)")
        if "harmonics" in cm and "hub_loads" in cm:
            raise cw.error("give either 'hub_loads' (Nb/rev only) or 'harmonics'")
        harmonics = (
            [{"order": 1, "hub_loads": cw.required(cm, "hub_loads")}] if "harmonics" not in cm
            else (cw / "harmonics").sequence(cm["harmonics"])
        )
        hw_base = cw / "harmonics" if "harmonics" in cm else cw
        freqs, loads, names = [], [], None
        for j, hitem in enumerate(harmonics):
            hw = hw_base / j if "harmonics" in cm else hw_base
            hm = hw.mapping(hitem, ("order", "hub_loads"))
            order = (hw / "order").integer(hm.get("order", 1), minimum=1)
            lm = (hw / "hub_loads").mapping(hw.required(hm, "hub_loads"))
            if names is None:
                names = tuple(str(k) for k in lm)
            elif tuple(str(k) for k in lm) != names:
                raise (hw / "hub_loads").error(f"must name the same inputs as the first harmonic: {list(names)}")
            row = []
            for k, v in lm.items():
                lw = hw / "hub_loads" / str(k)
                vm = lw.mapping(v, ("percent_tow", "amplitude", "phase_deg"))
                if ("percent_tow" in vm) == ("amplitude" in vm):
                    raise lw.error("give exactly one of 'percent_tow' (% of TOW weight) or 'amplitude' (N, N m)")
                if "percent_tow" in vm:
                    if tow is None:
                        raise lw.error("'percent_tow' needs the take-off weight ('tow_kg')")
                    amp = (lw / "percent_tow").number(vm["percent_tow"], minimum=0.0) / 100.0 * tow * gravity
                else:
                    amp = (lw / "amplitude").number(vm["amplitude"], minimum=0.0)
                ph = np.deg2rad((lw / "phase_deg").number(vm.get("phase_deg", 0.0)))
                row.append(amp * np.exp(1j * ph))
            freqs.append(order * f0)
            loads.append(row)
        if len(set(freqs)) != len(freqs):
            raise (cw / "harmonics").error("harmonic orders must be distinct")
        out.append(Excitation(cid, np.array(freqs), names or (), np.array(loads, dtype=complex)))
    if not out:
        raise w.error("needs at least one flight condition")
    ids = [e.condition_id for e in out]
    if len(set(ids)) != len(ids):
        raise w.error(f"duplicate condition ids in {ids}")
    return tuple(out)


def _parse_limits(data: Any, w: Where) -> tuple[Limit, ...]:
    out = []
    for i, item in enumerate(w.sequence(data)):
        lw = w / i
        lm = lw.mapping(item, ("who", "output", "aw_max"))
        out.append(Limit(
            who=(lw / "who").string(lw.required(lm, "who")),
            aw_max=(lw / "aw_max").number(lw.required(lm, "aw_max"), positive=True),
            output=(lw / "output").string(lm["output"]) if "output" in lm else None,
            where=str(lw),
        ))
    return tuple(out)


def load_study(path: str | Path, builder: ElementBuilder | None = None,
               vehicle_loader=None) -> Study:
    """Read a study file, build the vehicle plants and enumerate the layouts.

    ``builder`` / ``vehicle_loader`` replace the default element factories and
    the vehicle set-up (tests use small hand-built models through them).
    """
    from hems_vibration.layouts import elements as _el

    p = Path(path)
    doc = load_yaml(p, "study")
    root = Where(str(p))
    top = root.mapping(doc, _TOP_FIELDS)
    base = p.parent
    cabin = _cabin(root, root.required(top, "cabin"), p)
    layouts = enumerate_layouts(cabin)
    loader = vehicle_loader or _el.load_vehicle
    vehicle = loader(root / "vehicle", top.get("vehicle", {"model": "demo"}), base)
    _el.check_positions(cabin, vehicle.positions)
    build = builder or _el.default_builder
    plants = _el.build_plants(root / "plants", top.get("plants", [{"id": "nominal"}]), base, vehicle)
    if "conditions" in top or "missions" not in top:
        conditions = parse_conditions(root.required(top, "conditions"), root / "conditions",
                                      vehicle.tow_kg, vehicle.nb_rev_hz, vehicle.gravity)
    else:
        conditions = ()
    missions: tuple[Mission, ...] = ()
    flight_points: dict[str, FlightPoint] = {}
    if "missions" in top:
        missions, extra, flight_points = parse_missions(top["missions"], root / "missions", conditions,
                                                        vehicle.family, [s.role for s in cabin.subjects])
        conditions = tuple(conditions) + extra
        if not missions:
            raise (root / "missions").error("needs at least one mission (or leave the section out)")
    roles = [s.role for s in cabin.subjects]
    costs_raw = top.get("costs", {"table6": ["equal", "patient", "two_crew", "equipment"]})
    if isinstance(costs_raw, str):
        from hems_vibration.resources import resolve_reference

        # relative to the study file or package://, never the current directory
        cp = Path(resolve_reference(costs_raw, base, str(root / "costs")))
        costs = load_costs(cp, cabin.subject_ids, roles, cabin.interchangeable)
    else:
        costs = parse_costs(costs_raw, cabin.subject_ids, roles, cabin.interchangeable, root / "costs")
    b_raw = top.get("baseline", "first")
    bw = root / "baseline"
    if b_raw == "first":
        baseline = 0
    elif isinstance(b_raw, Mapping):
        baseline = layouts.index({str(k): tuple(bw.names(v)) for k, v in bw.mapping(b_raw).items()})
    else:
        try:
            baseline = layouts.index(b_raw)
        except InputError as exc:
            raise bw.error(str(exc)) from None
    rob = (root / "robustness").mapping(top.get("robustness", {}), ("phase_samples", "seed"))
    groups = (root / "groups").names(top["groups"]) if "groups" in top else tuple(
        g for g in DEFAULT_GROUPS if g in roles) + tuple(r for r in dict.fromkeys(roles) if r not in DEFAULT_GROUPS)
    limits = _parse_limits(top.get("limits", []), root / "limits")
    return Study(
        source=str(p),
        cabin=cabin,
        layouts=layouts,
        plants=plants,
        conditions=conditions,
        costs=costs,
        builder=build,
        baseline=baseline,
        limits=limits,
        phase_samples=(root / "robustness" / "phase_samples").integer(rob.get("phase_samples", 0), minimum=0),
        seed=(root / "robustness" / "seed").integer(rob.get("seed", 0), minimum=0),
        groups=groups,
        positions=dict(vehicle.positions),
        missions=missions,
        flight_points=flight_points,
    )


def _cabin(root: Where, value: Any, path: Path) -> Cabin:
    """The ``cabin`` section, or the ``cabin`` section of the study file it names (paths in
    it relative to that file, errors naming it)."""
    if not isinstance(value, str):
        return parse_cabin(value, source=str(path), base_dir=path.parent, where=root / "cabin")
    from hems_vibration.resources import resolve_reference

    ref = Path(resolve_reference(value, path.parent, str(root / "cabin")))
    if not ref.is_file():
        raise (root / "cabin").error(f"cabin file {str(ref)!r} does not exist")
    if ref.resolve() == path.resolve():
        raise (root / "cabin").error("names the study file itself")
    rw = Where(str(ref))
    doc = rw.mapping(load_yaml(ref, "cabin"))
    return parse_cabin(rw.required(doc, "cabin"), source=str(ref), base_dir=ref.parent, where=rw / "cabin")


# ---------------------------------------------------------------------------- running
def study_tasks(study: Study, phase_samples: int | None = None,
                tick=None) -> tuple[list[SweepTask], list[tuple[int, int]]]:
    """One sweep task per plant x condition (with sampled phases appended);
    ``tick()`` is called after each."""
    n_ph = study.phase_samples if phase_samples is None else phase_samples
    dofs = [study.cabin.dof(p) for p in study.cabin.labels]
    tasks, keys = [], []
    for c, cond in enumerate(study.conditions):
        exc = cond.with_sampled_phases(n_ph, study.seed + c) if n_ph else cond
        tables = subject_tables(study.layouts, exc.freqs_hz, study.builder)
        for p, plant in enumerate(study.plants):
            tasks.append(SweepTask(plant_compliance(study.plant_at(plant, cond.condition_id), dofs, exc), tables))
            keys.append((p, c))
            if tick is not None:
                tick()
    return tasks, keys


def run_study(
    study: Study,
    executor: cf.Executor | None = None,
    chunk_size: int = DEFAULT_CHUNK,
    phase_samples: int | None = None,
    progress: bool = True,
) -> StudyResult:
    """Evaluate every layout on every plant and condition, then rank per cost."""
    n_tasks = len(study.plants) * len(study.conditions)
    n_chunks = n_tasks * max(1, -(-len(study.layouts) // chunk_size))
    prog = Progress(n_tasks + n_chunks, "ranking", enabled=progress)  # set-up steps + chunks
    try:
        tasks, keys = study_tasks(study, phase_samples, tick=prog.update)
        aw_flat = sweep(tasks, study.layouts.choice, executor, chunk_size, prog)
    finally:
        prog.close()
    P, C = len(study.plants), len(study.conditions)
    aw = np.empty((P, C) + aw_flat.shape[1:])
    for (p, c), a in zip(keys, aw_flat):
        aw[p, c] = a
    tables = tasks[0].tables
    columns = tuple(col for t in tables for col in t.columns)
    starts = np.cumsum([0] + [len(t.columns) for t in tables])[:-1]
    primary = tuple(int(s + t.primary) for s, t in zip(starts, tables))
    roles = [t.role for t in tables]
    groups = {g: [i for i, r in enumerate(roles) if r == g] for g in study.groups}
    groups = {g: v for g, v in groups.items() if v}
    viol = limit_violations(aw, columns, study.limits)
    feas = ~np.any(viol, axis=-1)  # [P x C x case x L]
    y = aw[..., list(primary)]  # [P x C x case x L x n_sub]
    pareto = np.zeros((P, C, len(study.layouts)), dtype=bool)
    for p in range(P):
        for c in range(C):
            obj = group_vi(y[p, c, 0], roles, list(groups))
            pareto[p, c] = pareto_front(obj) & feas[p, c, 0] if feas[p, c, 0].any() else pareto_front(obj)
    rankings: dict[tuple[str, str, str], Ranking] = {}
    for k, cost in enumerate(study.costs):
        for c, cond in enumerate(study.conditions):
            for r in _rank(study, y[:, c], feas[:, c], cost, cond.condition_id, groups):
                rankings[(r.plant_id, r.condition_id, r.cost_id)] = r
    missions = {m.mission_id: _mission_result(study, m, aw, columns, primary, feas, roles, groups)
                for m in study.missions}
    free = {
        (study.plants[p].plant_id, study.conditions[c].condition_id): task.compliance.free_floor_acc()[:, :, 0]
        for task, (p, c) in zip(tasks, keys)
    }
    return StudyResult(
        study=study,
        columns=columns,
        primary=primary,
        aw=aw,
        violations=viol,
        pareto=pareto,
        rankings=rankings,
        free_floor_acc=free,
        missions=missions,
    )


def _rank(study: Study, y: np.ndarray, feas: np.ndarray, cost: CostMatrix, condition_id: str,
          groups: Mapping[str, Sequence[int]]) -> list[Ranking]:
    """One ranking per plant of one condition (or mission) and cost: ``y`` [P x case x L x n_sub]
    the VI's a_w (m/s^2), ``feas`` [P x case x L]; normalised by the nominal plant's baseline."""
    vi_all = vibration_index(y, cost.W)  # [P x case x L]
    base = float(vi_all[0, 0, study.baseline])
    if not base > 0:
        raise InputError(
            f"cost {cost.cost_id!r}: the baseline layout {study.layouts.layout_id(study.baseline)} has "
            f"VI = 0 on the nominal plant in {condition_id!r}, so results cannot be normalised"
        )
    out = []
    for p, plant in enumerate(study.plants):
        vi = vi_all[p, 0]
        rob = None
        if vi_all.shape[1] > 1:
            rob = phase_robustness(vi_all[p, 1:], base, feas[p, 1:])
        best, sens = weight_sensitivity(y[p, 0], cost.W, dict(groups), feas[p, 0])
        out.append(Ranking(
            plant_id=plant.plant_id,
            condition_id=condition_id,
            cost_id=cost.cost_id,
            order=rank_order(vi, feas[p, 0]),
            vi=vi,
            vi_norm=vi / base,
            baseline_vi=base,
            best=best,
            robustness=rob,
            sensitivity=tuple(sens),
        ))
    return out


def _mission_result(study: Study, mission: Mission, aw: np.ndarray, columns: Sequence[RatingColumn],
                    primary: Sequence[int], feas: np.ndarray, roles: Sequence[str],
                    groups: Mapping[str, Sequence[int]]) -> MissionResult:
    """A mission's exposure from its conditions' a_w ``aw`` [P x C x case x L x n_cols], ranked per
    plant and cost exactly as a condition is, on the subjects' energy-equivalent a_w."""
    cidx = {c.condition_id: i for i, c in enumerate(study.conditions)}
    missing = [c for c in mission.condition_ids if c not in cidx]
    if missing:
        raise InputError(f"mission {mission.mission_id!r} needs condition {missing[0]!r}, which is not evaluated")
    idx = [cidx[c] for c in mission.condition_ids]
    freqs = [float(study.conditions[i].freqs_hz[0]) for i in idx]
    aw_eq, vdv, a8s, vdvs, notes = exposure_arrays(mission, aw[:, idx], columns, freqs, study.cabin.axis)
    feas_m = np.all(feas[:, idx], axis=1)  # [P x case x L]: feasible in every condition
    y = aw_eq[..., list(primary)]  # [P x case x L x n_sub]
    y_seg = aw[:, idx, 0][..., list(primary)]  # [P x seg x L x n_sub]
    pareto = np.zeros((len(study.plants), len(study.layouts)), dtype=bool)
    for p in range(len(study.plants)):
        obj = group_vi(y[p, 0], roles, list(groups))
        pareto[p] = pareto_front(obj) & feas_m[p, 0] if feas_m[p, 0].any() else pareto_front(obj)
    rankings: dict[tuple[str, str], Ranking] = {}
    seg_vi: dict[tuple[str, str], np.ndarray] = {}
    for cost in study.costs:
        for p, r in enumerate(_rank(study, y, feas_m, cost, mission.mission_id, groups)):
            rankings[(r.plant_id, cost.cost_id)] = r
            seg_vi[(r.plant_id, cost.cost_id)] = vibration_index(y_seg[p], cost.W)  # [seg x L]
    return MissionResult(mission, tuple(idx), aw_eq, feas_m, pareto, vdv, a8s, vdvs, rankings, seg_vi, notes)
