"""Harmonic evaluation of every layout: coupled floor motion -> rating points -> a_w.

Fast path (paper Eq. 6 restricted to the occupied DOFs). For a plant (vehicle
plus its always-attached elements, e.g. strut absorbers) the compliance at the
cabin attachment DOFs ``K(jw)`` [n_att x n_att] (m/N) and the floor
displacement with no cabin subject ``u0(jw)`` [n_att x n_case] are computed
once per excitation harmonic. A layout occupies DOFs ``S`` with block-diagonal
subject impedance ``Z_S`` (N/m, force the floor applies to the subjects), so

    (I + K_SS Z_S) u_S = u0_S,      a_S = -w^2 u_S,

one small complex solve per layout and harmonic, batched over all layouts
with ``numpy.linalg.solve``. Each subject's rating-point accelerations are its
transmissibility times its floor accelerations; ISO weighting and posture
factor are folded into the tabulated transmissibility, and
``a_w = sqrt(sum_n |W k T a|^2 / 2)`` over the harmonics (docs/layouts.md).

Everything the fast path needs is plain numpy in :class:`PlantCompliance` and
:class:`SubjectTable` (cheap to pickle for process pools and Dask).
:func:`closed_loop_aw` is the independent reference: the closed-loop state
space of :func:`hems_vibration.coupling.couple` and its frequency response.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.iso2631 import harmonic_aw
from hems_vibration.layouts.cabin import Cabin, SubjectSpec
from hems_vibration.layouts.enumerate import Layout, LayoutSet
from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import FeedbackElement, impedance, transmissibility
from hems_vibration.weighting import frequency_response

__all__ = [
    "Excitation",
    "Plant",
    "PlantCompliance",
    "SubjectTable",
    "RatingColumn",
    "ElementBuilder",
    "plant_compliance",
    "attached_floor_acc",
    "subject_tables",
    "rating_columns",
    "evaluate_choice",
    "layout_elements",
    "closed_loop_aw",
    "closed_loop_floor_acc",
    "closed_loop_model",
]

#: builds the feedback element of a subject placed on some points
ElementBuilder = Callable[[Cabin, SubjectSpec, tuple[str, ...]], FeedbackElement]


@dataclass(frozen=True, eq=False)
class Excitation:
    """Harmonic loads of one flight condition.

    ``freqs_hz`` [n_h] distinct harmonic frequencies; ``inputs``: vehicle input
    names (``hub.fx`` ...); ``amplitudes`` [n_case x n_h x n_in] complex peak
    amplitudes (N, N m). Case 0 is the nominal load (phases as configured);
    further cases are e.g. sampled phases (:func:`with_sampled_phases`).
    """

    condition_id: str
    freqs_hz: np.ndarray
    inputs: tuple[str, ...]
    amplitudes: np.ndarray

    def __post_init__(self) -> None:
        f = np.atleast_1d(np.asarray(self.freqs_hz, dtype=float))
        a = np.asarray(self.amplitudes, dtype=complex)
        if a.ndim == 2:
            a = a[None]
        if f.ndim != 1 or a.ndim != 3 or a.shape[1:] != (f.size, len(self.inputs)):
            raise InputError(
                f"excitation {self.condition_id!r}: amplitudes {a.shape} do not match "
                f"{f.size} harmonics x {len(self.inputs)} inputs"
            )
        if np.unique(f).size != f.size or np.any(f <= 0) or not np.all(np.isfinite(f)):
            raise InputError(f"excitation {self.condition_id!r}: harmonics {f} must be distinct, finite, > 0 Hz")
        if not np.all(np.isfinite(a)):
            raise InputError(f"excitation {self.condition_id!r}: non-finite load amplitude")
        object.__setattr__(self, "freqs_hz", f)
        object.__setattr__(self, "amplitudes", a)
        object.__setattr__(self, "inputs", tuple(self.inputs))

    @property
    def n_cases(self) -> int:
        return int(self.amplitudes.shape[0])

    def nominal(self) -> Excitation:
        return Excitation(self.condition_id, self.freqs_hz, self.inputs, self.amplitudes[:1])

    def with_sampled_phases(self, n_samples: int, seed: int, reference: str | None = None) -> Excitation:
        """Append ``n_samples`` cases whose load phases are drawn uniformly in
        [0, 2 pi), independently per input and harmonic; the ``reference``
        input (default: the largest nominal load) keeps its phase, since only
        phases relative to it matter (the paper set them all to zero because
        they were unknown)."""
        nom = self.amplitudes[0]
        ref = (
            int(np.argmax(np.abs(nom).sum(axis=0)))
            if reference is None
            else self.inputs.index(reference)
        )
        rng = np.random.default_rng(seed)
        phase = rng.uniform(0.0, 2.0 * np.pi, size=(n_samples,) + nom.shape)
        phase[:, :, ref] = 0.0
        cases = np.abs(nom)[None] * np.exp(1j * (np.angle(nom[:, ref])[None, :, None] + phase))
        cases[:, :, ref] = nom[:, ref]
        return Excitation(self.condition_id, self.freqs_hz, self.inputs,
                          np.concatenate([self.amplitudes, cases], axis=0))


@dataclass(frozen=True, eq=False)
class Plant:
    """A vehicle model plus feedback elements that are always attached
    (the modified plant: one tuned absorber per gearbox strut). The vehicle
    model itself is never edited."""

    plant_id: str
    vehicle: StateSpace
    elements: tuple[FeedbackElement, ...] = ()
    label: str = ""


@dataclass(frozen=True, eq=False)
class PlantCompliance:
    """Plant response at the attachment DOFs for one excitation (numpy only).

    ``K`` [n_h x n_att x n_att] complex compliance (m/N) with the plant's own
    elements coupled; ``u0`` [n_h x n_att x n_case] floor displacement (m) with
    no cabin subject; ``omega`` [n_h] rad/s.
    """

    plant_id: str
    condition_id: str
    dofs: tuple[str, ...]
    freqs_hz: np.ndarray
    K: np.ndarray
    u0: np.ndarray

    @property
    def omega(self) -> np.ndarray:
        return 2.0 * np.pi * self.freqs_hz

    @property
    def n_cases(self) -> int:
        return int(self.u0.shape[2])

    def free_floor_acc(self) -> np.ndarray:
        """Floor acceleration with no cabin subject [n_h x n_att x n_case] (m/s^2)."""
        return -(self.omega**2)[:, None, None] * self.u0


@dataclass(frozen=True, eq=False)
class RatingColumn:
    """One rated output: subject, rating output name, weighting, posture factor."""

    subject_id: str
    role: str
    output: str
    weighting: str
    k: float
    label: str = ""


@dataclass(frozen=True, eq=False)
class SubjectTable:
    """One subject at every candidate placement, at the excitation harmonics.

    ``dof_index`` [n_cand x d] into the attachment DOFs; ``Z`` [n_h x n_cand x d x d]
    impedance (N/m); ``T`` [n_h x n_cand x n_r x d] transmissibility from floor
    to rating-point acceleration with weighting and posture factor applied.
    Candidates no layout uses are zero. ``primary``: rating row used in the VI.
    """

    subject_id: str
    role: str
    dof_index: np.ndarray
    Z: np.ndarray
    T: np.ndarray
    columns: tuple[RatingColumn, ...]
    primary: int

    @property
    def n_dofs(self) -> int:
        return int(self.dof_index.shape[1])


# ---------------------------------------------------------------------------- plant side
def _element_impedance_blocks(
    elements: Sequence[FeedbackElement], dofs: Sequence[str], freqs_hz: np.ndarray,
    impedances: Sequence[np.ndarray] | None = None,
) -> np.ndarray:
    """Sum of element impedances (computed, or given per element) scattered to ``dofs``: [n_h x n x n]."""
    pos = {d: i for i, d in enumerate(dofs)}
    Z = np.zeros((freqs_hz.size, len(dofs), len(dofs)), dtype=complex)
    for i, e in enumerate(elements):
        idx = [pos[d] for d in e.dofs]
        Ze = impedance(e, freqs_hz, method="dense") if impedances is None else impedances[i]
        Z[:, np.array(idx)[:, None], np.array(idx)[None, :]] += Ze
    return Z


def _check_vehicle_ports(vehicle: StateSpace, dofs: Sequence[str], what: str) -> None:
    for d in dofs:
        for name, have in ((f"{d}:disp", vehicle.has_output), (f"{d}:force", vehicle.has_input)):
            if not have(name):
                raise InputError(
                    f"vehicle model {vehicle.name!r} has no {'output' if have == vehicle.has_output else 'input'} "
                    f"{name!r} needed by {what}"
                )


def plant_compliance(plant: Plant, dofs: Sequence[str], excitation: Excitation) -> PlantCompliance:
    """Compliance and free floor motion at ``dofs`` with the plant's elements coupled.

    With ``E`` = union of attachment and plant-element DOFs, vehicle
    compliance ``H_EE`` and load response ``H_Eh``: ``(I + H_EE Z_E) [K | u0] =
    [H_EE | H_Eh F]``; rows/columns of the attachment DOFs are kept.
    """
    vehicle = plant.vehicle
    dofs = tuple(dofs)
    f = excitation.freqs_hz
    extra = [d for e in plant.elements for d in e.dofs if d not in dofs]
    E = dofs + tuple(dict.fromkeys(extra))
    _check_vehicle_ports(vehicle, dofs, "the cabin attachment points")
    for e in plant.elements:
        _check_vehicle_ports(vehicle, e.dofs, f"element {e.element_id!r}")
    for name in excitation.inputs:
        if not vehicle.has_input(name):
            raise InputError(f"vehicle model {vehicle.name!r} has no load input {name!r}")
    # full response of the (cached) vehicle model, then the rows/columns needed:
    # a selected sub-model would redo the eigendecomposition
    rows = vehicle.output_index([f"{d}:disp" for d in E])
    cols = vehicle.input_index([f"{d}:force" for d in E] + list(excitation.inputs))
    H = vehicle.freqresp(f)[:, rows[:, None], cols[None, :]]
    nE = len(E)
    H_EE, H_Eh = H[:, :, :nE], H[:, :, nE:]
    # u0 for every load case: [n_h x nE x n_case]
    u0 = np.einsum("hij,chj->hic", H_Eh, excitation.amplitudes)
    if plant.elements:
        Z = _element_impedance_blocks(plant.elements, E, f)
        M = np.eye(nE)[None] + H_EE @ Z
        sol = np.linalg.solve(M, np.concatenate([H_EE, u0], axis=2))
        H_EE, u0 = sol[:, :, :nE], sol[:, :, nE:]
    n = len(dofs)
    return PlantCompliance(
        plant_id=plant.plant_id,
        condition_id=excitation.condition_id,
        dofs=dofs,
        freqs_hz=f.copy(),
        K=np.ascontiguousarray(H_EE[:, :n, :n]),
        u0=np.ascontiguousarray(u0[:, :n, :]),
    )


def attached_floor_acc(comp: PlantCompliance, elements: Sequence[FeedbackElement],
                       impedances: Sequence[np.ndarray] | None = None) -> np.ndarray:
    """Floor acceleration at ``comp.dofs`` [n_h x n_att x n_case] (m/s^2) with
    ``elements`` attached (their DOFs among ``comp.dofs``): ``(I + K Z) u = u0``,
    ``a = -w^2 u`` -- the fast path's solve for one layout given as elements.
    ``impedances``: the elements' [n_h x d x d] impedances at ``comp.freqs_hz``
    when the caller already has them (default: computed, ``method="dense"``)."""
    Z = _element_impedance_blocks(elements, comp.dofs, comp.freqs_hz, impedances)
    u = np.linalg.solve(np.eye(len(comp.dofs))[None] + comp.K @ Z, comp.u0)
    return -(comp.omega**2)[:, None, None] * u


# ---------------------------------------------------------------------------- subject side
def rating_columns(spec: SubjectSpec, element: FeedbackElement) -> tuple[tuple[RatingColumn, ...], int]:
    """The element's rating points as columns, and the index used in the VI."""
    if element.rating is None or not element.rating_spec:
        raise InputError(f"subject {spec.subject_id!r} ({spec.model}): the model has no rating point")
    cols = tuple(
        RatingColumn(spec.subject_id, spec.role, r.output, r.weighting, float(r.k), r.label)
        for r in element.rating_spec
    )
    names = [c.output for c in cols]
    if spec.rating is None:
        primary = 0
    elif spec.rating in names:
        primary = names.index(spec.rating)
    else:
        raise InputError(
            f"{spec.subject_id!r}: rating {spec.rating!r} is not one of the model's rating outputs {names}"
        )
    return cols, primary


