"""Small hand-built models for the graph tests (no dependency on the demo helicopter).

A modal floor (mass-normalised modes, 1.5 % damping) with ten attachment points
``1L 1R 2L..5R`` (vertical axis), a hub with three force inputs and four strut
elongation outputs; three subject types built with ``mechanical_element``.
Loaded by the nodes through ``models: "<this file>:models"``.
"""

from __future__ import annotations

import numpy as np

from hems_vibration.pipeline import LayoutSpec, Models, Placement
from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import FeedbackElement, RatingPoint, add_link, mechanical_element

POINTS = ("1L", "1R", "2L", "2R", "3L", "3R", "4L", "4R", "5L", "5R")
FREQS_HZ = (0.6, 0.8, 9.0, 14.0, 19.5, 23.0, 27.5, 33.0, 41.0)
POS = {p: ((1 - int(p[0])) * 0.75, 0.9 if p[1] == "L" else -0.9) for p in POINTS}


def vehicle() -> StateSpace:
    rng = np.random.default_rng(7)
    nm = len(FREQS_HZ)
    w = 2 * np.pi * np.array(FREQS_HZ)
    z = np.full(nm, 0.015)
    # smooth-ish mode shapes over the floor: low-order polynomials in x, y plus noise
    shapes = {}
    for p, (x, y) in POS.items():
        basis = np.array([1, x, y, x * y, x * x, y * y, x ** 3, x * x * y, np.sin(3 * x)])
        shapes[p] = (basis * rng.uniform(0.5, 1.5, nm)) * 0.01
    hub = rng.standard_normal((3, nm)) * 0.004
    struts = rng.standard_normal((4, nm)) * 1e-4
    phi_pts = np.array([shapes[p] for p in POINTS])  # [points x modes]
    phi_in = np.vstack([hub, phi_pts])  # hub.fx, fy, fz, then point forces
    inputs = ("hub.fx", "hub.fy", "hub.fz") + tuple(f"{p}.z:force" for p in POINTS)
    A = np.block([[np.zeros((nm, nm)), np.eye(nm)], [-np.diag(w ** 2), -np.diag(2 * z * w)]])
    B = np.vstack([np.zeros((nm, len(inputs))), phi_in.T])
    Cd = np.hstack([phi_pts, np.zeros_like(phi_pts)])
    Cv = np.hstack([np.zeros_like(phi_pts), phi_pts])
    Ca = phi_pts @ A[nm:, :]
    Cs = np.hstack([struts, np.zeros_like(struts)])
    C = np.vstack([Cd, Cv, Ca, Cs])
    D = np.vstack([np.zeros((2 * len(POINTS), len(inputs))), phi_pts @ phi_in.T,
                   np.zeros((4, len(inputs)))])
    outputs = (tuple(f"{p}.z:disp" for p in POINTS) + tuple(f"{p}.z:vel" for p in POINTS)
               + tuple(f"{p}.z:acc" for p in POINTS) + tuple(f"strut{i}:elongation" for i in range(1, 5)))
    units = ("m",) * 10 + ("m/s",) * 10 + ("m/s^2",) * 10 + ("m",) * 4
    return StateSpace(A, B, C, D, inputs, outputs, ("N",) * 3 + ("N",) * 10, units, name="test_floor")


def seated(sid: str, role: str, point: str) -> FeedbackElement:
    ms, m1 = 13.57, 60.0
    M = np.diag([ms, m1])
    K = np.zeros((3, 3))
    C = np.zeros((3, 3))
    add_link(K, {0: 1, 2: -1}, 22600.0)
    add_link(C, {0: 1, 2: -1}, 50.0)
    add_link(K, {0: -1, 1: 1}, 49341.6)
    add_link(C, {0: -1, 1: 1}, 2475.0)
    return mechanical_element(sid, role, (f"{point}.z",), M, K, C, ("seat", "body"),
                              rating_rows=np.array([[1.0, 0.0]]),
                              rating_spec=(RatingPoint("seat.z:acc", "Wk", 1.0),))


