"""Generated test and benchmark material: a modal floor model and large cabins.

:func:`modal_floor` is a small, reciprocal, asymptotically stable vehicle
model in modal form (a heave/pitch/roll rigid-body set on soft springs plus
plate-like elastic modes) with the port names of the naming contract, so the
layout engine can be exercised on any attachment grid without the demo
helicopter. :func:`generated_cabin` writes a rectangular cabin with many
points and rules for the benchmark. Neither is a helicopter model.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import yaml

from hems_vibration.statespace import StateSpace

__all__ = ["modal_floor", "grid_points", "generated_cabin"]


def grid_points(n_rows: int, sides: Sequence[str], pitch_m: float = 0.75, side_pitch_m: float = 1.8,
                first_row: int = 1) -> list[dict]:
    """Attachment points ``{row}{side}`` on a rectangular grid: rows ``pitch_m``
    apart (x decreasing aft), sides ``side_pitch_m`` apart (a stretcher spans
    two neighbouring sides, so this is about its length)."""
    out = []
    ns = len(sides)
    width_m = side_pitch_m * (ns - 1)
    for r in range(n_rows):
        for j, s in enumerate(sides):
            y = width_m / 2 - side_pitch_m * j
            out.append({"label": f"{first_row + r}{s}", "position": [round(2.25 - pitch_m * r, 6), round(y, 6), 0.0],
                        "row": first_row + r, "side": s})
    return out


def modal_floor(
    positions: dict[str, Sequence[float]],
    n_modes: int = 12,
    f_max_hz: float = 60.0,
    damping: float = 0.015,
    mass_kg: float = 5000.0,
    extra_dofs: Sequence[str] = (),
    hub_inputs: Sequence[str] = ("hub.fx", "hub.fy", "hub.fz"),
    seed: int = 0,
    name: str = "modal_floor",
) -> StateSpace:
    """Reciprocal modal floor: vertical DOFs ``<p>.z`` at ``positions`` plus ``extra_dofs``.

    Modes: three rigid-body-like modes (heave, pitch, roll) at 0.5-0.8 Hz and
    ``n_modes - 3`` plate-like modes between 8 Hz and ``f_max_hz``; mass
    normalised to ``mass_kg``; modal damping ``damping``. Ports: inputs
    ``<dof>:force`` then ``hub_inputs``; outputs ``<dof>:disp``, ``:vel``, ``:acc``.
    Velocity and acceleration are exact derivatives of displacement.
    """
    rng = np.random.default_rng(seed)
    labels = list(positions)
    xy = np.array([[positions[p][0], positions[p][1]] for p in labels], dtype=float)
    x0, y0 = xy.mean(axis=0)
    Lx = max(np.ptp(xy[:, 0]), 1.0) * 1.3
    Ly = max(np.ptp(xy[:, 1]), 1.0) * 1.3
    dofs = [f"{p}.z" for p in labels] + list(extra_dofs)
    nd = len(dofs)
    npts = len(labels)
    n = n_modes
    Phi = np.zeros((nd, n))
    # rigid-body-like: heave, pitch, roll
    Phi[:npts, 0] = 1.0
    Phi[:npts, 1] = (xy[:, 0] - x0) / (Lx / 2)
    Phi[:npts, 2] = (xy[:, 1] - y0) / (Ly / 2)
    for k in range(3, n):
        kx, ky = rng.integers(1, 4), rng.integers(0, 3)
        ph = rng.uniform(0, np.pi, size=2)
        Phi[:npts, k] = np.cos(kx * np.pi * (xy[:, 0] - x0) / Lx + ph[0]) * np.cos(
            ky * np.pi * (xy[:, 1] - y0) / Ly + ph[1]
        )
    if nd > npts:
        Phi[npts:, :] = rng.uniform(-1.0, 1.0, size=(nd - npts, n))
    Phi /= np.sqrt(mass_kg / 10.0)
    freqs = np.concatenate([[0.5, 0.65, 0.8], np.linspace(8.0, f_max_hz, max(n - 3, 0))])[:n]
    w = 2 * np.pi * freqs
    # hub participation: rotor loads enter every mode
    Phi_h = rng.uniform(-1.0, 1.0, size=(len(hub_inputs), n)) / np.sqrt(mass_kg / 10.0)
    Ph_in = np.vstack([Phi, Phi_h])  # [n_in x n]
    A = np.zeros((2 * n, 2 * n))
    A[:n, n:] = np.eye(n)
    A[n:, :n] = -np.diag(w**2)
    A[n:, n:] = -np.diag(2 * damping * w)
    B = np.vstack([np.zeros((n, Ph_in.shape[0])), Ph_in.T])
    Cd = np.hstack([Phi, np.zeros((nd, n))])
    Cv = np.hstack([np.zeros((nd, n)), Phi])
    Ca = Phi @ A[n:, :]
    C = np.vstack([Cd, Cv, Ca])
    D = np.vstack([np.zeros((2 * nd, Ph_in.shape[0])), Phi @ Ph_in.T])
    inputs = tuple(f"{d}:force" for d in dofs) + tuple(hub_inputs)
    outputs = tuple(f"{d}:{q}" for q in ("disp", "vel", "acc") for d in dofs)
    units_out = tuple(u for u in ("m", "m/s", "m/s^2") for _ in dofs)
    units_in = ("N",) * nd + tuple("N m" if h.split(".")[-1].startswith("m") else "N" for h in hub_inputs)
    return StateSpace(A=A, B=B, C=C, D=D, inputs=inputs, outputs=outputs,
                      input_units=units_in, output_units=units_out, name=name)


def generated_cabin(path: str | Path, models: dict[str, str], n_rows: int = 10,
                    sides: Sequence[str] = ("A", "B", "C", "D"), crew_pairs: int = 0) -> Path:
    """Write a large benchmark cabin (``n_rows`` x ``len(sides)`` points, 1.8 m
    between neighbouring sides so that a stretcher fits between them).

    Subjects: two pilots fixed at the front row, two patients on lateral
    stretchers (head end named), two pieces of equipment (longitudinal), four
    crew: 14 occupied vertical DOFs. Rules: fixed pilots, one subject per point,
    each equipment next to a patient's head, each crew next to an equipment,
    and the first ``crew_pairs`` crew pairs seated together (10 x 4 points:
    508,048 layouts with 0 pairs, 93,804 with 1, 17,392 with 2).
    ``models``: role -> parameter file.
    """
    p = Path(path)
    pts = grid_points(n_rows, sides)
    subjects = [
        {"id": "pilot1", "role": "pilot", "model": models["pilot"], "mount": "single"},
        {"id": "pilot2", "role": "pilot", "model": models["pilot"], "mount": "single"},
        {"id": "patient1", "role": "patient", "model": models["patient"], "mount": "lateral",
         "ends": ["head", "feet"]},
        {"id": "patient2", "role": "patient", "model": models["patient"], "mount": "lateral",
         "ends": ["head", "feet"]},
        {"id": "equipment1", "role": "equipment", "model": models["equipment"], "mount": "longitudinal"},
        {"id": "equipment2", "role": "equipment", "model": models["equipment"], "mount": "longitudinal"},
    ] + [{"id": f"crew{i}", "role": "crew", "model": models["crew"], "mount": "single"} for i in range(1, 5)]
    s0, s1 = sides[0], sides[-1]
    rules = [
        {"id": "pilots_fixed", "type": "fixed", "placements": {"pilot1": f"1{s0}", "pilot2": f"1{s1}"}},
        {"id": "one_per_point", "type": "exclusive", "points": "all"},
        {"id": "eq1_at_head", "type": "adjacent", "subjects": ["equipment1"], "to": "patient1", "part": "head"},
        {"id": "eq2_at_head", "type": "adjacent", "subjects": ["equipment2"], "to": "patient2", "part": "head"},
        {"id": "crew_at_eq1", "type": "adjacent", "subjects": ["crew1", "crew2"], "to": "equipment1"},
        {"id": "crew_at_eq2", "type": "adjacent", "subjects": ["crew3", "crew4"], "to": "equipment2"},
    ] + [
        {"id": f"crew_pair{i + 1}", "type": "mutually_adjacent", "subjects": [f"crew{2 * i + 1}", f"crew{2 * i + 2}"]}
        for i in range(crew_pairs)
    ]
    doc = {"cabin": {
        "name": f"generated_{n_rows}x{len(sides)}",
        "axis": "z",
        "sides": list(sides),
        "attachment_points": pts,
        "subjects": subjects,
        "interchangeable": [["crew1", "crew2"], ["crew3", "crew4"]],
        "rules": rules,
    }}
    p.write_text("# generated benchmark cabin (hems_vibration.layouts.synthetic)\n" + yaml.safe_dump(doc, sort_keys=False))
    return p
