"""Ranking results as terminal tables, JSON and CSV."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration import iso2631
from hems_vibration.layouts.mission import MissionResult, condition_shares
from hems_vibration.layouts.robustness import SPREAD_PERCENTILES
from hems_vibration.layouts.study import Ranking, StudyResult
from hems_vibration.tables import DEFAULT_WIDTH, Column, Table, render

__all__ = ["column_names", "result_to_dict", "write_json", "write_csv", "ranking_tables", "mission_blocks",
           "mission_drivers", "report_blocks", "format_report"]


def column_names(result: StudyResult) -> list[str]:
    """``subject`` for the VI's rating, ``subject.point(weighting)`` for the others
    (``patient.head(Wj)``)."""
    prim = set(result.primary)
    return [
        c.subject_id if i in prim else f"{c.subject_id}.{c.output.split(':')[0].split('.')[0]}({c.weighting})"
        for i, c in enumerate(result.columns)
    ]


def _num(x: float) -> float | None:
    return None if not math.isfinite(x) else float(x)


def _ranking_dict(result: StudyResult, r: Ranking, p: int, c: int) -> dict[str, Any]:
    st = result.study
    names = column_names(result)
    aw = result.aw[p, c, 0]
    viol = result.violations[p, c, 0]
    rows = []
    for rank, i in enumerate(r.order, start=1):
        lay = st.layouts.layout(int(i))
        row: dict[str, Any] = {
            "rank": rank,
            "layout_id": lay.layout_id,
            "locations": {s: lay.location(s) for s in lay.subject_ids},
            "vi": float(r.vi[i]),
            "vi_normalized": float(r.vi_norm[i]),
            "aw": {n: float(aw[i, j]) for j, n in enumerate(names)},
            "feasible": bool(not viol[i].any()),
            "violated_limits": [f"{lim.who}{':' + lim.output if lim.output else ''}<={lim.aw_max}"
                                for lim, v in zip(st.limits, viol[i]) if v],
            "pareto": bool(result.pareto[p, c, i]),
        }
        if r.robustness is not None:
            row["p_best"] = float(r.robustness.p_best[i])
            row["vi_normalized_spread"] = {
                f"p{int(q)}": float(v) for q, v in zip(SPREAD_PERCENTILES, r.robustness.spread[i])
            }
            row["p_feasible"] = float(r.robustness.p_feasible[i])
        rows.append(row)
    return {
        "plant_id": r.plant_id,
        "condition_id": r.condition_id,
        "cost_id": r.cost_id,
        "baseline_layout_id": st.layouts.layout_id(st.baseline),
        "baseline_vi": r.baseline_vi,
        "best_layout_id": st.layouts.layout_id(r.best),
        "phase_samples": 0 if r.robustness is None else r.robustness.n_samples,
        "layouts": rows,
        "sensitivity": [
            {
                "group": s.group,
                "factor_low": _num(s.low),
                "factor_high": _num(s.high),
                "layout_below": None if s.below is None else st.layouts.layout_id(s.below),
                "layout_above": None if s.above is None else st.layouts.layout_id(s.above),
            }
            for s in r.sensitivity
        ],
    }


def result_to_dict(result: StudyResult) -> dict[str, Any]:
    st = result.study
    out: dict[str, Any] = {
        "study": st.source,
        "cabin": st.cabin.name,
        "units": {"aw": "m/s^2", "vi": "m^2/s^4", "floor_acc": "m/s^2"},
        "subjects": [{"id": s.subject_id, "role": s.role, "model": s.model, "mount": s.mount.pattern}
                     for s in st.cabin.subjects],
        "rating_columns": [
            {"name": n, "subject_id": c.subject_id, "output": c.output, "weighting": c.weighting, "k": c.k,
             "in_vi": i in result.primary}
            for i, (n, c) in enumerate(zip(column_names(result), result.columns))
        ],
        "layouts": [{"layout_id": lay.layout_id, "placements": lay.as_dict()} for lay in st.layouts],
        "baseline_layout_id": st.layouts.layout_id(st.baseline),
        "plants": [{"id": p.plant_id, "label": p.label, "elements": [e.element_id for e in p.elements]}
                   for p in st.plants],
        "conditions": [{"id": e.condition_id, "freqs_hz": e.freqs_hz.tolist(),
                        "inputs": list(e.inputs),
                        "amplitude": np.abs(e.amplitudes[0]).tolist(),
                        "phase_deg": np.degrees(np.angle(e.amplitudes[0])).tolist(),
                        "flight": (st.flight_points[e.condition_id].as_dict()
                                   if e.condition_id in st.flight_points else None)} for e in st.conditions],
        "costs": [{"id": k.cost_id, "label": k.label, "W": k.W.tolist()} for k in st.costs],
        "limits": [{"who": lim.who, "output": lim.output, "aw_max": lim.aw_max} for lim in st.limits],
        "groups": list(st.groups),
        "rankings": [],
        "missions": [_mission_dict(result, m) for m in result.missions.values()],
        "free_floor_acc": {},
    }
    pid = {p.plant_id: i for i, p in enumerate(st.plants)}
    cid = {e.condition_id: i for i, e in enumerate(st.conditions)}
    for (p, c, _k), r in result.rankings.items():
        out["rankings"].append(_ranking_dict(result, r, pid[p], cid[c]))
    for (p, c), acc in result.free_floor_acc.items():
        out["free_floor_acc"].setdefault(p, {})[c] = {
            lab: [float(abs(acc[h, i])) for h in range(acc.shape[0])] for i, lab in enumerate(st.cabin.labels)
        }
    return out


def write_json(result: StudyResult, path: str | Path) -> Path:
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    p.write_text(json.dumps(result_to_dict(result), indent=1) + "\n")
    return p


def write_csv(result: StudyResult, path: str | Path) -> Path:
    """One row per plant x condition x cost x layout."""
    p = Path(path)
    p.parent.mkdir(parents=True, exist_ok=True)
    names = column_names(result)
    st = result.study
    subs = st.cabin.subject_ids
    with p.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["plant_id", "condition_id", "cost_id", "rank", "layout_id"] + [f"loc:{s}" for s in subs]
                   + ["vi", "vi_normalized", "feasible", "pareto", "p_best"] + [f"aw:{n}" for n in names])
        d = result_to_dict(result)
        for r in d["rankings"]:
            for row in r["layouts"]:
                w.writerow([r["plant_id"], r["condition_id"], r["cost_id"], row["rank"], row["layout_id"]]
                           + [row["locations"][s] for s in subs]
                           + [repr(row["vi"]), repr(row["vi_normalized"]), int(row["feasible"]), int(row["pareto"]),
                              "" if "p_best" not in row else repr(row["p_best"])]
                           + [repr(row["aw"][n]) for n in names])
    return p


def _location_groups(result: StudyResult) -> list[tuple[str, tuple[str, ...]]]:
    """(header, members): interchangeable subjects share one column ('crew1+crew2')."""
    st = result.study
    out, done = [], set()
    for s in st.cabin.subject_ids:
        if s in done:
            continue
        g = st.cabin.group_of(s) or (s,)
        out.append(("+".join(g), g))
        done.update(g)
    return out


def _location_cells(result: StudyResult, i: int) -> list[str]:
    lay = result.study.layouts.layout(i)
    return ["+".join(lay.location(m) for m in members) for _, members in _location_groups(result)]


def _ranking_heading(result: StudyResult, r: Ranking) -> str:
    st = result.study
    plant = next(x for x in st.plants if x.plant_id == r.plant_id)
    cost = next(k for k in st.costs if k.cost_id == r.cost_id)
    return (f"== plant {plant.plant_id!r} ({plant.label}), condition {r.condition_id!r}, cost {cost.cost_id!r} "
            f"({cost.label})\n   baseline {st.layouts.layout_id(st.baseline)} on {st.plants[0].plant_id!r}: "
            f"VI0 = {r.baseline_vi:.4g} m^2/s^4")


_KEYS = (Column("rank"), Column("layout", "left"))


def ranking_tables(result: StudyResult, r: Ranking, top: int | None = None) -> list[Table]:
    """One ranking as tables of one kind each, rows best first, every table keyed
    by rank and layout: the ranking (VI/VI0, phase robustness, flags), where each
    subject sits (attachment points), each rating column's a_w (m/s^2), and the
    cost sensitivity of the best layout. Headers name the subject on the first
    line and the quantity on the second, so a header never means two things."""
    st = result.study
    p = [x.plant_id for x in st.plants].index(r.plant_id)
    c = [x.condition_id for x in st.conditions].index(r.condition_id)
    return _ranking_tables(result, r, result.aw[p, c, 0], result.violations[p, c, 0].any(axis=-1),
                           result.pareto[p, c], top)


def _ranking_tables(result: StudyResult, r: Ranking, aw: np.ndarray, infeasible: np.ndarray, pareto: np.ndarray,
                    top: int | None, what: str = "the condition's", aw_name: str = "a_w",
                    with_where: bool = True) -> list[Table]:
    """:func:`ranking_tables` of ``aw`` [L x n_cols], ``infeasible`` [L], ``pareto`` [L]
    (a condition's, or a mission's a_w,eq with ``what`` naming it)."""
    st = result.study
    names = column_names(result)
    rob = r.robustness
    order = [int(i) for i in (r.order if top is None else r.order[:top])]
    more = f"... {len(r.order) - top} more layouts (see --json/--csv)" if top is not None and len(r.order) > top \
        else ""
    keys = {i: (str(rank), st.layouts.layout_id(i)) for rank, i in enumerate(order, start=1)}

    cols = [*_KEYS, Column("VI/VI0")]
    if rob is not None:
        cols += [Column("P(best)"), Column("VI/VI0\np5"), Column("VI/VI0\np95")]
    cols.append(Column("flags", "left"))
    rows = []
    for i in order:
        cells = [*keys[i], f"{r.vi_norm[i]:.4f}"]
        if rob is not None:
            cells += [f"{rob.p_best[i]:.3f}", f"{rob.spread[i, 1]:.3f}", f"{rob.spread[i, 3]:.3f}"]
        flags = (["pareto"] if pareto[i] else []) + (["LIMIT"] if infeasible[i] else [])
        rows.append(tuple(cells + [",".join(flags)]))
    robust = ("" if rob is None else
              f"; P(best), p5, p95 over {rob.n_samples} sampled hub-load phase sets")
    ranking = Table(f"ranking: VI / VI0 at {what} phases{robust}", tuple(cols), tuple(rows), keys=2,
                    caption="flags: pareto = not dominated in the group VIs; LIMIT = violates an a_w limit"
                    + (f"\n{more}" if more else ""))

    groups = _location_groups(result)
    where = Table("attachment points of each subject", (*_KEYS, *(
        Column(f"{h}\n{'points' if sum(st.cabin.subject(s).mount.n_points for s in m) > 1 else 'point'}", "left")
        for h, m in groups)),
        tuple((*keys[i], *_location_cells(result, i)) for i in order), keys=2, caption=more)

    a_w = Table(f"{aw_name} (m/s^2) per rating point (ISO 2631-1 weighted rms"
                f"{', energy-equivalent over the mission' if aw_name != 'a_w' else ''})",
                (*_KEYS, *(Column(f"{n}\n{aw_name}") for n in names)),
                tuple((*keys[i], *(f"{aw[i, j]:.4f}" for j in range(len(names)))) for i in order), keys=2,
                caption=more)
    tables = [ranking, where, a_w] if with_where else [ranking, a_w]
    if r.sensitivity:
        best = st.layouts.layout_id(r.best)

        def lid(x):
            return "-" if x is None else st.layouts.layout_id(x)

        tables.append(Table(
            f"sensitivity: {best} stays best while one group's cost weights are scaled by a factor in [low, high]",
            (Column("group", "left"), Column("factor\nlow"), Column("factor\nhigh"), Column("best\nbelow", "left"),
             Column("best\nabove", "left")),
            tuple((s.group, f"{s.low:.3g}", "inf" if not math.isfinite(s.high) else f"{s.high:.3g}",
                   lid(s.below), lid(s.above)) for s in r.sensitivity), keys=1))
    return tables


def report_blocks(result: StudyResult, top: int | None = None) -> list[Table | str]:
    """The whole study as text lines and tables (:mod:`hems_vibration.tables`):
    a summary, then per plant x condition x cost a heading and :func:`ranking_tables`."""
    st = result.study
    names = column_names(result)
    blocks: list[Table | str] = [
        f"{st.cabin.name}: {len(st.layouts)} feasible layouts from {len(st.cabin.rules)} rules "
        f"({st.source}); a_w in m/s^2 ({', '.join(names)})",
    ]
    if st.limits:
        blocks.append("limits: " + ", ".join(f"{lim.who}{':' + lim.output if lim.output else ''} <= {lim.aw_max} m/s^2"
                                             for lim in st.limits))
    blocks.append("")
    for r in result.rankings.values():
        blocks += [_ranking_heading(result, r), *ranking_tables(result, r, top)]
    for m in result.missions.values():
        blocks += mission_blocks(result, m, top)
    return blocks


def format_report(result: StudyResult, top: int | None = None, width: int = DEFAULT_WIDTH) -> str:
    """:func:`report_blocks` as plain text, every line at most ``width`` columns."""
    return render(report_blocks(result, top), width)


# ---------------------------------------------------------------------------- missions
#: share of a layout's mission exposure the named driving segments make up at least
DRIVER_SHARE = 0.8


def _segment_rank(result: StudyResult, plant_id: str, condition_id: str, cost_id: str, layout: int) -> int:
    """1-based rank of ``layout`` in a condition's ranking."""
    return int(np.flatnonzero(result.ranking(plant_id, condition_id, cost_id).order == layout)[0]) + 1