def subject_tables(
    layouts: LayoutSet,
    freqs_hz: np.ndarray,
    builder: ElementBuilder,
    used_only: bool = True,
) -> tuple[SubjectTable, ...]:
    """Impedance and weighted transmissibility of each subject at each candidate
    placement used by ``layouts`` (others are left zero when ``used_only``)."""
    cabin = layouts.cabin
    f = np.asarray(freqs_hz, dtype=float)
    dof_pos = {cabin.dof(p): i for i, p in enumerate(cabin.labels)}
    out = []
    memo: dict = {}
    for s, spec in enumerate(cabin.subjects):
        cands = layouts.candidates[s]
        d = spec.mount.n_points
        used = np.unique(layouts.choice[:, s]) if used_only else np.arange(len(cands))
        dof_index = np.array([[dof_pos[cabin.dof(p)] for p in c] for c in cands], dtype=np.intp).reshape(-1, d)
        Z = np.zeros((f.size, len(cands), d, d), dtype=complex)
        T = None
        cols: tuple[RatingColumn, ...] = ()
        primary = 0
        for c in used:
            el = builder(cabin, spec, cands[int(c)])
            key = (spec.model, spec.role, spec.rating, cands[int(c)])
            if el.n_dofs != d or el.dofs != tuple(cabin.dof(p) for p in cands[int(c)]):
                raise InputError(
                    f"subject {spec.subject_id!r}: element DOFs {el.dofs} do not match its placement "
                    f"{cands[int(c)]}"
                )
            c_cols, c_primary = rating_columns(spec, el)
            if T is None:
                cols, primary = c_cols, c_primary
                T = np.zeros((f.size, len(cands), len(cols), d), dtype=complex)
            elif [x.output for x in c_cols] != [x.output for x in cols]:
                raise InputError(f"subject {spec.subject_id!r}: rating outputs change with placement")
            if key not in memo:  # identical subjects (pilots, crew) on the same points: computed once
                tr = transmissibility(el, f, method="dense")  # [n_h x n_r_all x d]
                rows = [el.rating.outputs.index(x.output) for x in cols]  # type: ignore[union-attr]
                wk = np.stack([frequency_response(x.weighting, f) * x.k for x in cols], axis=1)  # [n_h x n_r]
                memo[key] = (impedance(el, f, method="dense"), tr[:, rows, :] * wk[:, :, None])
            Z[:, c], T[:, c] = memo[key]
        assert T is not None
        out.append(SubjectTable(spec.subject_id, spec.role, dof_index, Z, T, cols, primary))
    return tuple(out)


