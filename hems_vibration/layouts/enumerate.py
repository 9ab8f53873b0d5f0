"""Derive every feasible cabin layout from the rules (nothing lists layouts by hand).

A layout places every subject of the cabin: one point for a seat, an ordered
pair for an oriented two-point subject (the patient: head end first), an
unordered pair for a symmetric one (the equipment). Interchangeable subjects
(the two crew) make a layout a *set* of their placements: only the canonical
ordering (non-decreasing candidate index) is kept.

The enumerator is a vectorised join: partial layouts are integer arrays of
candidate indices plus bit masks of occupied points; adding a subject crosses
the partial rows with its candidates and keeps the rows that pass every rule
that has become decidable. Subjects are joined most-constrained first, and
large products are processed depth-first in chunks so memory stays bounded.
:func:`check_layout` is an independent, scalar rule checker (for tests and for
user-given layouts).
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.layouts.cabin import Cabin, Rule, SubjectSpec

__all__ = [
    "Layout",
    "LayoutSet",
    "InfeasibleRulesError",
    "candidate_placements",
    "enumerate_layouts",
    "count_layouts",
    "check_layout",
    "placement_fits_mount",
]


class InfeasibleRulesError(InputError):
    """The rules leave no feasible layout; ``rule`` is the one that empties the set."""

    def __init__(self, message: str, rule: Rule | None = None) -> None:
        super().__init__(message)
        self.rule = rule


@dataclass(frozen=True)
class Layout:
    """One layout: ``placements`` = (subject_id, points) in the cabin's subject order."""

    layout_id: str
    placements: tuple[tuple[str, tuple[str, ...]], ...]

    def points(self, subject_id: str) -> tuple[str, ...]:
        for s, pts in self.placements:
            if s == subject_id:
                return pts
        raise KeyError(subject_id)

    def location(self, subject_id: str) -> str:
        """Points joined by '-' (``"3L-3R"``; oriented subjects: head end first)."""
        return "-".join(self.points(subject_id))

    @property
    def subject_ids(self) -> tuple[str, ...]:
        return tuple(s for s, _ in self.placements)

    def as_dict(self) -> dict[str, list[str]]:
        return {s: list(p) for s, p in self.placements}

    def describe(self) -> str:
        return ", ".join(f"{s} {'-'.join(p)}" for s, p in self.placements)


@dataclass(frozen=True, eq=False)
class LayoutSet:
    """Every feasible layout of a cabin, compactly.

    ``candidates[s]``: the placements (point-label tuples) subject ``s`` (cabin
    order) may take; ``choice`` [n_layouts x n_subjects] int: candidate index
    per subject. Layout ``i`` has id ``f"L{i+1}"``.
    """

    cabin: Cabin
    candidates: tuple[tuple[tuple[str, ...], ...], ...]
    choice: np.ndarray
    _ids: dict = field(default_factory=dict, init=False, repr=False)

    def __len__(self) -> int:
        return int(self.choice.shape[0])

    @property
    def subject_ids(self) -> tuple[str, ...]:
        return self.cabin.subject_ids

    def layout_id(self, i: int) -> str:
        return f"L{i + 1}"

    def layout(self, i: int) -> Layout:
        row = self.choice[i]
        return Layout(
            layout_id=self.layout_id(i),
            placements=tuple(
                (sid, self.candidates[j][int(row[j])]) for j, sid in enumerate(self.subject_ids)
            ),
        )

    def __iter__(self) -> Iterator[Layout]:
        for i in range(len(self)):
            yield self.layout(i)

    def layouts(self) -> list[Layout]:
        return list(self)

    def find(self, placements: Mapping[str, Sequence[str]]) -> int:
        """Index of the layout with these placements (interchangeable subjects as a set)."""
        key = _canonical_key(self.cabin, {s: tuple(p) for s, p in placements.items()})
        if not self._ids:
            for i, lay in enumerate(self):
                self._ids[_canonical_key(self.cabin, dict(lay.placements))] = i
        if key not in self._ids:
            raise InputError(
                f"{self.cabin.source}: the layout {dict(placements)} is not among the "
                f"{len(self)} feasible layouts"
            )
        return self._ids[key]

    def index(self, ref: str | int | Mapping[str, Sequence[str]]) -> int:
        """Layout index from an id (``"L3"``), a 1-based number, or placements."""
        if isinstance(ref, Mapping):
            return self.find(ref)
        if isinstance(ref, int) and not isinstance(ref, bool):
            i = ref - 1
        elif isinstance(ref, str) and ref.startswith("L") and ref[1:].isdigit():
            i = int(ref[1:]) - 1
        else:
            raise InputError(f"layout reference {ref!r}: expected 'L<n>', a number or placements")
        if not 0 <= i < len(self):
            raise InputError(f"layout reference {ref!r}: there are {len(self)} layouts")
        return i


