"""Recumbent patient on a stretcher (paper Section 3.3, Fig. 5-6, Table 3).

Three rigid segments (head, upper body, lower body), each with heave ``z``
and pitch ``ry`` about its centre of gravity (6 DOF), lying head-first along
the stretcher from ``head_offset`` at its head end. The formulation (the
paper leaves the connections open; docs/dynamics.md):

* neck ``k_hu, c_hu``: head point at ``l_h`` from the head CG and upper-body
  point at ``l_uh`` from its CG (same station), on their relative heave;
* hip ``k_ul, c_ul``: upper-body point at ``l_ul`` and lower-body point at
  ``l_l`` (same station);
* each segment touches the cushion at two contact points at
  ``+-(half contact length)/sqrt(3)`` from its contact centre (the two-point
  Gauss rule: reproduces the heave and pitch stiffness of a uniform contact,
  so there is no pitch mechanism even with ``k_ul = 0``);
* upper/lower body: tissue ``k_u, c_u`` / ``k_l, c_l`` split equally between
  the segment's two contact points and a massless cushion-surface node
  there; the head rests on the cushion directly (rigid, no tissue);
* cushion: from each cushion-surface node (head: head contact point) to the
  beam at the same station, ``k_cu (c_cu) x contact share / total contact
  length`` (contact lengths head ``2 l_h``, upper ``l_uh + l_ul``, lower
  ``2 l_l``; each point carries half its segment's length);
* stretcher: Hermite Euler–Bernoulli beam on supports ``k_s, c_s`` at both
  ends, bolted to the two floor DOFs (head end, foot end).

Rating points: ``"mean.z:acc"`` = mean of the cushion-surface accelerations
under the head, upper-body and lower-body centres (Wk, k = 1); and
``"head.z:acc"`` the head alone (Wj, k = 1; beyond the paper).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from hems_vibration.errors import InputError
from hems_vibration.subjects.base import FeedbackElement, RatingPoint, add_link, mechanical_element
from hems_vibration.subjects.params import ParamSet, ParamSource, ParamSpec, load_params
from hems_vibration.subjects.stretcher_beam import beam_matrices, beam_modal_damping, hermite_row

__all__ = ["MODEL", "SPECS", "load_patient_params", "recumbent_patient", "patient_geometry", "span_from_positions"]

MODEL = "recumbent_patient"
DEFAULT_FILE = "patient.yaml"
_GAUSS = 1.0 / np.sqrt(3.0)

SPECS: tuple[ParamSpec, ...] = (
    ParamSpec("m_h", "mass", "head mass", positive=True),
    ParamSpec("I_h", "inertia", "head pitch inertia", positive=True),
    ParamSpec("m_t", "mass", "upper-body mass", positive=True),
    ParamSpec("I_t", "inertia", "upper-body pitch inertia", positive=True),
    ParamSpec("m_l", "mass", "lower-body mass", positive=True),
    ParamSpec("I_l", "inertia", "lower-body pitch inertia", positive=True),
    ParamSpec("k_hu", "stiffness", "neck stiffness"),
    ParamSpec("c_hu", "damping", "neck damping"),
    ParamSpec("k_ul", "stiffness", "hip stiffness"),
    ParamSpec("c_ul", "damping", "hip damping"),
    ParamSpec("k_u", "stiffness", "upper-body tissue stiffness", positive=True),
    ParamSpec("c_u", "damping", "upper-body tissue damping", positive=True),
    ParamSpec("k_l", "stiffness", "lower-body tissue stiffness", positive=True),
    ParamSpec("c_l", "damping", "lower-body tissue damping", positive=True),
    ParamSpec("l_h", "length", "head half length", positive=True),
    ParamSpec("l_uh", "length", "upper body CG to neck", positive=True),
    ParamSpec("l_ul", "length", "upper body CG to hip", positive=True),
    ParamSpec("l_l", "length", "lower body half length", positive=True),
    ParamSpec("k_cu", "stiffness", "cushion stiffness (whole contact)", positive=True),
    ParamSpec("c_cu", "damping", "cushion damping (whole contact)", positive=True),
    ParamSpec("k_s", "stiffness", "stretcher support stiffness (each end)", positive=True),
    ParamSpec("c_s", "damping", "stretcher support damping (each end)"),
    ParamSpec("EI", "flexural_rigidity", "stretcher flexural rigidity", positive=True),
    ParamSpec("m_st", "mass", "stretcher mass (uniform)", positive=True),
    ParamSpec("beam_damping_ratio", "ratio", "modal damping ratio of the litter's bending modes"),
    ParamSpec("n_elements", "count", "number of beam elements", positive=True, integer=True),
    ParamSpec("head_offset", "length", "head end of the stretcher to the top of the head"),
    ParamSpec("default_span", "length", "stretcher length when no positions are given", positive=True),
)


def load_patient_params(params: ParamSource = None) -> ParamSet:
    """Validated patient/stretcher parameters (SI); ``None`` = config/subjects/patient.yaml."""
    return load_params(params, SPECS, MODEL, DEFAULT_FILE)


def span_from_positions(
    positions: Sequence[Sequence[float]] | None, n: int, default: float, what: str
) -> float:
    """Distance (m) between the first and last of ``n`` attachment positions (3-D)."""
    if positions is None:
        return float(default)
    pos = np.asarray(positions, dtype=float)
    if pos.shape != (n, 3) or not np.all(np.isfinite(pos)):
        raise InputError(f"{what}: positions must be {n} finite 3-D points, got {pos.tolist()}")
    span = float(np.linalg.norm(pos[-1] - pos[0]))
    if span <= 0.0:
        raise InputError(f"{what}: the attachment points coincide (span 0 m)")
    return span


def patient_geometry(p: ParamSet, length: float) -> dict[str, float]:
    """Stations (m from the stretcher's head end) of CGs, joints and contact centres."""
    o = p["head_offset"]
    g = {
        "head_start": o,
        "head_cg": o + p["l_h"],
        "neck": o + 2 * p["l_h"],
        "upper_cg": o + 2 * p["l_h"] + p["l_uh"],
        "hip": o + 2 * p["l_h"] + p["l_uh"] + p["l_ul"],
        "lower_cg": o + 2 * p["l_h"] + p["l_uh"] + p["l_ul"] + p["l_l"],
        "feet": o + 2 * p["l_h"] + p["l_uh"] + p["l_ul"] + 2 * p["l_l"],
    }
    if g["feet"] > length + 1e-12:
        raise InputError(
            f"{p.source}: the patient (head_offset {o} m + body {g['feet'] - o:.3f} m) does not fit "
            f"on a {length:.3f} m stretcher"
        )
    return g


def recumbent_patient(
    element_id: str,
    dofs: Sequence[str],
    positions: Sequence[Sequence[float]] | None = None,
    params: ParamSource = None,
    role: str = "patient",
    n_elements: int | None = None,
) -> FeedbackElement:
    """Patient on cushion and FE stretcher, supported at ``dofs = (head_end.z, foot_end.z)``.

    The stretcher length is the distance between the two ``positions``
    (``default_span`` of the parameter file when none are given).
    """
    dofs = tuple(dofs)
    if len(dofs) != 2 or any(not d.endswith(".z") for d in dofs):
        raise InputError(f"patient {element_id!r}: needs two vertical DOFs (head end, foot end), got {dofs}")
    p = load_patient_params(params)
    length = span_from_positions(positions, 2, p["default_span"], f"patient {element_id!r}")
    ne = int(n_elements if n_elements is not None else p["n_elements"])
    g = patient_geometry(p, length)

    # internal DOFs: 6 body, 4 cushion-surface nodes (massless), beam
    body = ("head.z", "head.ry", "upper.z", "upper.ry", "lower.z", "lower.ry")
    cush = ("cushion_u1.z", "cushion_u2.z", "cushion_l1.z", "cushion_l2.z")
    nb = 2 * (ne + 1)
    beam = tuple(f"beam{i // 2}.{'w' if i % 2 == 0 else 'ry'}" for i in range(nb))
    q = body + cush + beam
    nq = len(q)
    ib = len(body) + len(cush)  # first beam DOF
    iu = (nq, nq + 1)  # floor DOFs: head end, foot end
    M = np.zeros((nq, nq))
    M[:6, :6] = np.diag([p["m_h"], p["I_h"], p["m_t"], p["I_t"], p["m_l"], p["I_l"]])
    Mb, Kb = beam_matrices(ne, length, p["EI"], p["m_st"])
    M[ib:, ib:] = Mb
    K = np.zeros((nq + 2, nq + 2))
    C = np.zeros((nq + 2, nq + 2))
    K[ib : ib + nb, ib : ib + nb] += Kb
    C[ib : ib + nb, ib : ib + nb] += beam_modal_damping(Mb, Kb, p["beam_damping_ratio"])

    seg_cg = {"head": g["head_cg"], "upper": g["upper_cg"], "lower": g["lower_cg"]}
    seg_idx = {"head": 0, "upper": 2, "lower": 4}

    def body_point(seg: str, station: float) -> dict[int, float]:
        # heave of a body point at `station`; pitch positive = foot end down
        i = seg_idx[seg]
        return {i: 1.0, i + 1: station - seg_cg[seg]}

    def beam_point(station: float) -> np.ndarray:
        a = np.zeros(nq + 2)
        a[ib : ib + nb] = hermite_row(ne, length, station)
        return a

    def vec(d: dict[int, float]) -> np.ndarray:
        a = np.zeros(nq + 2)
        for k, v in d.items():
            a[k] += v
        return a

    # contact segments: (segment, start, length, tissue k, tissue c, cushion node indices)
    contact = (
        ("head", g["head_start"], 2 * p["l_h"], None, None, None),
        ("upper", g["neck"], p["l_uh"] + p["l_ul"], p["k_u"], p["c_u"], (6, 7)),
        ("lower", g["hip"], 2 * p["l_l"], p["k_l"], p["c_l"], (8, 9)),
    )
    total_contact = sum(c[2] for c in contact)
    rating_mean = np.zeros(nq)
    for seg, start, clen, kt, ct, nodes in contact:
        centre = start + clen / 2
        stations = (centre - clen / 2 * _GAUSS, centre + clen / 2 * _GAUSS)
        share = (clen / 2) / total_contact
        kc, cc = p["k_cu"] * share, p["c_cu"] * share
        for j, s in enumerate(stations):
            if nodes is None:  # head: rigid contact on the cushion
                top = vec(body_point(seg, s))
            else:
                top = vec({nodes[j]: 1.0})
                rel = top - vec(body_point(seg, s))
                add_link(K, rel, kt / 2)
                add_link(C, rel, ct / 2)
            add_link(K, top - beam_point(s), kc)
            add_link(C, top - beam_point(s), cc)
        # cushion surface under the segment's CG: linear between its two nodes
        if nodes is None:
            rating_mean[:6] += vec(body_point(seg, seg_cg[seg]))[:6] / 3.0
        else:
            t = (seg_cg[seg] - stations[0]) / (stations[1] - stations[0])
            rating_mean[nodes[0]] += (1 - t) / 3.0
            rating_mean[nodes[1]] += t / 3.0
    # neck and hip joints on relative heave at the joint station
    for a, b, st, k, c in (("head", "upper", g["neck"], "k_hu", "c_hu"), ("upper", "lower", g["hip"], "k_ul", "c_ul")):
        rel = vec(body_point(a, st)) - vec(body_point(b, st))
        add_link(K, rel, p[k])
        add_link(C, rel, p[c])
    # supports: beam ends to the floor points
    for s, u in ((0.0, iu[0]), (length, iu[1])):
        rel = beam_point(s)
        rel[u] -= 1.0
        add_link(K, rel, p["k_s"])
        add_link(C, rel, p["c_s"])
    head = np.zeros(nq)
    head[0] = 1.0
    R = np.vstack([rating_mean, head])
    return mechanical_element(
        element_id, role, dofs, M, K, C, q,
        rating_rows=R,
        rating_spec=(
            RatingPoint("mean.z:acc", "Wk", 1.0, "mean cushion-surface acceleration under head, upper and lower body"),
            RatingPoint("head.z:acc", "Wj", 1.0, "head, vertical (recumbent head, beyond the paper)"),
        ),
        description=f"recumbent patient on a {length:.3f} m stretcher, {ne} beam elements ({p.source})",
    )
