"""Beyond the paper: limits as constraints, Pareto sets, phase robustness, cost sensitivity.

All functions work on plain arrays of a_w / VI values:

- :func:`limit_violations`: per-subject acceleration limits (a_w of a chosen
  rating point <= a limit) as hard constraints on the layouts;
- :func:`pareto_front`: layouts not dominated in the per-group VIs (sum of
  a_w^2 of the pilots, the crew, the patient, the equipment ...);
- :func:`phase_robustness`: over sampled hub-load phases (the paper had to set
  them to zero), each layout's probability of being the best and the spread
  of its normalised VI;
- :func:`weight_sensitivity`: for each subject group, the exact range of a
  factor on that group's cost weights over which the best layout stays best
  (VI is linear in the factor, so the switch points are found in closed form).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.layouts.evaluate import RatingColumn

__all__ = [
    "Limit",
    "limit_violations",
    "pareto_front",
    "PhaseRobustness",
    "phase_robustness",
    "Sensitivity",
    "weight_sensitivity",
    "rank_order",
    "SPREAD_PERCENTILES",
]

SPREAD_PERCENTILES = (0.0, 5.0, 50.0, 95.0, 100.0)


@dataclass(frozen=True)
class Limit:
    """``a_w`` of ``who``'s rating ``output`` (None: the first) must stay <= ``aw_max`` m/s^2.

    ``who`` is a subject id or a role (then it applies to every subject of it).
    """

    who: str
    aw_max: float
    output: str | None = None
    where: str = ""

    def columns(self, columns: Sequence[RatingColumn]) -> list[int]:
        subjects = {c.subject_id for c in columns}
        roles = {c.role for c in columns}
        if self.who not in subjects and self.who not in roles:
            raise InputError(f"{self.where or 'limit'}: {self.who!r} is neither a subject nor a role")
        out = []
        firsts: dict[str, int] = {}
        for i, c in enumerate(columns):
            firsts.setdefault(c.subject_id, i)
        for i, c in enumerate(columns):
            if self.who not in (c.subject_id, c.role):
                continue
            if (self.output is None and firsts[c.subject_id] == i) or self.output == c.output:
                out.append(i)
        if not out:
            raise InputError(
                f"{self.where or 'limit'}: {self.who!r} has no rating output {self.output!r}"
            )
        return out


def limit_violations(aw: np.ndarray, columns: Sequence[RatingColumn], limits: Sequence[Limit]) -> np.ndarray:
    """Boolean [... x n_limits]: limit ``j`` is violated; ``aw`` [... x n_cols]."""
    aw = np.asarray(aw, dtype=float)
    out = np.zeros(aw.shape[:-1] + (len(limits),), dtype=bool)
    for j, lim in enumerate(limits):
        cols = lim.columns(columns)
        out[..., j] = np.any(aw[..., cols] > lim.aw_max, axis=-1)
    return out


def rank_order(vi: np.ndarray, feasible: np.ndarray | None = None) -> np.ndarray:
    """Layout indices best first: feasible ones by VI, then the infeasible ones by VI
    (stable, so equal VIs keep the layout numbering)."""
    vi = np.asarray(vi, dtype=float)
    feas = np.ones(vi.shape, dtype=bool) if feasible is None else np.asarray(feasible, dtype=bool)
    return np.lexsort((np.arange(vi.size), vi, ~feas))


def pareto_front(objectives: np.ndarray, block: int = 1024) -> np.ndarray:
    """Mask of the non-dominated rows of ``objectives`` [L x G] (lower is better).

    Rows are visited in increasing objective sum: a row can only be dominated
    by one with a smaller sum, so each block is checked against the front so
    far and against the earlier rows of its own block. Duplicated rows are all
    kept (none dominates the other).
    """
    obj = np.asarray(objectives, dtype=float)
    L = obj.shape[0]
    mask = np.zeros(L, dtype=bool)
    if L == 0:
        return mask
    order = np.lexsort((np.arange(L), obj.sum(axis=1)))
    front = np.zeros((0, obj.shape[1]))
    for s in range(0, L, block):
        ids = order[s : s + block]
        B = obj[ids]
        dom = np.zeros(ids.size, dtype=bool)
        if front.shape[0]:
            le = np.all(front[None, :, :] <= B[:, None, :], axis=2)
            lt = np.any(front[None, :, :] < B[:, None, :], axis=2)
            dom |= np.any(le & lt, axis=1)
        le = np.all(B[None, :, :] <= B[:, None, :], axis=2)  # [i, j]: j <= i everywhere
        lt = np.any(B[None, :, :] < B[:, None, :], axis=2)
        dom |= np.any(le & lt, axis=1)
        mask[ids[~dom]] = True
        front = np.vstack([front, B[~dom]])
    return mask


@dataclass(frozen=True, eq=False)
class PhaseRobustness:
    """Over ``n_samples`` sampled load-phase sets: ``p_best`` [L] probability of
    being the best feasible layout; ``spread`` [L x 5] percentiles
    (:data:`SPREAD_PERCENTILES`) of the normalised VI; ``p_feasible`` [L]."""

    n_samples: int
    p_best: np.ndarray
    spread: np.ndarray
    p_feasible: np.ndarray


def phase_robustness(vi_samples: np.ndarray, baseline_vi: float,
                     feasible: np.ndarray | None = None) -> PhaseRobustness:
    """``vi_samples`` [n_samples x L] VI per sampled phase set; ``feasible`` the same
    shape (limits checked per sample). Samples with no feasible layout count for none."""
    v = np.asarray(vi_samples, dtype=float)
    n, L = v.shape
    feas = np.ones_like(v, dtype=bool) if feasible is None else np.asarray(feasible, dtype=bool)
    if n == 0:
        nan = np.full(L, np.nan)
        return PhaseRobustness(0, nan, np.full((L, len(SPREAD_PERCENTILES)), np.nan), nan)
    masked = np.where(feas, v, np.inf)
    best = np.argmin(masked, axis=1)
    ok = np.isfinite(masked[np.arange(n), best])
    p_best = np.bincount(best[ok], minlength=L) / n
    spread = np.percentile(v / baseline_vi, SPREAD_PERCENTILES, axis=0).T
    return PhaseRobustness(n, p_best, spread, feas.mean(axis=0))


@dataclass(frozen=True)
class Sensitivity:
    """For the cost weights of ``group`` multiplied by a factor t (t = 1: as given):
    the best layout stays best for ``low <= t <= high``; below ``low`` layout
    ``below`` takes over, above ``high`` layout ``above`` (None: never)."""

    group: str
    low: float
    high: float
    below: int | None
    above: int | None


def weight_sensitivity(aw: np.ndarray, W: np.ndarray, groups: dict[str, Sequence[int]],
                       feasible: np.ndarray | None = None) -> tuple[int, list[Sensitivity]]:
    """Best layout and its sensitivity to each group's weights.

    ``aw`` [L x n_subjects] (the VI's a_w), ``W`` the cost matrix, ``groups``
    group -> subject indices. With ``W(t) = W + (t - 1) W_gg`` (the group's
    diagonal block scaled by t), ``VI_l(t) = A_l + t B_l`` for every layout, so
    the factor where another layout overtakes is ``(A_l - A_b) / (B_b - B_l)``.
    """
    aw = np.asarray(aw, dtype=float)
    L = aw.shape[0]
    feas = np.ones(L, dtype=bool) if feasible is None else np.asarray(feasible, dtype=bool)
    vi = np.einsum("li,ij,lj->l", aw, W, aw)
    order = rank_order(vi, feas)
    b = int(order[0])
    out = []
    for name, idx in groups.items():
        Wg = np.zeros_like(W)
        ii = np.asarray(list(idx), dtype=np.intp)
        Wg[np.ix_(ii, ii)] = W[np.ix_(ii, ii)]
        B = np.einsum("li,ij,lj->l", aw, Wg, aw)
        A = vi - B
        dA, dB = A - A[b], B - B[b]
        others = feas.copy()
        others[b] = False
        low, high, below, above = 0.0, np.inf, None, None
        gain_up = others & (dB < 0)  # these gain on the best as t grows
        if gain_up.any():
            t = np.where(gain_up, dA / np.where(gain_up, -dB, 1.0), np.inf)
            above = int(np.argmin(t))
            high = float(t[above])
        gain_down = others & (dB > 0)  # these gain as t shrinks
        if gain_down.any():
            t = np.where(gain_down, -dA / np.where(gain_down, dB, 1.0), -np.inf)
            below = int(np.argmax(t))
            low = float(t[below])
            if low <= 0.0:
                low, below = 0.0, None
        out.append(Sensitivity(name, max(low, 0.0), high, below, above))
    return b, out