def _canonical_key(cabin: Cabin, placements: Mapping[str, tuple[str, ...]]) -> tuple:
    """Hashable form in which interchangeable subjects form a multiset."""
    items = []
    done: set[str] = set()
    for s in cabin.subject_ids:
        if s in done:
            continue
        g = cabin.group_of(s)
        if g is None:
            items.append((s, placements.get(s)))
            done.add(s)
        else:
            items.append((g, tuple(sorted(placements.get(m, ()) for m in g))))
            done.update(g)
    return tuple(items)


# ---------------------------------------------------------------------------- candidates
def placement_fits_mount(cabin: Cabin, subject: SubjectSpec, points: Sequence[str]) -> bool:
    """Whether ``points`` is a placement allowed by the subject's mounting pattern."""
    pts = tuple(points)
    m = subject.mount
    if len(pts) != m.n_points or len(set(pts)) != len(pts):
        return False
    if m.pattern == "single":
        return True
    a, b = cabin.point(pts[0]), cabin.point(pts[1])
    ds = abs(cabin.side_index(a.side) - cabin.side_index(b.side))
    if m.pattern == "lateral":
        return a.row == b.row and ds == m.span
    return a.side == b.side and abs(a.row - b.row) == m.span


def candidate_placements(cabin: Cabin, subject: SubjectSpec) -> tuple[tuple[str, ...], ...]:
    """Every placement the mounting pattern allows, in cabin point order.

    Symmetric two-point subjects get each pair once (file order); oriented
    ones both orientations (first point = first of ``ends``).
    """
    labels = cabin.labels
    if subject.mount.n_points == 1:
        return tuple((p,) for p in labels)
    out = []
    for i, a in enumerate(labels):
        for j, b in enumerate(labels):
            if i == j or (not subject.oriented and j < i):
                continue
            if placement_fits_mount(cabin, subject, (a, b)):
                out.append((a, b))
    return tuple(out)


# ---------------------------------------------------------------------------- scalar check
def check_layout(cabin: Cabin, placements: Mapping[str, Sequence[str]]) -> list[str]:
    """Ids of the rules the layout violates ('mount:<subject>' for a bad mount,
    'missing:<subject>' for an unplaced subject). Independent of the enumerator."""
    bad: list[str] = []
    pl = {s: tuple(p) for s, p in placements.items()}
    for s in cabin.subjects:
        if s.subject_id not in pl:
            bad.append(f"missing:{s.subject_id}")
        elif not placement_fits_mount(cabin, s, pl[s.subject_id]):
            bad.append(f"mount:{s.subject_id}")
    if bad:
        return bad

    def near(a: Sequence[str], b: Sequence[str]) -> bool:
        return any(cabin.adjacent(p, q) for p in a for q in b)

    def part_points(sid: str, part: str | None) -> tuple[str, ...]:
        if part is None:
            return pl[sid]
        return (pl[sid][cabin.subject(sid).ends.index(part)],)

    for r in cabin.rules:
        ok = True
        if r.kind == "fixed":
            for s, pts in r.placements:
                spec = cabin.subject(s)
                ok &= pl[s] == pts if spec.oriented else set(pl[s]) == set(pts)
        elif r.kind == "exclusive":
            pts = cabin.labels if r.all_points else r.points
            for p in pts:
                ok &= sum(p in v for v in pl.values()) <= 1
        elif r.kind == "forbidden":
            ok = all(not (set(pl[s]) & set(r.points)) for s in r.subjects)
        elif r.kind == "adjacent":
            target = part_points(r.target, r.part)  # type: ignore[arg-type]
            ok = all(near(pl[s], target) for s in r.subjects)
        elif r.kind == "mutually_adjacent":
            members = list(r.subjects)
            reached = {members[0]}
            grew = True
            while grew:
                grew = False
                for m in members:
                    if m not in reached and any(near(pl[m], pl[o]) for o in reached):
                        reached.add(m)
                        grew = True
            ok = len(reached) == len(members)
        if not ok:
            bad.append(r.rule_id)
    return bad


