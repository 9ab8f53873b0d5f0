"""Seated occupant (pilot, crew): Wan–Schimmels 4-DOF body on a seat (paper Fig. 4, Table 2).

Topology (vertical): floor -(k_s, c_s)- seat mass m_s -(k_cu, c_cu)- seat
surface (massless cushion top) -(k1, c1)- m1 abdomen/pelvis; m1-(k2, c2)-m2
viscera; m2-(k3, c3)-m3 chest; m3-(k4, c4)-m4 head; spine m1-(k5, c5)-m3.
The seat surface carries no mass: it is one exact first-order state.
Rating point: seat surface, vertical, Wk, k = 1 (ISO 2631-1 seated).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.subjects.base import FeedbackElement, RatingPoint, add_link, mechanical_element
from hems_vibration.subjects.params import ParamSet, ParamSource, ParamSpec, load_params

__all__ = ["MODEL", "SPECS", "load_seated_params", "seated_occupant", "wan_schimmels_body", "body_mass"]

MODEL = "seated_wan_schimmels"
DEFAULT_FILE = "seated.yaml"

_BODY = (
    ("m1", "k1", "c1", "abdomen/pelvis"),
    ("m2", "k2", "c2", "viscera"),
    ("m3", "k3", "c3", "chest"),
    ("m4", "k4", "c4", "head"),
)

SPECS: tuple[ParamSpec, ...] = (
    *(ParamSpec(m, "mass", f"{lab} mass", positive=True) for m, _, _, lab in _BODY),
    *(ParamSpec(k, "stiffness", f"{lab} stiffness") for _, k, _, lab in _BODY),
    *(ParamSpec(c, "damping", f"{lab} damping") for _, _, c, lab in _BODY),
    ParamSpec("k5", "stiffness", "spine stiffness m1-m3"),
    ParamSpec("c5", "damping", "spine damping m1-m3"),
    ParamSpec("m_s", "mass", "seat mass", positive=True),
    ParamSpec("k_s", "stiffness", "seat suspension stiffness", positive=True),
    ParamSpec("c_s", "damping", "seat suspension damping"),
    ParamSpec("k_cu", "stiffness", "cushion stiffness", positive=True),
    ParamSpec("c_cu", "damping", "cushion damping", positive=True),
)


def load_seated_params(params: ParamSource = None) -> ParamSet:
    """Validated Wan–Schimmels + seat parameters (SI); ``None`` = config/subjects/seated.yaml."""
    return load_params(params, SPECS, MODEL, DEFAULT_FILE)


def body_mass(params: ParamSource = None) -> float:
    """Total Wan–Schimmels body mass (kg)."""
    p = load_seated_params(params)
    return sum(p[m] for m, _, _, _ in _BODY)


def _single_dof(dofs: str | Sequence[str], element_id: str) -> str:
    d = (dofs,) if isinstance(dofs, str) else tuple(dofs)
    if len(d) != 1:
        raise InputError(f"seated occupant {element_id!r}: needs exactly one attachment DOF, got {d}")
    if not d[0].endswith(".z"):
        raise InputError(f"seated occupant {element_id!r}: the model is vertical; DOF {d[0]!r} is not '<point>.z'")
    return d[0]


def _add_body(K: np.ndarray, C: np.ndarray, p: ParamSet, i_support: int, i1: int) -> None:
    """Body springs/dampers; masses m1..m4 at indices i1..i1+3, supported at i_support."""
    add_link(K, {i1: 1.0, i_support: -1.0}, p["k1"])
    add_link(C, {i1: 1.0, i_support: -1.0}, p["c1"])
    for a, b, k, c in ((0, 1, "k2", "c2"), (1, 2, "k3", "c3"), (2, 3, "k4", "c4"), (0, 2, "k5", "c5")):
        add_link(K, {i1 + b: 1.0, i1 + a: -1.0}, p[k])
        add_link(C, {i1 + b: 1.0, i1 + a: -1.0}, p[c])


def seated_occupant(
    element_id: str,
    dofs: str | Sequence[str],
    positions: Sequence[Sequence[float]] | None = None,
    params: ParamSource = None,
    role: str = "pilot",
) -> FeedbackElement:
    """Seat + cushion + Wan–Schimmels body on one floor DOF (``"<point>.z"``).

    ``positions`` is accepted for a uniform factory signature (a one-point
    subject has no span). Rating output ``"seat.z:acc"`` (Wk, k = 1).
    """
    dof = _single_dof(dofs, element_id)
    p = load_seated_params(params)
    # internal DOFs: seat mass, seat surface (massless), m1..m4; then the floor
    q = ("seat_mass.z", "seat.z", "m1.z", "m2.z", "m3.z", "m4.z")
    nq = len(q)
    iu = nq
    M = np.diag([p["m_s"], 0.0, p["m1"], p["m2"], p["m3"], p["m4"]])
    K = np.zeros((nq + 1, nq + 1))
    C = np.zeros((nq + 1, nq + 1))
    add_link(K, {0: 1.0, iu: -1.0}, p["k_s"])
    add_link(C, {0: 1.0, iu: -1.0}, p["c_s"])
    add_link(K, {1: 1.0, 0: -1.0}, p["k_cu"])
    add_link(C, {1: 1.0, 0: -1.0}, p["c_cu"])
    _add_body(K, C, p, i_support=1, i1=2)
    R = np.zeros((1, nq))
    R[0, 1] = 1.0
    return mechanical_element(
        element_id, role, (dof,), M, K, C, q,
        rating_rows=R,
        rating_spec=(RatingPoint("seat.z:acc", "Wk", 1.0, "seat surface, vertical (ISO 2631-1 seated)"),),
        description=f"Wan–Schimmels seated occupant on seat and cushion ({p.source})",
    )


def wan_schimmels_body(
    element_id: str,
    dofs: str | Sequence[str],
    params: ParamSource = None,
    role: str = "pilot",
) -> FeedbackElement:
    """The Wan–Schimmels body alone, driven at its seat surface (rigid seat).

    For checks against the published apparent mass; rating output
    ``"head.z:acc"`` (head transmissibility).
    """
    dof = _single_dof(dofs, element_id)
    p = load_seated_params(params)
    q = ("m1.z", "m2.z", "m3.z", "m4.z")
    M = np.diag([p["m1"], p["m2"], p["m3"], p["m4"]])
    K = np.zeros((5, 5))
    C = np.zeros((5, 5))
    _add_body(K, C, p, i_support=4, i1=0)
    R = np.zeros((1, 4))
    R[0, 3] = 1.0
    return mechanical_element(
        element_id, role, (dof,), M, K, C, q,
        rating_rows=R,
        rating_spec=(RatingPoint("head.z:acc", "Wk", 1.0, "head, vertical"),),
        description=f"Wan–Schimmels body on a rigid seat ({p.source})",
    )
