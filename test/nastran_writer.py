"""Write an OP2 (and a BDF) with pyNastran's own writers, for test_nastran.py.

Runs in the NASTRAN tool venv (``.venv/nastran/bin/python``, numpy 1.26 and
pyNastran 1.4.1), never in the project's venv::

    python nastran_writer.py SPEC.npz OUT.op2 [OUT.bdf]

SPEC.npz (written by the test): ``kind`` ("modes" or "static"), ``nodes`` (N,),
``xyz`` [N x 3] basic positions, ``cd`` (N,) output systems, ``coords_json``
(a list of {cid, type: R|C, origin, zaxis, xzplane}), ``data`` [modes x N x 6]
(each grid's components in its CD frame), ``eigenvalues`` and
``generalized_mass`` (modes,), ``lama``: write the eigenvalue table and mark the shapes an
eigenvector table (code 7), as NASTRAN does; else pyNastran's writer as it is. The LAMA table gets radians = sqrt|eigenvalue|,
cycles = radians / 2 pi and generalised stiffness = eigenvalue x generalised
mass; the OP2 stores all of it in single precision, as NASTRAN does.
"""

from __future__ import annotations

import json
import sys

import numpy as np


def write_with_lama(op2: object, ev: object, op2_path: str) -> None:
    """The OP2 writer's own steps, with the eigenvalue table (LAMA) written before the result tables.

    pyNastran 1.4.1's ``OP2.write_op2`` skips LAMA (its table list says so), but
    NASTRAN writes it and the import reads the generalised masses from it; the
    table's own ``write_op2`` is pyNastran's, called here between the header and
    the result tables exactly as the writer's loop calls each table's.
    """
    from struct import Struct

    from pyNastran.op2.writer.op2_writer import TrashWriter, _write_result_tables, write_op2_header

    endian = b"<"
    s3, s9 = Struct(endian + b"3i"), Struct(endian + b"9i")
    fascii = TrashWriter()
    ev.format_code = 1  # real
    fh = open(op2_path, "wb")
    write_op2_header(op2, fh, fascii, s3, post=-1, endian=endian)
    itable = ev.write_op2(fh, fascii, -1, True, op2.date, endian=endian)
    fh.write(s9.pack(4, itable, 4, 4, 1, 4, 4, 0, 4))  # end of the table's records
    fh.write(s3.pack(4, 0, 4))                          # end of the table
    _write_result_tables(op2, fh, fascii, s3, endian, set())  # the eigenvectors; closes the file


def main(spec_path: str, op2_path: str, bdf_path: str | None) -> None:
    from cpylog import SimpleLogger
    from pyNastran.bdf.bdf import BDF
    from pyNastran.op2.op2 import OP2
    from pyNastran.op2.tables.lama_eigenvalues.lama_objects import RealEigenvalues
    from pyNastran.op2.tables.oug.oug_displacements import RealDisplacementArray
    from pyNastran.op2.tables.oug.oug_eigenvectors import RealEigenvectorArray

    spec = dict(np.load(spec_path, allow_pickle=False))
    kind = str(spec["kind"])
    nodes = spec["nodes"].astype("int32")
    node_gridtype = np.column_stack([nodes, np.ones_like(nodes)]).astype("int32")
    data = spec["data"].astype("float32")
    log = SimpleLogger(level="error")
    op2 = OP2(log=log)
    op2.set_as_msc()  # a fresh OP2 has no flavour yet; the header writer needs one
    title = "HEMS TEST MODEL"
    if kind == "modes":
        lam = spec["eigenvalues"].astype("float64")
        mg = spec["generalized_mass"].astype("float64")
        n = lam.size
        ev = RealEigenvalues(title, "LAMA", nmodes=n)
        ev.mode = np.arange(1, n + 1, dtype="int32")
        ev.extraction_order = np.arange(1, n + 1, dtype="int32")
        ev.eigenvalues = lam.astype("float32")
        ev.radians = np.sqrt(np.abs(lam)).astype("float32")
        ev.cycles = (np.sqrt(np.abs(lam)) / (2 * np.pi)).astype("float32")
        ev.generalized_mass = mg.astype("float32")
        ev.generalized_stiffness = (lam * mg).astype("float32")
        vec = RealEigenvectorArray.add_modal_case(
            "OUGV1", node_gridtype, data, 1, np.arange(1, n + 1, dtype="int32"), lam.astype("float32"),
            ev.cycles, is_sort1=True, is_random=False, is_msc=True, random_code=0, title=title,
            subtitle="", label="")
        if bool(spec["lama"]):
            # as NASTRAN's SOL 103 OUGV1: an eigenvector table (code 7); pyNastran's writer would
            # otherwise mark it a displacement table (code 1) of a real-eigenvalue analysis
            vec.table_code = 7
            vec.data_code["table_code"] = 7
        op2.eigenvectors[1] = vec
    elif kind == "static":
        disp = RealDisplacementArray.add_static_case("OUGV1", node_gridtype, data[:1], 1, is_sort1=True,
                                                     is_random=False, is_msc=True, random_code=0, title=title,
                                                     subtitle="", label="")
        op2.displacements[1] = disp
    else:
        raise SystemExit(f"unknown kind {kind!r}")
    if kind == "modes" and bool(spec["lama"]):
        write_with_lama(op2, ev, op2_path)
    else:
        op2.write_op2(op2_path, post=-1, endian=b"<")
    if bdf_path:
        model = BDF(log=log)
        for c in json.loads(str(spec["coords_json"])):
            add = {"R": model.add_cord2r, "C": model.add_cord2c}[c["type"]]
            add(int(c["cid"]), c["origin"], c["zaxis"], c["xzplane"])
        for nid, xyz, cd in zip(nodes, spec["xyz"], spec["cd"]):
            model.add_grid(int(nid), [float(v) for v in xyz], cp=0, cd=int(cd))
        model.write_bdf(bdf_path, size=16, is_double=True)


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2], sys.argv[3] if len(sys.argv) > 3 else None)