# ---------------------------------------------------------------------------- fast path
#: layouts per batched solve: small enough that the batch stays in cache
BLOCK_LAYOUTS = 2048


def evaluate_choice(
    comp: PlantCompliance, tables: Sequence[SubjectTable], choice: np.ndarray,
    block: int = BLOCK_LAYOUTS,
) -> np.ndarray:
    """a_w of every rating column for a batch of layouts (processed in blocks
    of ``block`` layouts; the blocks are fixed by position, so a given batch
    always gives the same numbers).

    ``choice`` [L x n_subjects] candidate indices; returns [n_case x L x n_cols]
    (m/s^2), columns in subject order (each subject's ``columns``).
    """
    choice = np.asarray(choice, dtype=np.intp)
    if choice.ndim != 2 or choice.shape[1] != len(tables):
        raise InputError(f"choice has shape {choice.shape}; expected [layouts x {len(tables)} subjects]")
    # the split into outer/inner subjects is chosen once, on the first block
    outer = _split_outer(tables, choice[:block], len(comp.dofs)) if choice.shape[0] > 1 else []
    return np.concatenate(
        [_evaluate_block(comp, tables, choice[i : i + block], outer) for i in range(0, max(choice.shape[0], 1), block)],
        axis=1,
    )


def _compress(key: np.ndarray, col: np.ndarray) -> np.ndarray:
    """Group index of (key, col) pairs, 0..G-1 (keys stay small: no overflow)."""
    _, inv = np.unique(key * (int(col.max()) + 1) + col, return_inverse=True)
    return inv.reshape(-1)


