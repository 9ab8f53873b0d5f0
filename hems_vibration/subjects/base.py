"""Feedback elements (subjects, absorbers, user elements) and their common builder.

A feedback element hangs on the vehicle at attachment DOFs ``dofs``. Its
``ks`` model maps floor displacement and velocity at those DOFs (inputs
``f"{dof}:disp"`` for all DOFs, then ``f"{dof}:vel"``) to the force the floor
applies *to the element* (outputs ``f"{dof}:force"``); the vehicle then sees
``f = f_v - f_s`` (docs/dynamics.md, coupling).

``rating`` is the rating-point transmissibility ``T(s)``: floor acceleration
(inputs ``f"{dof}:acc"``) -> rating-point acceleration. For base excitation the
acceleration->acceleration transfer equals the displacement->displacement one,
so ``T`` is realised from the displacement model and fed accelerations.

:func:`mechanical_element` turns a spring/damper/mass network (mass matrix on
internal DOFs, stiffness and damping on internal + attachment DOFs) into these
two state spaces. Massless internal DOFs (cushion surfaces) become exact
first-order states; no small masses are invented.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace

__all__ = [
    "RatingPoint",
    "FeedbackElement",
    "MechanicalMatrices",
    "mechanical_element",
    "add_link",
    "ks_input_names",
    "ks_output_names",
    "rating_input_names",
    "impedance",
    "transmissibility",
    "impedances",
    "transmissibilities",
]


@dataclass(frozen=True)
class RatingPoint:
    """One rating output of an element.

    ``output``: name of the rating StateSpace output (e.g. ``"seat.z:acc"``);
    ``weighting``: ISO 2631 weighting id (``"Wk"``, ``"Wj"``, ``"Wd"``, ``"band"``
    = 0.4-100 Hz band limits only); ``k``: posture multiplying factor;
    ``label``: human-readable description.
    """

    output: str
    weighting: str
    k: float
    label: str = ""


def ks_input_names(dofs: Sequence[str]) -> tuple[str, ...]:
    """Ks input names: all ``dof:disp`` then all ``dof:vel``."""
    return tuple(f"{d}:disp" for d in dofs) + tuple(f"{d}:vel" for d in dofs)


def ks_output_names(dofs: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{d}:force" for d in dofs)


def rating_input_names(dofs: Sequence[str]) -> tuple[str, ...]:
    return tuple(f"{d}:acc" for d in dofs)


@dataclass(frozen=True, eq=False)
class MechanicalMatrices:
    """Second-order matrices of a mechanical element (for checks and documentation).

    ``M`` [nq x nq] on internal DOFs ``q_names``; ``K``, ``C`` [(nq+nu) x (nq+nu)]
    on internal then attachment DOFs ``u_names``.
    """

    M: np.ndarray
    K: np.ndarray
    C: np.ndarray
    q_names: tuple[str, ...]
    u_names: tuple[str, ...]

    @property
    def massless(self) -> np.ndarray:
        """Boolean mask of internal DOFs that carry no mass."""
        return np.all(self.M == 0.0, axis=1)


@dataclass(frozen=True, eq=False)
class FeedbackElement:
    """A subject, an absorber or a user element attached at vehicle DOFs."""

    element_id: str
    role: str
    dofs: tuple[str, ...]
    ks: StateSpace
    rating: StateSpace | None
    rating_spec: tuple[RatingPoint, ...] = ()
    total_mass: float | None = None  # kg, for checks; None when unknown (user elements)
    matrices: MechanicalMatrices | None = field(default=None, repr=False)
    description: str = ""

    def __post_init__(self) -> None:
        eid = self.element_id
        if not isinstance(eid, str) or not eid or "/" in eid or ":" in eid:
            raise InputError(f"feedback element id {eid!r} must be a non-empty name without '/' or ':'")
        dofs = tuple(self.dofs)
        object.__setattr__(self, "dofs", dofs)
        object.__setattr__(self, "rating_spec", tuple(self.rating_spec))
        if len(set(dofs)) != len(dofs) or not dofs:
            raise InputError(f"element {eid!r}: attachment DOFs {dofs} must be non-empty and unique")
        for d in dofs:
            if ":" in d or d.count(".") != 1:
                raise InputError(f"element {eid!r}: DOF {d!r} must look like '<point>.<axis>'")
        if self.ks.inputs != ks_input_names(dofs):
            raise InputError(
                f"element {eid!r}: ks inputs {self.ks.inputs} must be {ks_input_names(dofs)}"
            )
        if self.ks.outputs != ks_output_names(dofs):
            raise InputError(
                f"element {eid!r}: ks outputs {self.ks.outputs} must be {ks_output_names(dofs)}"
            )
        if self.rating is not None:
            if self.rating.inputs != rating_input_names(dofs):
                raise InputError(
                    f"element {eid!r}: rating inputs {self.rating.inputs} must be "
                    f"{rating_input_names(dofs)}"
                )
            names = tuple(r.output for r in self.rating_spec)
            for n in names:
                if n not in self.rating.outputs:
                    raise InputError(f"element {eid!r}: rating_spec output {n!r} not in rating outputs")
        elif self.rating_spec:
            raise InputError(f"element {eid!r}: rating_spec given without a rating model")

    @property
    def n_dofs(self) -> int:
        return len(self.dofs)


def add_link(K: np.ndarray, coeffs: dict[int, float] | np.ndarray, k: float) -> None:
    """Add a spring (or damper) ``k`` acting on the relative displacement ``a . q``.

    ``coeffs`` maps DOF index -> coefficient (or is a full vector ``a``);
    ``K += k a a^T`` keeps the matrix symmetric by construction.
    """
    if isinstance(coeffs, dict):
        idx = np.fromiter(coeffs.keys(), dtype=np.intp)
        val = np.fromiter(coeffs.values(), dtype=float)
    else:
        a = np.asarray(coeffs, dtype=float)
        idx = np.flatnonzero(a)
        val = a[idx]
    K[np.ix_(idx, idx)] += k * np.outer(val, val)


def _check_symmetric(X: np.ndarray, label: str, eid: str) -> None:
    scale = max(1.0, float(np.abs(X).max(initial=0.0)))
    if not np.allclose(X, X.T, rtol=0.0, atol=1e-12 * scale):
        raise InputError(f"element {eid!r}: {label} matrix is not symmetric")


def mechanical_element(
    element_id: str,
    role: str,
    dofs: Sequence[str],
    M: np.ndarray,
    K: np.ndarray,
    C: np.ndarray,
    q_names: Sequence[str],
    rating_rows: np.ndarray | None = None,
    rating_spec: Sequence[RatingPoint] = (),
    description: str = "",
) -> FeedbackElement:
    """Build a feedback element from a linear mass-spring-damper network.

    ``M`` [nq x nq]: mass on internal DOFs (rows of zeros = massless DOFs);
    ``K``, ``C`` [(nq+nu) x (nq+nu)]: stiffness and damping over internal DOFs
    followed by the ``nu = len(dofs)`` attachment DOFs (floor side);
    ``rating_rows`` [n_rating x nq]: rating-point displacements as linear
    combinations of internal DOFs, named by ``rating_spec``.

    State ``x = [q_m, v_m, q_o]``: massive positions and velocities and one
    first-order state per massless DOF, whose rate follows exactly from the
    force balance ``C_oo q_o' = -(K_o. q + C_om v_m + C_ou u')`` (needs
    ``C_oo`` non-singular: every massless node must touch a damper).
    """
    dofs = tuple(dofs)
    q_names = tuple(q_names)
    nq, nu = len(q_names), len(dofs)
    M = np.asarray(M, dtype=float)
    K = np.asarray(K, dtype=float)
    C = np.asarray(C, dtype=float)
    if M.shape != (nq, nq) or K.shape != (nq + nu,) * 2 or C.shape != (nq + nu,) * 2:
        raise InputError(f"element {element_id!r}: matrix shapes do not match {nq} internal + {nu} DOFs")
    for X, lab in ((M, "mass"), (K, "stiffness"), (C, "damping")):
        _check_symmetric(X, lab, element_id)
    massless = np.all(M == 0.0, axis=1)
    im = np.flatnonzero(~massless)
    io = np.flatnonzero(massless)
    iu = nq + np.arange(nu)
    Mmm = M[np.ix_(im, im)]
    if im.size:
        try:
            np.linalg.cholesky(Mmm)
        except np.linalg.LinAlgError:
            raise InputError(
                f"element {element_id!r}: mass matrix is not positive definite on its massive DOFs"
            ) from None
    if np.linalg.eigvalsh(M).min(initial=0.0) < -1e-12 * max(1.0, np.abs(M).max(initial=0.0)):
        raise InputError(f"element {element_id!r}: mass matrix is not positive semi-definite")

    def blk(X: np.ndarray, r: np.ndarray, c: np.ndarray) -> np.ndarray:
        return X[np.ix_(r, c)]

    nm, no = im.size, io.size
    n = 2 * nm + no
    # rows of x = [q_m (nm), v_m (nm), q_o (no)]
    Coo = blk(C, io, io)
    if no:
        cond = np.linalg.cond(Coo)
        if not np.isfinite(cond) or cond > 1e12:
            bad = [q_names[i] for i in io]
            raise InputError(
                f"element {element_id!r}: massless DOFs {bad} need a damper each "
                "(their damping matrix is singular, so they would be algebraic, not first-order)"
            )
        Coo_inv = np.linalg.inv(Coo)
        # q_o' = Ex x + Eu0 u + Eu1 u'
        Ex = -Coo_inv @ np.hstack([blk(K, io, im), blk(C, io, im), blk(K, io, io)])
        Eu0 = -Coo_inv @ blk(K, io, iu)
        Eu1 = -Coo_inv @ blk(C, io, iu)
    else:
        Ex = np.zeros((0, n))
        Eu0 = np.zeros((0, nu))
        Eu1 = np.zeros((0, nu))

    A = np.zeros((n, n))
    B0 = np.zeros((n, nu))
    B1 = np.zeros((n, nu))
    if nm:
        A[:nm, nm : 2 * nm] = np.eye(nm)
        Minv = np.linalg.inv(Mmm)
        F_x = np.hstack([blk(K, im, im), blk(C, im, im), blk(K, im, io)])
        Cmo = blk(C, im, io)
        A[nm : 2 * nm, :] = -Minv @ (F_x + Cmo @ Ex)
        B0[nm : 2 * nm, :] = -Minv @ (blk(K, im, iu) + Cmo @ Eu0)
        B1[nm : 2 * nm, :] = -Minv @ (blk(C, im, iu) + Cmo @ Eu1)
    if no:
        A[2 * nm :, :] = Ex
        B0[2 * nm :, :] = Eu0
        B1[2 * nm :, :] = Eu1

    # force the floor applies to the element at the attachment nodes (massless)
    Fx = np.hstack([blk(K, iu, im), blk(C, iu, im), blk(K, iu, io)])
    Cuo = blk(C, iu, io)
    Cf = Fx + Cuo @ Ex
    Df0 = blk(K, iu, iu) + Cuo @ Eu0
    Df1 = blk(C, iu, iu) + Cuo @ Eu1

    ks = StateSpace(
        A=A,
        B=np.hstack([B0, B1]),
        C=Cf,
        D=np.hstack([Df0, Df1]),
        inputs=ks_input_names(dofs),
        outputs=ks_output_names(dofs),
        input_units=("m",) * nu + ("m/s",) * nu,
        output_units=("N",) * nu,
        name=f"{element_id}/ks",
    )

    rating = None
    spec = tuple(rating_spec)
    if rating_rows is not None:
        R = np.atleast_2d(np.asarray(rating_rows, dtype=float))
        if R.shape != (len(spec), nq):
            raise InputError(f"element {element_id!r}: rating rows shape {R.shape} != ({len(spec)}, {nq})")
        Cq = np.zeros((R.shape[0], n))
        Cq[:, :nm] = R[:, im]
        Cq[:, 2 * nm :] = R[:, io]
        # disp->disp transfer with u' eliminated: z = x - B1 u gives
        # z' = A z + (A B1 + B0) u, y = Cq z + Cq B1 u; fed with accelerations.
        rating = StateSpace(
            A=A,
            B=A @ B1 + B0,
            C=Cq,
            D=Cq @ B1,
            inputs=rating_input_names(dofs),
            outputs=tuple(r.output for r in spec),
            input_units=("m/s^2",) * nu,
            output_units=("m/s^2",) * len(spec),
            name=f"{element_id}/rating",
        )
    # total mass seen by a rigid translation of all attachment DOFs together
    # (static shape of the internal DOFs under a unit translation of all of them)
    total: float | None = None
    Kqq = K[:nq, :nq]
    if nq and np.linalg.matrix_rank(Kqq) == nq:
        r = -np.linalg.solve(Kqq, K[:nq, nq:] @ np.ones(nu))
        total = float(r @ M @ r)
    return FeedbackElement(
        element_id=element_id,
        role=role,
        dofs=dofs,
        ks=ks,
        rating=rating,
        rating_spec=spec,
        total_mass=total,
        matrices=MechanicalMatrices(M=M, K=K, C=C, q_names=q_names, u_names=dofs),
        description=description,
    )


def impedance(element: FeedbackElement, freqs_hz: float | Sequence[float] | np.ndarray,
              method: str = "modal") -> np.ndarray:
    """Dynamic stiffness ``Ks_disp + j w Ks_vel``: force per floor displacement.

    Returns complex ``[n_freq x ndof x ndof]`` (N/m). ``impedance / (-w^2)`` is
    the apparent mass. ``method`` as in :meth:`StateSpace.freqresp` ("dense"
    for the stiff stretcher model when 1e-9 accuracy matters).
    """
    f = np.atleast_1d(np.asarray(freqs_hz, dtype=float))
    H = element.ks.freqresp(f, method=method)
    nd = element.n_dofs
    jw = (2j * np.pi * f)[:, None, None]
    return H[:, :, :nd] + jw * H[:, :, nd:]


def transmissibility(element: FeedbackElement, freqs_hz: float | Sequence[float] | np.ndarray,
                     method: str = "modal") -> np.ndarray:
    """Rating transmissibility ``T(jw)``: complex ``[n_freq x n_rating x ndof]``.

    Rows follow ``element.rating.outputs``; raises InputError for an element
    without rating (absorbers).
    """
    if element.rating is None:
        raise InputError(f"element {element.element_id!r} ({element.role}) has no rating point")
    return element.rating.freqresp(freqs_hz, method=method)


def impedances(elements: Sequence[FeedbackElement], freqs_hz: Sequence[float] | np.ndarray) -> dict[str, np.ndarray]:
    """:func:`impedance` of many elements at once, keyed by element id.

    Each element's eigendecomposition is computed once and cached on its
    model, so calling this again (other frequencies) costs O(n_freq n ndof^2).
    """
    return {e.element_id: impedance(e, freqs_hz) for e in elements}


def transmissibilities(
    elements: Sequence[FeedbackElement], freqs_hz: Sequence[float] | np.ndarray
) -> dict[str, np.ndarray]:
    """:func:`transmissibility` of every element that has a rating, keyed by element id."""
    return {e.element_id: transmissibility(e, freqs_hz) for e in elements if e.rating is not None}