# ---------------------------------------------------------------------------- vectorised join
@dataclass(frozen=True, eq=False)
class _Domain:
    pts: np.ndarray  # (D, k) point indices
    mask: np.ndarray  # (D, W) uint64 occupied points
    nbr: np.ndarray  # (D, W) uint64 points adjacent to any of its points
    parts: dict  # part name -> (D, W) uint64


def _bits(idx: Sequence[int], n_words: int) -> np.ndarray:
    out = np.zeros(n_words, dtype=np.uint64)
    for i in idx:
        out[i // 64] |= np.uint64(1) << np.uint64(i % 64)
    return out


class _Compiled:
    """Point bit masks, candidate domains after unary rules, pairwise rules."""

    def __init__(self, cabin: Cabin, rules: Sequence[Rule]) -> None:
        self.cabin = cabin
        labels = cabin.labels
        self.pindex = {p: i for i, p in enumerate(labels)}
        P = len(labels)
        W = max(1, (P + 63) // 64)
        self.n_words = W
        adj = np.zeros((P, W), dtype=np.uint64)
        for i, a in enumerate(labels):
            adj[i] = _bits([j for j, b in enumerate(labels) if cabin.adjacent(a, b)], W)
        self.adj = adj
        self.sids = cabin.subject_ids
        self.sindex = {s: i for i, s in enumerate(self.sids)}
        self.candidates = tuple(candidate_placements(cabin, s) for s in cabin.subjects)
        self.rules = tuple(rules)
        # unary rules restrict candidate lists (the index space stays the full list)
        allowed = [np.ones(len(c), dtype=bool) for c in self.candidates]
        for r in self.rules:
            if r.kind == "fixed":
                for s, pts in r.placements:
                    j = self.sindex[s]
                    spec = cabin.subjects[j]
                    allowed[j] &= np.array(
                        [(c == pts) if spec.oriented else (set(c) == set(pts)) for c in self.candidates[j]],
                        dtype=bool,
                    )
            elif r.kind == "forbidden":
                for s in r.subjects:
                    j = self.sindex[s]
                    allowed[j] &= np.array([not (set(c) & set(r.points)) for c in self.candidates[j]], dtype=bool)
        self.allowed = [np.flatnonzero(a) for a in allowed]
        self.domains = []
        for j, spec in enumerate(cabin.subjects):
            cands = self.candidates[j]
            k = spec.mount.n_points
            pts = np.array([[self.pindex[p] for p in c] for c in cands], dtype=np.intp).reshape(len(cands), k)
            mask = np.zeros((len(cands), W), dtype=np.uint64)
            nbr = np.zeros((len(cands), W), dtype=np.uint64)
            parts = {e: np.zeros((len(cands), W), dtype=np.uint64) for e in spec.ends}
            for d in range(len(cands)):
                for q, pi in enumerate(pts[d]):
                    mask[d] |= _bits([pi], W)
                    nbr[d] |= adj[pi]
                    if spec.ends:
                        parts[spec.ends[q]][d] |= _bits([pi], W)
            self.domains.append(_Domain(pts=pts, mask=mask, nbr=nbr, parts=parts))
        self.excl = []
        for r in self.rules:
            if r.kind == "exclusive":
                idx = range(P) if r.all_points else [self.pindex[p] for p in r.points]
                self.excl.append(_bits(list(idx), W))
        # pairwise adjacency checks: (subject, target, part)
        self.adjacent = [
            (self.sindex[s], self.sindex[r.target], r.part)
            for r in self.rules
            if r.kind == "adjacent"
            for s in r.subjects
        ]
        self.mutual = [tuple(self.sindex[s] for s in r.subjects) for r in self.rules if r.kind == "mutually_adjacent"]
        self.order_pairs = [
            (self.sindex[g[a]], self.sindex[g[b]])
            for g in cabin.interchangeable
            for a in range(len(g))
            for b in range(a + 1, len(g))
        ]

    def part_mask(self, j: int, part: str | None) -> np.ndarray:
        d = self.domains[j]
        return d.mask if part is None else d.parts[part]

    def join_order(self) -> list[int]:
        """Most-constrained first, then the subject most connected to those placed."""
        n = len(self.sids)
        links = np.zeros((n, n), dtype=int)
        for a, t, _ in self.adjacent:
            links[a, t] += 1
            links[t, a] += 1
        for g in self.mutual:
            for a in g:
                for b in g:
                    if a != b:
                        links[a, b] += 1
        order: list[int] = []
        left = set(range(n))
        while left:
            placed = order
            best = min(
                left,
                key=lambda j: (
                    -(links[j, placed].sum() if placed else 0),
                    len(self.allowed[j]),
                    j,
                ),
            )
            if not placed:
                best = min(left, key=lambda j: (len(self.allowed[j]), -links[j].sum(), j))
            order.append(best)
            left.remove(best)
        return order


def _any(x: np.ndarray) -> np.ndarray:
    return (x != 0).any(axis=-1)


def _join(comp: _Compiled, max_cells: int, first_only: bool) -> np.ndarray:
    """Feasible choice rows [n x n_subjects] (cabin subject order)."""
    order = comp.join_order()
    n = len(order)
    pos = {j: k for k, j in enumerate(order)}
    results: list[np.ndarray] = []

    def step(choice: np.ndarray, occ: list[np.ndarray], k: int) -> bool:
        if choice.shape[0] == 0:
            return False
        if k == n:
            results.append(choice)
            return first_only
        j = order[k]
        dom = comp.domains[j]
        cand = comp.allowed[j]
        D = cand.size
        if D == 0:
            return False
        rows_per_chunk = max(1, max_cells // D)
        for start in range(0, choice.shape[0], rows_per_chunk):
            ch = choice[start : start + rows_per_chunk]
            oc = [o[start : start + rows_per_chunk] for o in occ]
            N = ch.shape[0]
            ok = np.ones((N, D), dtype=bool)
            new_mask = dom.mask[cand]  # (D, W)
            for o, e in zip(oc, comp.excl):
                ok &= ~_any(o[:, None, :] & (new_mask & e)[None, :, :])
            for a, t, part in comp.adjacent:
                if a == j and pos.get(t, n) < k:
                    tgt = comp.part_mask(t, part)[ch[:, pos[t]]]  # (N, W)
                    ok &= _any(dom.nbr[cand][None, :, :] & tgt[:, None, :])
                elif t == j and pos.get(a, n) < k:
                    nb = comp.domains[a].nbr[ch[:, pos[a]]]
                    ok &= _any(nb[:, None, :] & comp.part_mask(j, part)[cand][None, :, :])
            for a, b in comp.order_pairs:
                if b == j and pos[a] < k:
                    ok &= ch[:, pos[a]][:, None] <= cand[None, :]
                elif a == j and pos[b] < k:
                    ok &= cand[None, :] <= ch[:, pos[b]][:, None]
            r, c = np.nonzero(ok)
            if r.size == 0:
                continue
            new_choice = np.concatenate([ch[r], cand[c][:, None]], axis=1)
            new_occ = [o[r] | (new_mask[c] & e) for o, e in zip(oc, comp.excl)]
            for g in comp.mutual:
                if j in g and all(pos[m] <= k for m in g):
                    keep = _connected(comp, g, new_choice, [pos[m] for m in g])
                    new_choice = new_choice[keep]
                    new_occ = [o[keep] for o in new_occ]
            if step(new_choice, new_occ, k + 1):
                return True
        return False

    W = comp.n_words
    step(np.zeros((1, 0), dtype=np.intp), [np.zeros((1, W), dtype=np.uint64) for _ in comp.excl], 0)
    if not results:
        return np.zeros((0, n), dtype=np.intp)
    joined = np.concatenate(results, axis=0)
    inv = [pos[j] for j in range(n)]
    return joined[:, inv]


def _connected(comp: _Compiled, members: tuple[int, ...], choice: np.ndarray, cols: list[int]) -> np.ndarray:
    """Rows whose members' adjacency graph is connected."""
    g = len(members)
    N = choice.shape[0]
    A = np.zeros((N, g, g), dtype=bool)
    for a in range(g):
        nb = comp.domains[members[a]].nbr[choice[:, cols[a]]]
        for b in range(g):
            if a != b:
                A[:, a, b] = _any(nb & comp.domains[members[b]].mask[choice[:, cols[b]]])
    A = A | A.transpose(0, 2, 1)
    reach = np.zeros((N, g), dtype=bool)
    reach[:, 0] = True
    for _ in range(g - 1):
        reach = reach | (reach[:, :, None] & A).any(axis=1)
    return reach.all(axis=1)


def _sort_rows(cabin: Cabin, choice: np.ndarray) -> np.ndarray:
    """Deterministic numbering: by the placements of ``layout_sort`` subjects
    (default: two-point subjects first, then seats, in file order)."""
    sids = cabin.subject_ids
    if cabin.layout_sort:
        keys = list(cabin.layout_sort) + [s for s in sids if s not in cabin.layout_sort]
    else:
        keys = sorted(sids, key=lambda s: (-cabin.subject(s).mount.n_points, sids.index(s)))
    cols = [sids.index(s) for s in keys]
    if choice.shape[0] == 0:
        return choice
    order = np.lexsort(tuple(choice[:, c] for c in reversed(cols)))
    return choice[order]


DEFAULT_MAX_CELLS = 4_000_000


def count_layouts(cabin: Cabin, rules: Sequence[Rule] | None = None, *, any_only: bool = False,
                  max_cells: int = DEFAULT_MAX_CELLS) -> int:
    """Number of feasible layouts under ``rules`` (default: the cabin's);
    ``any_only`` stops at the first feasible one (returns 0 or >= 1)."""
    comp = _Compiled(cabin, cabin.rules if rules is None else rules)
    return int(_join(comp, max_cells, any_only).shape[0])


def enumerate_layouts(cabin: Cabin, *, max_cells: int = DEFAULT_MAX_CELLS) -> LayoutSet:
    """Every feasible layout, numbered deterministically (:func:`_sort_rows`).

    Raises :class:`InfeasibleRulesError` naming the first rule (in file order)
    after which no layout is left, or the subject whose mounting pattern has no
    candidate on this cabin.
    """
    for j, spec in enumerate(cabin.subjects):
        if not candidate_placements(cabin, spec):
            raise InfeasibleRulesError(
                f"{cabin.source}: subject {spec.subject_id!r}: no pair of points fits mount "
                f"{spec.mount.pattern!r} (span {spec.mount.span}) on this cabin"
            )
    comp = _Compiled(cabin, cabin.rules)
    choice = _join(comp, max_cells, False)
    if choice.shape[0] == 0:
        raise _diagnose(cabin, max_cells)
    return LayoutSet(cabin=cabin, candidates=comp.candidates, choice=_sort_rows(cabin, choice))


def _diagnose(cabin: Cabin, max_cells: int) -> InfeasibleRulesError:
    n_sub = len(cabin.subjects)
    if count_layouts(cabin, [], any_only=True, max_cells=max_cells) == 0:
        return InfeasibleRulesError(f"{cabin.source}: the {n_sub} subjects cannot be mounted at all")
    for i, r in enumerate(cabin.rules):
        if count_layouts(cabin, cabin.rules[: i + 1], any_only=True, max_cells=max_cells) == 0:
            before = ", ".join(repr(x.rule_id) for x in cabin.rules[:i]) or "none"
            alone = count_layouts(cabin, [r], any_only=True, max_cells=max_cells) > 0
            why = (
                "together with the rules before it" if alone else "even on its own"
            )
            return InfeasibleRulesError(
                f"{cabin.source}: no feasible layout: {r.describe()} empties the set of layouts "
                f"{why} (rules before it: {before})"
                + (f" -- {r.text}" if r.text else ""),
                rule=r,
            )
    return InfeasibleRulesError(f"{cabin.source}: no feasible layout")