def _split_outer(tables: Sequence[SubjectTable], choice: np.ndarray, na: int) -> list[int]:
    """Subjects to condense per group of identical outer placements (see
    :func:`_evaluate_block`), by greedy forward selection on a cost model in
    microseconds fitted to numpy on one core: a group condensation costs
    ``~5e-4 na^2 nP``, a layout's batched LU ``~0.2 + 0.014 nR^2`` plus the
    outer back-substitution. Only speed depends on the choice, never numbers
    beyond round-off.
    """
    L = choice.shape[0]
    n_all = sum(t.n_dofs for t in tables)

    def cost(G: int, nP: int) -> float:
        nR = n_all - nP
        return (G * 5e-4 * na * na * nP if nP else 0.0) + L * ((0.2 if nR else 0.0) + 0.014 * nR * nR + 0.001 * nP * nR)

    chosen: list[int] = []
    key = np.zeros(L, dtype=np.int64)
    nP = 0
    best, best_cost = [], cost(1, 0)
    left = list(range(len(tables)))
    while left:
        trials = []
        for s in left:
            k = _compress(key, choice[:, s])
            trials.append((cost(int(k.max()) + 1, nP + tables[s].n_dofs), s, k))
        c, s, key = min(trials, key=lambda x: (x[0], x[1]))
        chosen.append(s)
        left.remove(s)
        nP += tables[s].n_dofs
        if c < best_cost:
            best, best_cost = list(chosen), c
    return sorted(best)


