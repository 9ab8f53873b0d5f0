"""Read a NASTRAN SOL 103 OP2 (and its BDF) with pyNastran; write plain arrays for the core.

This file is a **stand-alone script for the NASTRAN tool venv** (``.venv/nastran``,
built by ``make setup`` from ``tools/nastran-requirements.txt``): pyNastran 1.4.1
needs numpy < 2, the project runs numpy 2, so the two never share an
interpreter. :mod:`hems_vibration.vehicle.nastran` runs it as a subprocess::

    .venv/nastran/bin/python nastran_adapter.py FILE.op2 --grids 11,12 -o out.npz [--bdf FILE.bdf] [--subcase N]

It imports nothing of hems_vibration (whose numpy is another) and does no
modelling: it finds the real-eigenvalue result, takes the eigenvectors at the
requested grids, rotates each grid's output frame (CD) into the NASTRAN basic
frame in float64, and writes ``out.npz``:

- ``grids`` (G,) int64, ``shapes`` [modes x G x 6] float64 (T1 T2 T3 R1 R2 R3
  in the basic frame, the file's units), ``positions`` [G x 3] float64 basic
  coordinates (NaN without a BDF), ``modes`` (N,) mode numbers;
- from the LAMA table: ``eigenvalues`` (rad^2/s^2), ``radians``, ``cycles``,
  ``generalized_mass``, ``generalized_stiffness`` (N,) float64 (without a LAMA
  table: the eigenvector table's eigenvalues and cycles, generalised masses NaN);
- ``vector_eigenvalues`` (N,): the eigenvalues the eigenvector table carries;
- ``meta_json``: a JSON string (subcase, table name, approach and analysis
  codes, title, precision, CD of each grid, WTMASS, pyNastran version, notes).

A problem the user must fix (no eigenvector table, a static result, a missing
grid, a file pyNastran cannot read) is written as ``{"error": ..., "field": ...}``
JSON on stdout with exit status 3, so the core can name the file and the field;
anything else is a traceback and exit status 1.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

#: NASTRAN analysis codes (the OP2 table-3 ``analysis_code``), for the messages
ANALYSIS = {1: "statics", 2: "real eigenvalues (normal modes)", 3: "differential stiffness",
            4: "differential stiffness", 5: "frequency response", 6: "transient",
            7: "pre-buckling", 8: "post-buckling", 9: "complex eigenvalues", 10: "nonlinear statics",
            11: "geometric nonlinear statics", 12: "nonlinear transient"}


class UserError(Exception):
    """A problem with the input files, reported as JSON (exit status 3)."""

    def __init__(self, message: str, field: str = "") -> None:
        super().__init__(message)
        self.field = field


_NODAL = ("eigenvectors", "displacements", "velocities", "accelerations", "spc_forces", "load_vectors")


def _results_with_data(op2: Any) -> list[tuple[str, Any, Any]]:
    """Every nodal result table of the OP2 (name, key, result), for naming what a file holds."""
    out = []
    for attr in _NODAL:
        for key, res in (getattr(op2, attr, None) or {}).items():
            out.append((attr, key, res))
    return out


def _subcase_of(key: Any, res: Any) -> int:
    isub = getattr(res, "isubcase", None)
    if isub is None:
        isub = key[0] if isinstance(key, tuple) else key
    return int(isub)


def _pick_eigenvectors(op2: Any, subcase: int | None) -> tuple[Any, Any, str]:
    """(key, result, table kind) of the mode shapes: an eigenvector table (NASTRAN's table code 7),
    else a displacement table of a real-eigenvalue analysis (analysis code 2), which is what other
    writers (pyNastran's own among them) put in OUGV1 for the same shapes."""
    vecs = [(k, r) for k, r in (op2.eigenvectors or {}).items()]
    kind = "eigenvectors"
    if not vecs:
        vecs = [(k, r) for k, r in (op2.displacements or {}).items() if getattr(r, "analysis_code", None) == 2]
        kind = "displacements of a real-eigenvalue analysis"
    if not vecs:
        held = [f"{a} (subcase {_subcase_of(k, r)}, analysis_code {getattr(r, 'analysis_code', '?')}: "
                f"{ANALYSIS.get(getattr(r, 'analysis_code', -1), 'unknown')})"
                for a, k, r in _results_with_data(op2)]
        raise UserError("not a SOL 103 normal-modes result: it has no real eigenvector table"
                        + (f"; it holds {', '.join(held)}" if held else "; it holds no nodal result table"),
                        "eigenvectors")
    if subcase is not None:
        have = sorted({_subcase_of(k, r) for k, r in vecs})
        vecs = [(k, r) for k, r in vecs if _subcase_of(k, r) == subcase]
        if not vecs:
            raise UserError(f"subcase {subcase} has no eigenvectors (subcases with eigenvectors: "
                            f"{', '.join(map(str, have))})", "subcase")
    if len(vecs) > 1:
        have = sorted({_subcase_of(k, r) for k, r in vecs})
        raise UserError(f"eigenvectors of several subcases ({', '.join(map(str, have))}): name one "
                        "(subcase: N in the points map, or --subcase N)", "subcase")
    return vecs[0][0], vecs[0][1], kind


def _pick_eigenvalues(op2: Any, vec: Any) -> Any:
    """The LAMA table of the eigenvectors' subcase, or None when the OP2 has none.

    NASTRAN writes LAMA with PARAM,POST,-1/-2; pyNastran's own OP2 writer (1.4.1)
    leaves it out, so an OP2 written by another tool may hold eigenvectors only.
    """
    lamas = dict(op2.eigenvalues or {})
    if not lamas:
        return None
    if len(lamas) == 1:
        return next(iter(lamas.values()))
    title = str(getattr(vec, "title", "")).strip()
    match = [v for k, v in lamas.items() if str(k).strip() == title]
    if len(match) == 1:
        return match[0]
    raise UserError(f"{len(lamas)} eigenvalue tables (titles {sorted(map(str, lamas))}) and none matches the "
                    f"eigenvectors' title {title!r}", "eigenvalues")


def _local_basis(coord: Any, xyz_basic: np.ndarray) -> np.ndarray:
    """Rows: the unit vectors of the output frame ``coord`` at a point, in basic coordinates.

    Rectangular: the system's i, j, k. Cylindrical (r, theta, z) and spherical
    (r, theta from the polar axis, phi) output frames turn with the point, so
    their unit vectors are taken at the grid's own position.
    """
    beta = np.asarray(coord.beta(), dtype=np.float64)  # rows i, j, k in basic
    kind = str(coord.type)
    if kind.endswith("R"):
        return beta
    q = (np.asarray(xyz_basic, dtype=np.float64) - np.asarray(coord.origin, dtype=np.float64)) @ beta.T
    if kind.endswith("C"):
        th = math.atan2(q[1], q[0])
        c, s = math.cos(th), math.sin(th)
        local = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]])
    elif kind.endswith("S"):
        th = math.atan2(math.hypot(q[0], q[1]), q[2])
        ph = math.atan2(q[1], q[0])
        st, ct, sp, cp = math.sin(th), math.cos(th), math.sin(ph), math.cos(ph)
        local = np.array([[st * cp, st * sp, ct], [ct * cp, ct * sp, -st], [-sp, cp, 0.0]])
    else:
        raise UserError(f"output coordinate system {coord.cid} is of type {kind}, not rectangular, "
                        "cylindrical or spherical", "bdf")
    return local @ beta


