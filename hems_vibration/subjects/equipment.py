"""Rigid medical equipment on two supports (paper Section 3.4, Fig. 7, Table 4).

A rigid body with heave ``z`` and pitch ``ry`` about its centre of gravity,
on two spring-damper supports at its two attachment points; the CG is at
the middle of the span, which is the distance between the two points'
positions (the paper's 0.75 m either side assumes a 1.5 m spacing).
Rating point: CG vertical acceleration, no frequency weighting beyond the
0.4-100 Hz band limits (``"band"``), k = 1.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.subjects.base import FeedbackElement, RatingPoint, add_link, mechanical_element
from hems_vibration.subjects.params import ParamSet, ParamSource, ParamSpec, load_params
from hems_vibration.subjects.recumbent import span_from_positions

__all__ = ["MODEL", "SPECS", "load_equipment_params", "rigid_equipment"]

MODEL = "rigid_equipment"
DEFAULT_FILE = "equipment.yaml"

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("m_e", "mass", "equipment mass", positive=True),
    ParamSpec("I_e", "inertia", "equipment pitch inertia about its CG", positive=True),
    ParamSpec("k_s", "stiffness", "support stiffness (each)", positive=True),
    ParamSpec("c_s", "damping", "support damping (each)"),
    ParamSpec("default_span", "length", "support spacing when no positions are given", positive=True),
)


def load_equipment_params(params: ParamSource = None) -> ParamSet:
    """Validated equipment parameters (SI); ``None`` = config/subjects/equipment.yaml."""
    return load_params(params, SPECS, MODEL, DEFAULT_FILE)


def rigid_equipment(
    element_id: str,
    dofs: Sequence[str],
    positions: Sequence[Sequence[float]] | None = None,
    params: ParamSource = None,
    role: str = "equipment",
) -> FeedbackElement:
    """Rigid equipment on the two vertical floor DOFs ``dofs``; rating ``"cg.z:acc"``."""
    dofs = tuple(dofs)
    if len(dofs) != 2 or any(not d.endswith(".z") for d in dofs):
        raise InputError(f"equipment {element_id!r}: needs two vertical DOFs, got {dofs}")
    p = load_equipment_params(params)
    span = span_from_positions(positions, 2, p["default_span"], f"equipment {element_id!r}")
    q = ("cg.z", "cg.ry")
    M = np.diag([p["m_e"], p["I_e"]])
    K = np.zeros((4, 4))
    C = np.zeros((4, 4))
    for u, arm in ((2, -span / 2), (3, span / 2)):
        rel = {0: 1.0, 1: arm, u: -1.0}
        add_link(K, rel, p["k_s"])
        add_link(C, rel, p["c_s"])
    return mechanical_element(
        element_id, role, dofs, M, K, C, q,
        rating_rows=np.array([[1.0, 0.0]]),
        rating_spec=(RatingPoint("cg.z:acc", "band", 1.0, "centre of gravity, vertical (band limits only)"),),
        description=f"rigid equipment on supports {span:.3f} m apart ({p.source})",
    )
