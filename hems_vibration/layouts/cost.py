"""Vibration index ``VI = y^T W y`` and cost matrices (paper Eqs. 15-17, Table 6).

``y`` holds one a_w (m/s^2) per subject, in the cabin's subject order; ``W``
[n_subjects x n_subjects] is symmetric positive semi-definite. Cost matrices
are given per subject id or per role (``weights`` -> diagonal W) or as a full
``matrix``. The paper's four matrices of Table 6 are built in
(:data:`TABLE6`, by role). Results are normalised by the VI of a baseline
layout of the nominal plant.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.layouts._yaml import Where, load_yaml

__all__ = [
    "TABLE6",
    "CostMatrix",
    "cost_from_weights",
    "table6_costs",
    "parse_costs",
    "load_costs",
    "vibration_index",
    "group_vi",
]

#: Paper Table 6 as role weights (pilots always weighted; on-off elsewhere).
TABLE6: dict[str, tuple[str, dict[str, float]]] = {
    "equal": ("Equal cost", {"pilot": 1.0, "crew": 1.0, "patient": 1.0, "equipment": 1.0}),
    "patient": ("Focus on patient", {"pilot": 1.0, "crew": 0.0, "patient": 1.0, "equipment": 0.0}),
    "two_crew": ("Focus on two crews", {"pilot": 1.0, "crew": 1.0, "patient": 0.0, "equipment": 0.0}),
    "equipment": ("Focus on equipment", {"pilot": 1.0, "crew": 0.0, "patient": 0.0, "equipment": 1.0}),
}


@dataclass(frozen=True, eq=False)
class CostMatrix:
    """A cost matrix ``W`` over ``subjects`` (cabin order)."""

    cost_id: str
    label: str
    subjects: tuple[str, ...]
    W: np.ndarray

    def __post_init__(self) -> None:
        W = np.array(self.W, dtype=float)
        W.setflags(write=False)
        object.__setattr__(self, "W", W)

    @property
    def diagonal(self) -> bool:
        return bool(np.all(self.W == np.diag(np.diag(self.W))))

    def weight_of(self, subject_id: str) -> float:
        i = self.subjects.index(subject_id)
        return float(self.W[i, i])


def vibration_index(aw: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``y^T W y`` over the last axis: ``aw`` [... x n_subjects] (m/s^2) -> [...] (m^2/s^4)."""
    aw = np.asarray(aw, dtype=float)
    return np.einsum("...i,ij,...j->...", aw, W, aw)


def group_vi(aw: np.ndarray, roles: Sequence[str], groups: Sequence[str]) -> np.ndarray:
    """Per-group sum of a_w^2: [... x n_subjects] -> [... x n_groups] (m^2/s^4)."""
    aw = np.asarray(aw, dtype=float)
    out = np.zeros(aw.shape[:-1] + (len(groups),))
    for g, name in enumerate(groups):
        cols = [i for i, r in enumerate(roles) if r == name]
        if cols:
            out[..., g] = np.sum(aw[..., cols] ** 2, axis=-1)
    return out


def _check_matrix(W: np.ndarray, where: str) -> None:
    if not np.all(np.isfinite(W)):
        raise InputError(f"{where}: cost matrix has non-finite entries")
    if not np.allclose(W, W.T, rtol=0, atol=1e-12 * max(1.0, np.abs(W).max(initial=0))):
        raise InputError(f"{where}: cost matrix must be symmetric")
    if W.size and np.linalg.eigvalsh(W).min() < -1e-12 * max(1.0, np.abs(W).max()):
        raise InputError(f"{where}: cost matrix must be positive semi-definite (VI >= 0)")
    if not np.any(W):
        raise InputError(f"{where}: cost matrix is all zeros")


def _check_interchangeable(W: np.ndarray, subjects: Sequence[str], groups: Sequence[Sequence[str]],
                           where: str) -> None:
    """A layout is a *set* of interchangeable placements, so W must not tell them apart."""
    idx = {s: i for i, s in enumerate(subjects)}
    for g in groups:
        for a, b in zip(g[:-1], g[1:]):
            perm = list(range(len(subjects)))
            perm[idx[a]], perm[idx[b]] = perm[idx[b]], perm[idx[a]]
            if not np.allclose(W[np.ix_(perm, perm)], W, rtol=0, atol=1e-15):
                raise InputError(
                    f"{where}: subjects {a!r} and {b!r} are interchangeable but get different costs"
                )


def cost_from_weights(
    cost_id: str,
    label: str,
    weights: Mapping[str, float],
    subjects: Sequence[str],
    roles: Sequence[str],
    where: str = "",
    default: float | None = None,
) -> CostMatrix:
    """Diagonal cost from weights keyed by subject id or role (an id wins over its role)."""
    where = where or f"cost {cost_id!r}"
    subjects = tuple(subjects)
    for k in weights:
        if k not in subjects and k not in roles:
            raise InputError(
                f"{where}: weight key {k!r} is neither a subject ({', '.join(subjects)}) "
                f"nor a role ({', '.join(dict.fromkeys(roles))})"
            )
    diag = []
    for s, r in zip(subjects, roles):
        if s in weights:
            w = weights[s]
        elif r in weights:
            w = weights[r]
        elif default is not None:
            w = default
        else:
            raise InputError(f"{where}: no weight for subject {s!r} (role {r!r}) and no 'default'")
        if isinstance(w, bool) or not isinstance(w, (int, float)) or not np.isfinite(w) or w < 0:
            raise InputError(f"{where}: weight of {s!r} must be a finite number >= 0, got {w!r}")
        diag.append(float(w))
    W = np.diag(diag)
    _check_matrix(W, where)
    return CostMatrix(cost_id=cost_id, label=label, subjects=subjects, W=W)


