"""Second-order modal models as named state spaces.

A modal model ``q'' + D q' + W q = Phi_f^T f`` (``W = diag(omega^2)``,
``D = diag(2 zeta omega)`` or any per-mode damping rate, 1/s) with physical
displacements ``y_d = Phi_o q`` becomes a state space with states
``x = [q; q']``. Each output is a displacement-type row of ``Phi_o`` taken as
displacement, velocity or acceleration:

- ``disp``: ``[Phi_o, 0] x``
- ``vel``:  ``[0, Phi_o] x``           (exactly s * disp)
- ``acc``:  ``Phi_o q''`` = ``[-Phi_o W, -Phi_o D] x + Phi_o Phi_f^T f``  (exactly s^2 * disp)

so every output is proper and the kinematic relations hold to round-off.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace

__all__ = ["KINDS", "modal_state_space"]

KINDS = ("disp", "vel", "acc")


def modal_state_space(
    omega2: np.ndarray,
    damping_rate: np.ndarray,
    input_shapes: np.ndarray,
    output_shapes: np.ndarray,
    output_kinds: Sequence[str],
    inputs: Sequence[str],
    input_units: Sequence[str],
    outputs: Sequence[str],
    output_units: Sequence[str],
    name: str = "",
) -> StateSpace:
    """State space of a diagonal second-order modal model.

    omega2: ``(n_modes,)`` modal stiffness per unit modal mass (rad^2/s^2);
    damping_rate: ``(n_modes,)`` modal damping per unit modal mass (1/s), e.g. ``2 zeta omega``;
    input_shapes: ``[n_modes x n_inputs]`` generalised force per unit input (``Phi^T f``);
    output_shapes: ``[n_outputs x n_modes]`` displacement-type row of each output;
    output_kinds: per output ``"disp"``, ``"vel"`` or ``"acc"``.
    """
    w2 = np.asarray(omega2, dtype=float).reshape(-1)
    dr = np.asarray(damping_rate, dtype=float).reshape(-1)
    Bq = np.asarray(input_shapes, dtype=float)
    Co = np.asarray(output_shapes, dtype=float)
    nm = w2.size
    if dr.size != nm or Bq.shape[0] != nm or Co.shape[1] != nm:
        raise InputError(
            f"modal model {name!r}: inconsistent sizes: {nm} modes, {dr.size} damping rates, "
            f"input shapes {Bq.shape}, output shapes {Co.shape}")
    if len(output_kinds) != Co.shape[0]:
        raise InputError(f"modal model {name!r}: {len(output_kinds)} output kinds for {Co.shape[0]} outputs")
    A = np.zeros((2 * nm, 2 * nm))
    A[:nm, nm:] = np.eye(nm)
    A[nm:, :nm] = -np.diag(w2)
    A[nm:, nm:] = -np.diag(dr)
    B = np.vstack([np.zeros_like(Bq), Bq])
    p = Co.shape[0]
    C = np.zeros((p, 2 * nm))
    D = np.zeros((p, Bq.shape[1]))
    for i, kind in enumerate(output_kinds):
        if kind == "disp":
            C[i, :nm] = Co[i]
        elif kind == "vel":
            C[i, nm:] = Co[i]
        elif kind == "acc":
            C[i, :nm] = -Co[i] * w2
            C[i, nm:] = -Co[i] * dr
            D[i] = Co[i] @ Bq
        else:
            raise InputError(f"modal model {name!r}: output kind {kind!r} is not one of {KINDS}")
    return StateSpace(A, B, C, D, inputs=tuple(inputs), outputs=tuple(outputs),
                      input_units=tuple(input_units), output_units=tuple(output_units), name=name)