def mission_drivers(result: StudyResult, m: MissionResult, plant_id: str, cost_id: str) -> dict[str, Any]:
    """Which conditions drive a mission's choice (plant, cost), as plain data.

    ``best`` / ``runner_up``: layout indices of the mission ranking; ``segment_best``:
    the best layout of each segment's condition; ``best_rank``: the mission best's rank
    in each; ``shares`` [n_seg x L]: :func:`~hems_vibration.layouts.mission.condition_shares`;
    ``drivers``: the segments making up at least :data:`DRIVER_SHARE` of the best's
    exposure, largest first; ``margin`` [n_seg]: each segment's part of the runner-up's
    lead lost, ``T_i (VI_i(runner-up) - VI_i(best)) / (T VI0)`` (sums to the mission
    VI/VI0 difference for a diagonal cost), ``None`` with a single layout.
    """
    r = m.ranking(plant_id, cost_id)
    seg_vi = m.segment_vi[(plant_id, cost_id)]
    T = m.mission.durations_s
    best = int(r.order[0])
    runner = int(r.order[1]) if len(r.order) > 1 else None
    shares = condition_shares(seg_vi, T)
    by = np.argsort(-shares[:, best], kind="stable")
    cum = np.cumsum(shares[by, best])
    drivers = [int(i) for i in by[: int(np.searchsorted(cum, DRIVER_SHARE - 1e-12)) + 1]]
    margin = None
    if runner is not None:
        margin = T * (seg_vi[:, runner] - seg_vi[:, best]) / (m.mission.duration_s * r.baseline_vi)
    conds = m.mission.condition_ids
    return {
        "best": best,
        "runner_up": runner,
        "segment_best": [int(result.ranking(plant_id, c, cost_id).order[0]) for c in conds],
        "best_rank": [_segment_rank(result, plant_id, c, cost_id, best) for c in conds],
        "shares": shares,
        "drivers": drivers,
        "margin": margin,
    }