def table6_costs(subjects: Sequence[str], roles: Sequence[str],
                 ids: Sequence[str] = tuple(TABLE6)) -> tuple[CostMatrix, ...]:
    """The paper's Table 6 matrices for a cabin (roles the cabin lacks are ignored)."""
    out = []
    for cid in ids:
        if cid not in TABLE6:
            raise InputError(f"unknown Table 6 cost {cid!r} (known: {', '.join(TABLE6)})")
        label, w = TABLE6[cid]
        present = {r: v for r, v in w.items() if r in roles}
        out.append(cost_from_weights(cid, label, present, subjects, roles, where=f"Table 6 cost {cid!r}",
                                     default=0.0))
    return tuple(out)


_COST_FIELDS = ("id", "label", "weights", "default", "subjects", "matrix")


def parse_costs(
    data: Any,
    subjects: Sequence[str],
    roles: Sequence[str],
    interchangeable: Sequence[Sequence[str]] = (),
    where: Where | None = None,
) -> tuple[CostMatrix, ...]:
    """Cost matrices from a ``costs`` mapping::

        table6: [equal, patient, two_crew, equipment]   # built-in, optional
        user:                                           # optional
          - {id: ..., label: ..., weights: {role_or_subject: w, ...}, default: 0}
          - {id: ..., subjects: [...], matrix: [[...], ...]}
    """
    w = where if where is not None else Where("costs")
    m = w.mapping(data, ("table6", "user"))
    subjects = tuple(subjects)
    out: list[CostMatrix] = []
    if "table6" in m:
        ids = (w / "table6").names(m["table6"])
        for i, cid in enumerate(ids):
            if cid not in TABLE6:
                raise (w / "table6" / i).error(f"unknown Table 6 cost {cid!r} (known: {', '.join(TABLE6)})")
        out.extend(table6_costs(subjects, roles, ids))
    for i, item in enumerate((w / "user").sequence(m.get("user", []))):
        cw = w / "user" / i
        cm = cw.mapping(item, _COST_FIELDS)
        cid = (cw / "id").name(cw.required(cm, "id"))
        label = (cw / "label").string(cm.get("label", cid))
        if ("weights" in cm) == ("matrix" in cm):
            raise cw.error("give exactly one of 'weights' or 'matrix'")
        if "weights" in cm:
            wm = (cw / "weights").mapping(cm["weights"])
            default = (cw / "default").number(cm["default"], minimum=0.0) if "default" in cm else None
            cost = cost_from_weights(cid, label, dict(wm), subjects, roles, where=str(cw), default=default)
        else:
            order = (cw / "subjects").names(cw.required(cm, "subjects"))
            if sorted(order) != sorted(subjects):
                raise (cw / "subjects").error(f"must list every subject once: {list(subjects)}")
            rows = (cw / "matrix").sequence(cm["matrix"])
            n = len(order)
            if len(rows) != n:
                raise (cw / "matrix").error(f"needs {n} rows, got {len(rows)}")
            A = np.zeros((n, n))
            for r, row in enumerate(rows):
                vals = (cw / "matrix" / r).sequence(row)
                if len(vals) != n:
                    raise (cw / "matrix" / r).error(f"needs {n} entries, got {len(vals)}")
                for c, v in enumerate(vals):
                    A[r, c] = (cw / "matrix" / r / c).number(v)
            perm = [order.index(s) for s in subjects]
            W = A[np.ix_(perm, perm)]
            _check_matrix(W, str(cw / "matrix"))
            cost = CostMatrix(cost_id=cid, label=label, subjects=subjects, W=W)
        out.append(cost)
    ids = [c.cost_id for c in out]
    for c in out:
        if ids.count(c.cost_id) > 1:
            raise w.error(f"duplicate cost id {c.cost_id!r}")
        _check_interchangeable(c.W, subjects, interchangeable, f"{w}: cost {c.cost_id!r}")
    if not out:
        raise w.error("defines no cost matrix")
    return tuple(out)


def load_costs(path: str | Path, subjects: Sequence[str], roles: Sequence[str],
               interchangeable: Sequence[Sequence[str]] = ()) -> tuple[CostMatrix, ...]:
    """Cost matrices from a YAML file whose top-level key is ``costs``."""
    p = Path(path)
    doc = load_yaml(p, "costs")
    root = Where(str(p))
    top = root.mapping(doc)
    return parse_costs(root.required(top, "costs"), subjects, roles, interchangeable, root / "costs")