def _block_diag(blocks: Sequence[np.ndarray], n: int) -> np.ndarray:
    """Stack of block-diagonal matrices from [G x d_i x d_i] blocks: [G x n x n]."""
    G = blocks[0].shape[0] if blocks else 0
    out = np.zeros((G, n, n), dtype=complex)
    o = 0
    for b in blocks:
        d = b.shape[1]
        out[:, o : o + d, o : o + d] = b
        o += d
    return out


def _evaluate_block(
    comp: PlantCompliance, tables: Sequence[SubjectTable], choice: np.ndarray, outer: Sequence[int]
) -> np.ndarray:
    """a_w of every rating column for a batch of layouts.

    ``choice`` [L x n_subjects] candidate indices; returns [n_case x L x n_cols]
    (m/s^2), columns in subject order (each subject's ``columns``).

    Two-level elimination, exact: the subjects are split into *outer* ones
    (few distinct placements in the batch: the fixed pilots, the stretchers
    and equipment of a sorted layout list) and *inner* ones. For each distinct
    placement g of the outer subjects the plant is condensed once with them
    attached: ``K_g = K - K_:P Z_P (I + K_PP Z_P)^-1 K_P:`` (same for ``u0``).
    Each layout then solves only its inner DOFs, ``(I + K_g,RR Z_R) u_R =
    u0_g,R``, and the outer subjects' floor motion follows as ``u_P = u0_g,P -
    K_g,PR Z_R u_R``.
    """
    L, n_sub = choice.shape
    n_case = comp.n_cases
    ncols = sum(len(t.columns) for t in tables)
    col0 = np.cumsum([0] + [len(t.columns) for t in tables])
    if L == 0:
        return np.zeros((n_case, 0, ncols))
    na = len(comp.dofs)
    outer = list(outer) if L > 1 else []
    inner = [s for s in range(n_sub) if s not in outer]
    # inner subjects: single-DOF ones first so their impedance scaling is one slice
    inner = [s for s in inner if tables[s].n_dofs == 1] + [s for s in inner if tables[s].n_dofs > 1]
    n_single = sum(1 for s in inner if tables[s].n_dofs == 1)
    offR = dict(zip(inner, np.cumsum([0] + [tables[s].n_dofs for s in inner])[:-1].tolist()))
    offP = dict(zip(outer, np.cumsum([0] + [tables[s].n_dofs for s in outer])[:-1].tolist()))
    nR = sum(tables[s].n_dofs for s in inner)
    nP = sum(tables[s].n_dofs for s in outer)
    if outer:
        gi = np.zeros(L, dtype=np.int64)
        for s in outer:
            gi = _compress(gi, choice[:, s])
        first = np.zeros(int(gi.max()) + 1, dtype=np.intp)
        first[gi[::-1]] = np.arange(L - 1, -1, -1)  # first layout of each group
        gchoice = choice[first][:, outer]
        idxP = np.concatenate([tables[s].dof_index[gchoice[:, j]] for j, s in enumerate(outer)], axis=1)
    else:
        gchoice, gi = np.zeros((1, 0), dtype=np.intp), np.zeros(L, dtype=np.intp)
        idxP = np.zeros((1, 0), dtype=np.intp)
    G = gchoice.shape[0]
    idxR = (np.concatenate([tables[s].dof_index[choice[:, s]] for s in inner], axis=1)
            if inner else np.zeros((L, 0), dtype=np.intp))  # [L x nR]
    gbase = gi * (na * na)
    flatRR = gbase[:, None, None] + idxR[:, :, None] * na + idxR[:, None, :]
    rowsR = gi[:, None] * na + idxR  # rows of u0_g stacked [G*na x n_case]
    if nP:
        idxP_l = idxP[gi]  # [L x nP]
        flatPR = gbase[:, None, None] + idxP_l[:, :, None] * na + idxR[:, None, :]
        rowsP = gi[:, None] * na + idxP_l
    diag = np.arange(nR)
    power = np.zeros((L, ncols, n_case))
    for h in range(comp.freqs_hz.size):
        K, u0 = comp.K[h], comp.u0[h]
        if nP:
            ZP = _block_diag([tables[s].Z[h, gchoice[:, j]] for j, s in enumerate(outer)], nP)  # [G x nP x nP]
            A = np.take(K.ravel(), idxP[:, :, None] * na + idxP[:, None, :]) @ ZP
            A[:, np.arange(nP), np.arange(nP)] += 1.0
            X = np.linalg.solve(A, np.concatenate([K[idxP], u0[idxP]], axis=2))  # [G x nP x (na + nc)]
            KZ = K[:, idxP].transpose(1, 0, 2) @ ZP  # [G x na x nP]
            Kg = K[None] - KZ @ X[:, :, :na]
            u0g = u0[None] - KZ @ X[:, :, na:]
        else:
            Kg, u0g = K[None], u0[None]
        u0s = u0g.reshape(G * na, n_case)
        if nR:
            M = np.take(Kg.ravel(), flatRR)  # K_g,RR [L x nR x nR]
            if n_single:
                z = np.stack([tables[s].Z[h, choice[:, s], 0, 0] for s in inner[:n_single]], axis=1)
                M[:, :, :n_single] *= z[:, None, :]
            for s in inner[n_single:]:
                o, d = offR[s], tables[s].n_dofs
                M[:, :, o : o + d] = M[:, :, o : o + d] @ tables[s].Z[h, choice[:, s]]
            M[:, diag, diag] += 1.0
            uR = np.linalg.solve(M, u0s[rowsR])  # [L x nR x n_case]
        else:
            uR = np.zeros((L, 0, n_case), dtype=complex)
        if nP:
            uP = u0s[rowsP]  # [L x nP x n_case]
            if nR:
                f = uR.copy()  # force on the inner subjects, Z_R u_R
                if n_single:
                    f[:, :n_single, :] *= z[:, :, None]
                for s in inner[n_single:]:
                    o, d = offR[s], tables[s].n_dofs
                    f[:, o : o + d, :] = tables[s].Z[h, choice[:, s]] @ uR[:, o : o + d, :]
                uP = uP - np.take(Kg.ravel(), flatPR) @ f
        w4 = 0.5 * comp.omega[h] ** 4
        for s, t in enumerate(tables):
            d, nr = t.n_dofs, len(t.columns)
            us = uR[:, offR[s] : offR[s] + d, :] if s in offR else uP[:, offP[s] : offP[s] + d, :]
            Ts = t.T[h, choice[:, s]]  # [L x n_r x d], on displacement (acceleration = -w^2 u)
            r = Ts * us if d == 1 else Ts @ us  # [L x n_r x n_case]
            power[:, col0[s] : col0[s] + nr, :] += w4 * (r.real**2 + r.imag**2)
    return np.sqrt(power).transpose(2, 0, 1)