def _drivers_text(result: StudyResult, m: MissionResult, d: dict[str, Any]) -> str:
    """One paragraph: is the mission's best the best everywhere, which segments carry its
    exposure, and which decide it against the runner-up."""
    lid = result.study.layouts.layout_id
    conds = m.mission.condition_ids
    b = lid(d["best"])
    not_best = [f"{conds[i]} ({lid(x)})" for i, x in enumerate(d["segment_best"]) if x != d["best"]]
    text = (f"{b} is best over the mission and in {len(conds) - len(not_best)} of {len(conds)} segments"
            + (f" (not in: {', '.join(not_best)})" if not_best else "") + ". ")
    sh = d["shares"][:, d["best"]]
    text += ", ".join(f"{conds[i]} {100 * sh[i]:.0f} %" for i in d["drivers"]) + " of its mission exposure (T_i VI_i)"
    if d["margin"] is not None:
        mg = d["margin"]
        tot = float(mg.sum())
        if tot > 0:
            big = np.argsort(-np.abs(mg), kind="stable")[:3]
            text += (f"; its lead over {lid(d['runner_up'])} (VI/VI0 {tot:.4f}) comes from "
                     + ", ".join(f"{conds[i]} {100 * mg[i] / tot:+.0f} %" for i in big))
        else:
            text += f"; it ties with {lid(d['runner_up'])}"
    return text + "."


