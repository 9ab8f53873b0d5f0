"""Ranking results as terminal tables, JSON and CSV."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.layouts.robustness import SPREAD_PERCENTILES
from hems_vibration.layouts.study import Ranking, StudyResult
from hems_vibration.tables import DEFAULT_WIDTH, Column, Table, render

__all__ = ["column_names", "result_to_dict", "write_json", "write_csv", "ranking_tables", "report_blocks",
           "format_report"]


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
                        "phase_deg": np.degrees(np.angle(e.amplitudes[0])).tolist()} for e in st.conditions],
        "costs": [{"id": k.cost_id, "label": k.label, "W": k.W.tolist()} for k in st.costs],
        "limits": [{"who": lim.who, "output": lim.output, "aw_max": lim.aw_max} for lim in st.limits],
        "groups": list(st.groups),
        "rankings": [],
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
    names = column_names(result)
    aw = result.aw[p, c, 0]
    viol = result.violations[p, c, 0]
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
        flags = (["pareto"] if result.pareto[p, c, i] else []) + (["LIMIT"] if viol[i].any() else [])
        rows.append(tuple(cells + [",".join(flags)]))
    robust = ("" if rob is None else
              f"; P(best), p5, p95 over {rob.n_samples} sampled hub-load phase sets")
    ranking = Table(f"ranking: VI / VI0 at the condition's phases{robust}", tuple(cols), tuple(rows), keys=2,
                    caption="flags: pareto = not dominated in the group VIs; LIMIT = violates an a_w limit"
                    + (f"\n{more}" if more else ""))

    groups = _location_groups(result)
    where = Table("attachment points of each subject", (*_KEYS, *(
        Column(f"{h}\n{'points' if sum(st.cabin.subject(s).mount.n_points for s in m) > 1 else 'point'}", "left")
        for h, m in groups)),
        tuple((*keys[i], *_location_cells(result, i)) for i in order), keys=2, caption=more)

    a_w = Table("a_w (m/s^2) per rating point (ISO 2631-1 weighted rms)",
                (*_KEYS, *(Column(f"{n}\na_w") for n in names)),
                tuple((*keys[i], *(f"{aw[i, j]:.4f}" for j in range(len(names)))) for i in order), keys=2,
                caption=more)
    tables = [ranking, where, a_w]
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
    return blocks


def format_report(result: StudyResult, top: int | None = None, width: int = DEFAULT_WIDTH) -> str:
    """:func:`report_blocks` as plain text, every line at most ``width`` columns."""
    return render(report_blocks(result, top), width)