def patient(sid: str, a: str, b: str) -> FeedbackElement:
    M = np.diag([7.0, 7.0, 56.0])
    K = np.zeros((5, 5))
    C = np.zeros((5, 5))
    for i, fl in ((0, 3), (1, 4)):
        add_link(K, {i: 1, fl: -1}, 22600.0)
        add_link(C, {i: 1, fl: -1}, 750.0)
        add_link(K, {i: -1, 2: 1}, 21000.0)
        add_link(C, {i: -1, 2: 1}, 280.0)
    add_link(K, {0: 1, 1: -1}, 5.0e4)
    return mechanical_element(sid, "patient", (f"{a}.z", f"{b}.z"), M, K, C, ("end_a", "end_b", "body"),
                              rating_rows=np.array([[0.0, 0.0, 1.0]]),
                              rating_spec=(RatingPoint("mean.z:acc", "Wk", 1.0),))


def equipment(sid: str, a: str, b: str) -> FeedbackElement:
    half = 0.5 * float(np.hypot(POS[a][0] - POS[b][0], POS[a][1] - POS[b][1]))
    M = np.diag([150.0, 28.125])
    K = np.zeros((4, 4))
    C = np.zeros((4, 4))
    for sgn, fl in ((1.0, 2), (-1.0, 3)):
        add_link(K, {0: 1, 1: sgn * half, fl: -1}, 22600.0)
        add_link(C, {0: 1, 1: sgn * half, fl: -1}, 750.0)
    return mechanical_element(sid, "equipment", (f"{a}.z", f"{b}.z"), M, K, C, ("heave", "pitch"),
                              rating_rows=np.array([[1.0, 0.0]]),
                              rating_spec=(RatingPoint("cg.z:acc", "band", 1.0),))


def make_element(p: Placement) -> FeedbackElement:
    if p.role in ("pilot", "crew"):
        return seated(p.subject_id, p.role, p.points[0])
    if p.role == "patient":
        return patient(p.subject_id, *p.points)
    if p.role == "equipment":
        return equipment(p.subject_id, *p.points)
    raise ValueError(f"unknown role {p.role}")


def layout(layout_id: str, crew: tuple[str, str], patient_loc: str, equipment_loc: str) -> LayoutSpec:
    return LayoutSpec.from_lists(
        layout_id, ["pilot1", "pilot2", "crew1", "crew2", "patient", "equipment"],
        ["pilot", "pilot", "crew", "crew", "patient", "equipment"],
        ["1L", "1R", crew[0], crew[1], patient_loc, equipment_loc])


L1 = layout("L1", ("3L", "4L"), "2L-2R", "3R-4R")
L2 = layout("L2", ("2L", "3R"), "5L-5R", "4L-4R")
L3 = layout("L3", ("2R", "3L"), "4L-4R", "5L-5R")
CANDIDATES = (L1, L2, L3)


def models(**_kw: object) -> Models:
    return Models(vehicle=vehicle(), make_element=make_element, plant_id="nominal", candidates=CANDIDATES)


def layout_dict(lay: LayoutSpec) -> dict:
    return {"layout_id": lay.layout_id,
            "subjects": [{"id": s, "role": r, "location": loc}
                         for s, r, loc in zip(lay.subject_ids, lay.roles, lay.locations)]}


SMALL = (
    LayoutSpec.from_lists("S1", ["pilot1", "crew1", "patient"], ["pilot", "crew", "patient"], ["1L", "3L", "2L-2R"]),
    LayoutSpec.from_lists("S2", ["pilot1", "crew1", "patient"], ["pilot", "crew", "patient"], ["1L", "2L", "4L-4R"]),
)


def small_models(**_kw: object) -> Models:
    """Three subjects, two candidate layouts: keeps the multi-process tests small."""
    return Models(vehicle=vehicle(), make_element=make_element, plant_id="nominal", candidates=SMALL)