def _segments_table(result: StudyResult, m: MissionResult) -> Table:
    st = result.study
    T = m.mission.durations_s
    rows = []
    for j, (seg, t) in enumerate(zip(m.mission.segments, T)):
        fp = st.flight_points.get(seg.condition_id)
        f0 = st.conditions[m.conditions[j]].freqs_hz[0]
        flight = (["ground" if fp.on_ground else "flight", f"{fp.airspeed_m_s:g}", f"{fp.rotor_speed_rpm:g}",
                   f"{fp.gross_weight_kg:g}", f"{fp.load_fraction:.3f}"] if fp is not None else ["-"] * 5)
        rows.append((str(j + 1), seg.condition_id, *flight, f"{f0:.2f}", f"{t / 60:.1f}", f"{t / T.sum():.3f}"))
    return Table(
        f"mission {m.mission.mission_id!r} segments ({m.mission.label}); hub-load fraction of Table 5 at the weight",
        (Column("#"), Column("condition", "left"), Column("on", "left"), Column("airspeed\nm/s"),
         Column("rotor\nrpm"), Column("weight\nkg"), Column("hub load\nfraction"), Column("Nb/rev\nHz"),
         Column("T\nmin"), Column("time\nshare")), tuple(rows), keys=2)


def _exposure_tables(result: StudyResult, m: MissionResult, p: int) -> list[Table | str]:
    """A plant's VDV over one mission (people) and the shift's A(8) and VDV with the EU verdict."""
    st = result.study
    names = column_names(result)
    mi = m.mission
    people = [j for j in range(len(names)) if np.isfinite(m.vdv[p, :, j]).any()]
    workers = [j for j in range(len(names)) if np.isfinite(m.shift_a8[p, :, j]).any()]
    lids = [st.layouts.layout_id(i) for i in range(len(st.layouts))]
    out: list[Table | str] = [Table(
        f"VDV (m/s^1.75) over one mission of {mi.duration_s / 60:.0f} min, people only",
        (Column("layout", "left"), *(Column(f"{names[j]}\nVDV") for j in people)),
        tuple((lids[i], *(f"{m.vdv[p, i, j]:.4f}" for j in people)) for i in range(len(lids))), keys=1)]
    if workers:
        rows = []
        for i in range(len(lids)):
            verdicts = [iso2631.eu_assessment(float(m.shift_a8[p, i, j]), float(m.shift_vdv[p, i, j]))
                        for j in workers]
            eu = "limit" if any(v.exceeds_limit for v in verdicts) else (
                "action" if any(v.exceeds_action for v in verdicts) else "below")
            rows.append((lids[i], *(x for j in workers for x in (f"{m.shift_a8[p, i, j]:.4f}",
                                                                   f"{m.shift_vdv[p, i, j]:.4f}")), eu))
        out.append(Table(
            f"shift of {mi.missions_per_shift} missions ({mi.shift_s / 3600:.2f} h): daily A(8) (m/s^2) and VDV "
            f"(m/s^1.75) of the {' and '.join(mi.shift_roles)}",
            (Column("layout", "left"), *(Column(f"{names[j]}\n{q}") for j in workers for q in ("A(8)", "VDV")),
             Column("EU\nverdict", "left")), tuple(rows), keys=1,
            caption=f"EU 2002/44/EC: action {iso2631.EU_ACTION_A8} m/s^2 / {iso2631.EU_ACTION_VDV} m/s^1.75, "
                    f"limit {iso2631.EU_LIMIT_A8} / {iso2631.EU_LIMIT_VDV}; vertical axis only (the subjects "
                    "couple vertically)"))
    out += [f"note: {n}" for n in m.notes]
    return out