# ---------------------------------------------------------------------------- reference
def layout_elements(cabin: Cabin, layout: Layout, builder: ElementBuilder) -> tuple[FeedbackElement, ...]:
    """Feedback elements of a layout's subjects, in cabin order."""
    return tuple(builder(cabin, cabin.subject(s), pts) for s, pts in layout.placements)


def closed_loop_model(plant: Plant, elements: Sequence[FeedbackElement], with_rating: bool = False) -> StateSpace:
    """Closed-loop state space of the plant (vehicle + its elements) with the
    layout's subjects (:func:`hems_vibration.coupling.couple`)."""
    from hems_vibration.coupling import couple

    return couple(plant.vehicle, tuple(plant.elements) + tuple(elements), with_rating=with_rating)


def closed_loop_floor_acc(
    plant: Plant, excitation: Excitation, elements: Sequence[FeedbackElement], dofs: Sequence[str]
) -> np.ndarray:
    """Floor acceleration at ``dofs`` [n_case x n_h x n_dofs] (m/s^2) from the
    closed-loop state space (vehicle + plant elements + subjects)."""
    cl = closed_loop_model(plant, elements)
    H = cl.select(outputs=[f"{d}:acc" for d in dofs], inputs=list(excitation.inputs)).freqresp(
        excitation.freqs_hz, method="dense")
    return np.einsum("hij,chj->chi", H, excitation.amplitudes)