def _read_bdf(path: str, log: Any) -> Any:
    from pyNastran.bdf.bdf import BDF

    with open(path, "rb") as fh:
        head = fh.read()
    # a bulk-data-only file (the usual include of GRID and CORDi cards) has no BEGIN BULK line
    punch = b"BEGIN BULK" not in head.upper()
    model = BDF(log=log, debug=None)
    try:
        model.read_bdf(path, xref=False, punch=punch, validate=False)
        # only nodes and coordinate systems are needed; elements of a model pyNastran
        # cannot cross-reference must not stop the import of its modes
        model.cross_reference(xref_nodes=True, xref_elements=False, xref_properties=False,
                              xref_masses=False, xref_materials=False, xref_loads=False,
                              xref_constraints=False, xref_aero=False, xref_sets=False,
                              xref_optimization=False)
    except UserError:
        raise
    except Exception as exc:  # noqa: BLE001 - pyNastran raises many types for a bad deck
        raise UserError(f"cannot read the BDF: {type(exc).__name__}: {exc}", "bdf") from None
    return model


def extract(op2_path: str, grids: list[int], bdf_path: str | None, subcase: int | None) -> dict[str, Any]:
    """Arrays and metadata for ``grids`` from the OP2 (see the module docstring)."""
    import pyNastran
    from cpylog import SimpleLogger
    from pyNastran.op2.op2 import OP2

    log = SimpleLogger(level="error")
    op2 = OP2(log=log, debug=False)
    # only the nodal tables: an airframe's OP2 may also hold stresses and forces of every element
    op2.set_results(list(_NODAL) + ["eigenvalues"])
    try:
        op2.read_op2(op2_path, build_dataframe=False, skip_undefined_matrices=True)
    except Exception as exc:  # noqa: BLE001 - a malformed file fails anywhere inside the reader
        raise UserError(f"cannot read it as an OP2 file: {type(exc).__name__}: {exc}", "op2") from None
    key, vec, kind = _pick_eigenvectors(op2, subcase)
    analysis = int(getattr(vec, "analysis_code", -1))
    if analysis != 2:
        raise UserError(f"the eigenvectors of subcase {_subcase_of(key, vec)} have analysis_code {analysis} "
                        f"({ANALYSIS.get(analysis, 'unknown')}), not 2 (real eigenvalues, SOL 103)",
                        "analysis_code")
    lama = _pick_eigenvalues(op2, vec)
    data = np.asarray(vec.data)
    node_gridtype = np.asarray(vec.node_gridtype)
    nodes = node_gridtype[:, 0].astype(np.int64)
    index = {int(n): i for i, n in enumerate(nodes)}
    missing = [g for g in grids if g not in index]
    if missing:
        raise UserError(f"grid(s) {', '.join(map(str, missing))} not in the eigenvectors of subcase "
                        f"{_subcase_of(key, vec)} ({nodes.size} points, ids {nodes.min()}..{nodes.max()})",
                        "grids:" + ",".join(map(str, missing)))
    not_grid = [g for g in grids if int(node_gridtype[index[g], 1]) != 1]
    if not_grid:
        raise UserError(f"point(s) {', '.join(map(str, not_grid))} are scalar or extra points, not GRIDs "
                        "with six components", "grids:" + ",".join(map(str, not_grid)))
    rows = [index[g] for g in grids]
    shapes = data[:, rows, :].astype(np.float64)  # float64 before any rotation: no extra rounding
    modes = np.asarray(getattr(vec, "modes", np.arange(1, data.shape[0] + 1)), dtype=np.int64).reshape(-1)
    if modes.size != data.shape[0]:
        modes = np.arange(1, data.shape[0] + 1, dtype=np.int64)

    vec_eigns = np.asarray(getattr(vec, "eigns", np.full(modes.size, np.nan)), dtype=np.float64).reshape(-1)
    if lama is not None:
        lmodes = np.asarray(lama.mode, dtype=np.int64).reshape(-1)
        lpos = {int(m): i for i, m in enumerate(lmodes)}
        absent = [int(m) for m in modes if int(m) not in lpos]
        if absent:
            raise UserError(f"mode(s) {', '.join(map(str, absent[:10]))} of the eigenvectors are not in the "
                            f"eigenvalue table (it has modes {lmodes.min()}..{lmodes.max()})", "eigenvalues")
        sel = [lpos[int(m)] for m in modes]

        def col(name: str) -> np.ndarray:
            return np.asarray(getattr(lama, name), dtype=np.float64).reshape(-1)[sel]
    else:
        # eigenvalues and cycles from the eigenvector table itself; no generalised masses
        cyc = np.asarray(getattr(vec, "mode_cycles", np.full(modes.size, np.nan)), dtype=np.float64).reshape(-1)
        cols = {"eigenvalues": vec_eigns, "radians": np.sqrt(np.abs(vec_eigns)),
                "cycles": cyc if cyc.size == modes.size else np.sqrt(np.abs(vec_eigns)) / (2 * np.pi),
                "generalized_mass": np.full(modes.size, np.nan),
                "generalized_stiffness": np.full(modes.size, np.nan)}

        def col(name: str) -> np.ndarray:
            return cols[name]

    positions = np.full((len(grids), 3), np.nan)
    cds = [0] * len(grids)
    wtmass = None
    notes = []
    if kind != "eigenvectors":
        notes.append(f"mode shapes read from the {kind} (table code {getattr(vec, 'table_code', '?')}; "
                     "NASTRAN writes them as an eigenvector table, code 7)")
    if bdf_path:
        model = _read_bdf(bdf_path, log)
        absent_b = [g for g in grids if g not in model.nodes]
        if absent_b:
            raise UserError(f"grid(s) {', '.join(map(str, absent_b))} not in the BDF's GRID cards "
                            f"({len(model.nodes)} grids)", "bdf_grids:" + ",".join(map(str, absent_b)))
        for k, g in enumerate(grids):
            node = model.nodes[g]
            positions[k] = np.asarray(node.get_position(), dtype=np.float64)
            cd = int(node.cd or 0)
            cds[k] = cd
            if cd not in (0, -1):
                if cd not in model.coords:
                    raise UserError(f"grid {g} has output coordinate system CD={cd}, which the BDF does not "
                                    "define", "bdf")
                R = _local_basis(model.coords[cd], positions[k])
                # u_basic = u_local @ R for the translations and the rotations alike
                shapes[:, k, :3] = shapes[:, k, :3] @ R
                shapes[:, k, 3:] = shapes[:, k, 3:] @ R
        if "WTMASS" in model.params:
            wtmass = float(model.params["WTMASS"].values[0])
    else:
        notes.append("no BDF: eigenvectors taken as given in the basic frame (every CD = 0 assumed)")
    meta = {
        "subcase": _subcase_of(key, vec),
        "table_name": str(getattr(vec, "table_name_str", getattr(vec, "table_name", ""))),
        "approach_code": int(getattr(vec, "approach_code", -1)),
        "analysis_code": analysis,
        "title": str(getattr(vec, "title", "")).strip(),
        "precision_bits": int(8 * data.dtype.itemsize),
        "has_lama": lama is not None,
        "n_points_in_table": int(nodes.size),
        "cd": cds,
        "wtmass": wtmass,
        "pynastran": pyNastran.__version__,
        "numpy": np.__version__,
        "notes": notes,
    }
    return {
        "grids": np.asarray(grids, dtype=np.int64), "shapes": shapes, "positions": positions,
        "modes": modes, "eigenvalues": col("eigenvalues"), "radians": col("radians"), "cycles": col("cycles"),
        "generalized_mass": col("generalized_mass"), "generalized_stiffness": col("generalized_stiffness"),
        "vector_eigenvalues": vec_eigns,
        "meta_json": np.array(json.dumps(meta)),
    }


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("op2")
    ap.add_argument("--grids", required=True, help="comma-separated grid ids")
    ap.add_argument("--bdf")
    ap.add_argument("--subcase", type=int)
    ap.add_argument("-o", "--output", required=True)
    a = ap.parse_args(argv)
    try:
        grids = [int(g) for g in a.grids.split(",") if g.strip()]
        out = extract(a.op2, grids, a.bdf, a.subcase)
    except UserError as exc:
        print(json.dumps({"error": str(exc), "field": exc.field}))
        return 3
    with open(a.output, "wb") as fh:
        np.savez(fh, **out)
    return 0


if __name__ == "__main__":
    sys.exit(main())