def mission_blocks(result: StudyResult, m: MissionResult, top: int | None = None) -> list[Table | str]:
    """A mission as text and tables: its segments; per plant the people's exposure; per
    plant x cost the mission ranking, the ranking in each condition beside it, and which
    conditions drive the choice."""
    st = result.study
    mi = m.mission
    lid = st.layouts.layout_id
    blocks: list[Table | str] = [
        f"== mission {mi.mission_id!r} ({mi.label}): {len(mi.segments)} segments, {mi.duration_s / 60:.0f} min; "
        f"a shift is {mi.missions_per_shift} missions",
        _segments_table(result, m)]
    conds = mi.condition_ids
    for p, plant in enumerate(st.plants):
        blocks += [f"== mission {mi.mission_id!r}, plant {plant.plant_id!r} ({plant.label}): exposure",
                   *_exposure_tables(result, m, p)]
        for cost in st.costs:
            r = m.ranking(plant.plant_id, cost.cost_id)
            blocks.append(
                f"== mission {mi.mission_id!r}, plant {plant.plant_id!r} ({plant.label}), cost {cost.cost_id!r} "
                f"({cost.label})\n   baseline {lid(st.baseline)} on {st.plants[0].plant_id!r}: mission VI0 = "
                f"{r.baseline_vi:.4g} m^2/s^4 (VI of the subjects' a_w,eq)")
            blocks += _ranking_tables(result, r, m.aw_eq[p, 0], ~m.feasible[p, 0], m.pareto[p], top,
                                      what="each condition's", aw_name="a_w,eq", with_where=False)
            order = [int(i) for i in (r.order if top is None else r.order[:top])]
            cond_r = [result.ranking(plant.plant_id, c, cost.cost_id) for c in conds]
            beside = Table(
                "beside: VI/VI0 in each condition (its own VI0; * = best there)",
                (*_KEYS, Column("mission\nVI/VI0"), *(Column(f"{c}\nVI/VI0") for c in conds)),
                tuple((str(k), lid(i), f"{r.vi_norm[i]:.4f}",
                       *(f"{cr.vi_norm[i]:.4f}{'*' if int(cr.order[0]) == i else ''}" for cr in cond_r))
                      for k, i in enumerate(order, start=1)), keys=2)
            d = mission_drivers(result, m, plant.plant_id, cost.cost_id)
            tops = order[:3]
            rows = []
            for j, c in enumerate(conds):
                rows.append((str(j + 1), c, f"{mi.durations_s[j] / mi.duration_s:.3f}", lid(d["segment_best"][j]),
                             str(d["best_rank"][j]), *(f"{d['shares'][j, i]:.3f}" for i in tops),
                             *([] if d["margin"] is None else [f"{d['margin'][j]:+.4f}"])))
            cols = [Column("#"), Column("condition", "left"), Column("time\nshare"), Column("best\nthere", "left"),
                    Column(f"{lid(d['best'])}\nrank"), *(Column(f"{lid(i)}\nshare") for i in tops)]
            if d["margin"] is not None:
                cols.append(Column(f"{lid(d['runner_up'])}-{lid(d['best'])}\nVI/VI0"))
            drivers = Table("which conditions drive the choice: share of each layout's mission exposure T_i VI_i; "
                            "the runner-up's excess T_i (VI_i - VI_i,best) / (T VI0)", tuple(cols), tuple(rows),
                            keys=2, caption=_drivers_text(result, m, d))
            blocks += [beside, drivers]
    return blocks