def closed_loop_aw(
    plant: Plant, excitation: Excitation, cabin: Cabin, layout: Layout, builder: ElementBuilder
) -> np.ndarray:
    """Reference a_w [n_case x n_cols]: the floor accelerations of the
    closed-loop state space (:func:`hems_vibration.coupling.couple`, frequency
    response by ``freqresp(method="dense")``), each subject's transmissibility in
    series, and :func:`hems_vibration.iso2631.harmonic_aw`.

    The transmissibility is applied as a separate series block (as the subject
    nodes do) rather than as extra closed-loop states: the stretcher's rating
    model is stiff, and solving it inside the large closed-loop system loses
    ~1e-9 to round-off, more than the tolerance this reference is used for.
    """
    elements = layout_elements(cabin, layout, builder)
    dofs = tuple(dict.fromkeys(d for e in elements for d in e.dofs))
    acc = closed_loop_floor_acc(plant, excitation, elements, dofs)
    pos = {d: i for i, d in enumerate(dofs)}
    f = excitation.freqs_hz
    out = np.zeros((excitation.n_cases, 0))
    for spec, el in zip(cabin.subjects, elements):
        cols, _ = rating_columns(spec, el)
        T = transmissibility(el, f, method="dense")  # [n_h x n_r x d]
        r = np.einsum("hrd,chd->chr", T, acc[:, :, [pos[d] for d in el.dofs]])
        rows = [el.rating.outputs.index(c.output) for c in cols]  # type: ignore[union-attr]
        aw = np.array([[float(harmonic_aw(f, r[c, :, j], col.weighting, col.k)) for j, col in zip(rows, cols)]
                       for c in range(excitation.n_cases)])
        out = np.concatenate([out, aw], axis=1)
    return out