def _mission_dict(result: StudyResult, m: MissionResult) -> dict[str, Any]:
    st = result.study
    mi = m.mission
    names = column_names(result)
    lid = st.layouts.layout_id
    T = mi.durations_s

    def cols(a: np.ndarray) -> dict[str, float | None]:
        return {n: _num(float(a[j])) for j, n in enumerate(names)}

    exposure: dict[str, Any] = {}
    for p, plant in enumerate(st.plants):
        per = {}
        for i in range(len(st.layouts)):
            eu = {}
            for j, n in enumerate(names):
                if np.isfinite(m.shift_a8[p, i, j]):
                    v = iso2631.eu_assessment(float(m.shift_a8[p, i, j]), float(m.shift_vdv[p, i, j]))
                    eu[n] = {"exceeds_action": v.exceeds_action, "exceeds_limit": v.exceeds_limit}
            per[lid(i)] = {"aw_eq": cols(m.aw_eq[p, 0, i]), "vdv": cols(m.vdv[p, i]),
                           "shift_a8": cols(m.shift_a8[p, i]), "shift_vdv": cols(m.shift_vdv[p, i]), "eu": eu}
        exposure[plant.plant_id] = per
    rankings = []
    for (pid, kid), r in m.rankings.items():
        p = [x.plant_id for x in st.plants].index(pid)
        d = mission_drivers(result, m, pid, kid)
        seg_vi = m.segment_vi[(pid, kid)]
        rows = []
        for rank, i in enumerate(r.order, start=1):
            i = int(i)
            row: dict[str, Any] = {
                "rank": rank, "layout_id": lid(i), "vi": float(r.vi[i]), "vi_normalized": float(r.vi_norm[i]),
                "feasible": bool(m.feasible[p, 0, i]), "pareto": bool(m.pareto[p, i]),
                "segment_vi": [float(v) for v in seg_vi[:, i]],
                "segment_share": [_num(float(v)) for v in d["shares"][:, i]],
                "segment_rank": [_segment_rank(result, pid, c, kid, i) for c in mi.condition_ids],
            }
            if r.robustness is not None:
                row["p_best"] = float(r.robustness.p_best[i])
                row["vi_normalized_spread"] = {f"p{int(q)}": float(v)
                                               for q, v in zip(SPREAD_PERCENTILES, r.robustness.spread[i])}
            rows.append(row)
        rankings.append({
            "plant_id": pid, "cost_id": kid, "baseline_vi": r.baseline_vi, "best_layout_id": lid(r.best),
            "runner_up_layout_id": None if d["runner_up"] is None else lid(d["runner_up"]),
            "segment_best_layout_id": [lid(x) for x in d["segment_best"]],
            "best_in_every_segment": all(x == d["best"] for x in d["segment_best"]),
            "driving_segments": [mi.segments[i].condition_id for i in d["drivers"]],
            "runner_up_excess": None if d["margin"] is None else [float(v) for v in d["margin"]],
            "summary": _drivers_text(result, m, d),
            "phase_samples": 0 if r.robustness is None else r.robustness.n_samples,
            "layouts": rows,
            "sensitivity": [{"group": s.group, "factor_low": _num(s.low), "factor_high": _num(s.high),
                             "layout_below": None if s.below is None else lid(s.below),
                             "layout_above": None if s.above is None else lid(s.above)} for s in r.sensitivity],
        })
    return {
        "id": mi.mission_id, "label": mi.label, "duration_s": mi.duration_s,
        "missions_per_shift": mi.missions_per_shift, "shift_s": mi.shift_s, "shift_roles": list(mi.shift_roles),
        "segments": [{"condition_id": s.condition_id, "duration_s": s.duration_s,
                      "time_share": float(t / T.sum())} for s, t in zip(mi.segments, T)],
        "units": {"aw_eq": "m/s^2", "vdv": "m/s^1.75", "shift_a8": "m/s^2", "shift_vdv": "m/s^1.75",
                  "vi": "m^2/s^4"},
        "notes": list(m.notes), "exposure": exposure, "rankings": rankings,
    }
