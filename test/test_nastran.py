"""NASTRAN import: OP2 files written by pyNastran's own writer from a free-free beam of the project's FE.

The source is a frame_fe model (a free-free beam with an offset mass): its
modes (scipy eigh, mass-normalised) are written with pyNastran's OP2 writer in
the NASTRAN tool venv (.venv/nastran), some grids with their output in a
rotated rectangular or a cylindrical system defined in a BDF. The OP2 holds
single precision (as NASTRAN's does), so the 1e-9 references are the source's
numbers as the file stores them (float32), rotated and converted here in
float64; against the float64 FE model itself the import agrees to float32
accuracy, which is checked separately.
"""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import yaml

from hems_vibration.cli import main
from hems_vibration.vehicle import frame_fe as fe
from hems_vibration.vehicle.model_files import ModelFileError, load_model
from hems_vibration.vehicle.nastran import MASS_UNITS, import_op2, tool_python

WRITER = Path(__file__).with_name("nastran_writer.py")
IDS = [101 + k for k in range(9)]          # grids along the beam, x = 0 .. 2 m
ZETA = 0.02
SK_HZ, RIGID_C = 0.05, 0.5                 # the map's rigid-body settings (the demo's defaults)
FREQS = np.array([0.5, 3.0, 17.0, 61.0, 140.0, 333.0])


def beam() -> tuple[fe.FrameModel, dict[int, str]]:
    sec = fe.Section(E=70e9, G=26e9, A=2e-3, Iy=2e-6, Iz=3.5e-6, J=4e-6, mass_per_m=5.4)
    names = {g: f"n{g}" for g in IDS}
    nodes = {names[g]: (0.25 * k, 0.0, 0.0) for k, g in enumerate(IDS)}
    beams = [fe.Beam(names[a], names[b], sec) for a, b in zip(IDS, IDS[1:])]
    masses = [fe.PointMass(names[105], 3.0, (1.0, 0.05, 0.12), ((0.02, 0, 0), (0, 0.03, 0), (0, 0, 0.01)))]
    return fe.assemble(nodes, beams, masses=masses), names


@pytest.fixture(scope="module")
def source() -> dict:
    frame, names = beam()
    lam, vec = scipy.linalg.eigh(frame.K, frame.M)  # every mode: the ROM is then the FE model with modal damping
    # basic-frame nodal shapes [modes x grids x 6]
    shapes = np.stack([np.stack([frame.node_rows(names[g]) @ vec[:, k] for g in IDS]) for k in range(lam.size)])
    return {"frame": frame, "names": names, "lam": lam, "vec": vec, "shapes": shapes}


@pytest.fixture(scope="module")
def cases(source, tmp_path_factory):
    """OP2 + BDF files written once per module and variant: ``cases(key, **write_case options)``."""
    made: dict[str, dict] = {}

    def get(key: str, **kw) -> dict:
        if key not in made:
            d = tmp_path_factory.mktemp(key)
            made[key] = dict(write_case(d, source, **kw), dir=d)
        return made[key]

    return get


def need_tool() -> Path:
    py = tool_python()
    if not py.is_file():
        pytest.fail(f"the NASTRAN tool venv {py} is missing: run `make setup`")
    return py


def rotation_rows(angle_deg: float, axis: np.ndarray) -> np.ndarray:
    """Rows: the local unit vectors in basic of a system turned by ``angle`` about ``axis`` (Rodrigues)."""
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    t = np.radians(angle_deg)
    K = fe.skew(a)
    Rm = np.eye(3) + np.sin(t) * K + (1 - np.cos(t)) * K @ K  # columns: local axes
    return Rm.T


ROT7 = rotation_rows(37.0, np.array([0.3, -0.5, 0.8]))
ORIGIN7 = np.array([0.4, -0.2, 1.5])


def cyl_rows(p: np.ndarray) -> np.ndarray:
    """Unit vectors e_r, e_theta, e_z at p of a cylindrical system on the basic z axis (origin 0)."""
    th = np.arctan2(p[1], p[0])
    return np.array([[np.cos(th), np.sin(th), 0.0], [-np.sin(th), np.cos(th), 0.0], [0.0, 0.0, 1.0]])


def run_writer(stem: Path, kind: str, ids: list[int], xyz: np.ndarray, cds: np.ndarray, coords: list[dict],
               data: np.ndarray, lam: np.ndarray, mg: np.ndarray, lama: bool = True) -> tuple[Path, Path]:
    """``<stem>.op2`` and ``<stem>.bdf`` by pyNastran's writers in the tool venv (see nastran_writer.py)."""
    py = need_tool()
    spec = stem.with_name(stem.name + ".spec.npz")
    np.savez(spec, kind=np.array(kind), nodes=np.array(ids), xyz=xyz, cd=cds, coords_json=np.array(json.dumps(coords)),
             data=data, eigenvalues=lam, generalized_mass=mg, lama=np.array(lama))
    op2, bdf = stem.with_suffix(".op2"), stem.with_suffix(".bdf")
    r = subprocess.run([str(py), str(WRITER), str(spec), str(op2), str(bdf)], capture_output=True, text=True,
                       timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    spec.unlink()
    return op2, bdf


def write_case(tmp: Path, source: dict, *, cd: bool = True, kind: str = "modes", length: str = "m",
               mass: str = "kg", norm_max: bool = False, offset_y: float = 0.3, lama: bool = True) -> dict:
    """Write OP2 + BDF for the beam; return the paths and the stored (float32) arrays as float64.

    The beam is put at y = offset_y so a cylindrical output system sees theta != 0.
    """
    L = {"m": 1.0, "mm": 1e-3}[length]
    Mu = MASS_UNITS[mass]
    basic = source["shapes"].copy()
    xyz = np.array([[0.25 * k, offset_y, 0.0] for k in range(len(IDS))])
    # shapes of the beam moved by +offset_y: translations of the rigid-body fields change, but any
    # rigid translation of the whole model leaves its modes the same vectors (node-wise components)
    t_scale, r_scale = L / np.sqrt(Mu), 1.0 / (L * np.sqrt(Mu))
    file_shapes = basic.copy()
    file_shapes[:, :, :3] /= t_scale
    file_shapes[:, :, 3:] /= r_scale
    mg = np.ones(source["lam"].size)
    if norm_max:
        s = np.abs(file_shapes).reshape(file_shapes.shape[0], -1).max(axis=1)
        file_shapes = file_shapes / s[:, None, None]
        mg = 1.0 / s**2
    cds = np.zeros(len(IDS), dtype=int)
    rows = {g: np.eye(3) for g in IDS}
    if cd:
        cds[IDS.index(105)] = 7
        cds[IDS.index(109)] = 8
        rows[105] = ROT7
        rows[109] = cyl_rows(xyz[IDS.index(109)])
    local = file_shapes.copy()
    for k, g in enumerate(IDS):
        local[:, k, :3] = file_shapes[:, k, :3] @ rows[g].T
        local[:, k, 3:] = file_shapes[:, k, 3:] @ rows[g].T
    coords = [{"cid": 7, "type": "R", "origin": (ORIGIN7 / L).tolist(), "zaxis": ((ORIGIN7 + ROT7[2]) / L).tolist(),
               "xzplane": ((ORIGIN7 + ROT7[0]) / L).tolist()},
              {"cid": 8, "type": "C", "origin": [0.0, 0.0, 0.0], "zaxis": [0.0, 0.0, 1.0 / L],
               "xzplane": [1.0 / L, 0.0, 0.0]}]
    op2, bdf = run_writer(tmp / "beam", kind, IDS, xyz / L, cds, coords, local, source["lam"], mg, lama=lama)
    # what the file holds, read back the way the import must: float32 -> float64, then basic, then SI
    stored = local.astype(np.float32).astype(np.float64)
    lam32 = source["lam"].astype(np.float32).astype(np.float64)
    mg32 = mg.astype(np.float32).astype(np.float64)
    ref = stored.copy()
    for k, g in enumerate(IDS):
        ref[:, k, :3] = stored[:, k, :3] @ rows[g]
        ref[:, k, 3:] = stored[:, k, 3:] @ rows[g]
    ref = ref / np.sqrt(mg32)[:, None, None]
    ref[:, :, :3] *= t_scale
    ref[:, :, 3:] *= r_scale
    return {"op2": op2, "bdf": bdf, "ref_shapes": ref, "lam32": lam32, "xyz_m": xyz}


AXIAL = np.array([0.6, 0.0, 0.8])


def points_map(tmp: Path, length: str = "m", mass: str = "kg", fname: str = "beam.points.yaml", **extra) -> Path:
    """A points map in ``tmp`` (the default name goes with beam.op2 when the OP2 is named directly)."""
    d = {"units": {"length": length, "mass": mass}, "bdf": "beam.bdf",
         "points": {"tip": 101, "mid": {"grid": 105, "axes": ["x", "y", "z", "rx", "ry", "rz"]},
                    "root": {"grid": 109, "position_m": [2.0, 0.3, 0.0]},
                    "s_gbx": {"grid": 103, "axial": AXIAL.tolist()}},
         "damping": {"ratio": ZETA},
         "rigid_body": {"threshold_hz": 0.1, "station_keeping_hz": SK_HZ, "damping_per_s": RIGID_C}}
    d.update(extra)
    p = tmp / fname
    p.write_text(yaml.safe_dump(d, sort_keys=False))
    return p


def dof_rows(ref_shapes: np.ndarray) -> tuple[list[str], np.ndarray]:
    """The map's DOFs and their rows [dofs x modes] from nodal shapes [modes x grids x 6]."""
    g = {x: IDS.index(x) for x in IDS}
    rows, names = [], []
    for nm, grid, axes in (("tip", 101, "x y z"), ("mid", 105, "x y z rx ry rz"), ("root", 109, "x y z")):
        for a in axes.split():
            rows.append(ref_shapes[:, g[grid], fe.AXES.index(a)])
            names.append(f"{nm}.{a}")
    rows.append(ref_shapes[:, g[103], :3] @ AXIAL)
    names.append("s_gbx.axial")
    return names, np.vstack(rows)


def modal_sum(Phi: np.ndarray, lam: np.ndarray, zeta: np.ndarray, freqs: np.ndarray) -> np.ndarray:
    """Displacement receptance [f x dofs x dofs] by the modal sum, rigid modes with the station-keeping spring."""
    f = np.sqrt(np.maximum(lam, 0)) / (2 * np.pi)
    rigid = f < 0.1
    w2 = np.where(rigid, (2 * np.pi * SK_HZ) ** 2, (2 * np.pi * f) ** 2)
    d = np.where(rigid, RIGID_C, 2 * zeta * 2 * np.pi * f)
    w = 2 * np.pi * freqs
    den = w2[None, :] - w[:, None] ** 2 + 1j * w[:, None] * d[None, :]
    return np.einsum("ik,fk,jk->fij", Phi, 1.0 / den, Phi)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def model_receptance(model, names: list[str], freqs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    ins = [f"{n}:moment" if n.split(".")[1] in ("rx", "ry", "rz") else f"{n}:force" for n in names]
    G = model.freqresp(freqs)
    oi_d, oi_a, ii = model.output_index([f"{n}:disp" for n in names]), \
        model.output_index([f"{n}:acc" for n in names]), model.input_index(ins)
    return G[:, oi_d][:, :, ii], G[:, oi_a][:, :, ii]


# ----------------------------------------------------------------------------- accuracy

def test_modes_shapes_and_response_match_the_source(cases, source):
    case = cases("si")
    imp = import_op2(case["op2"], points_map(case["dir"]))
    m = imp.modes
    f_ref = np.sqrt(np.maximum(case["lam32"], 0)) / (2 * np.pi)
    assert np.max(np.abs(m.frequencies_hz - f_ref)) <= 1e-9 * f_ref.max()
    assert imp.provenance["rigid_modes"] == 6 and m.frequencies_hz.size == source["lam"].size
    assert imp.provenance["has_lama"] is True and imp.provenance["analysis_code"] == 2 and not imp.notes
    names, Phi_ref = dof_rows(case["ref_shapes"])
    assert list(m.dofs) == names
    assert rel(m.shapes, Phi_ref) <= 1e-9
    # frequency response of the imported ROM against the modal sum of the source as stored: 1e-9
    zeta = np.full(f_ref.size, ZETA)
    H = modal_sum(Phi_ref, case["lam32"], zeta, FREQS)
    Gd, Ga = model_receptance(imp.model, names, FREQS)
    for k in range(FREQS.size):
        assert rel(Gd[k], H[k]) <= 1e-9, (FREQS[k], rel(Gd[k], H[k]))
        assert rel(Ga[k], -(2 * np.pi * FREQS[k]) ** 2 * H[k]) <= 1e-9
    print(f"shapes {rel(m.shapes, Phi_ref):.2g}, receptance {max(rel(Gd[k], H[k]) for k in range(FREQS.size)):.2g} "
          "against the source as stored")
    # against the float64 FE model itself (direct solve, same damping): float32 storage accuracy
    frame = source["frame"]
    M, K = frame.M, frame.K
    lam, V = source["lam"], source["vec"]
    rig = np.sqrt(np.maximum(lam, 0)) / (2 * np.pi) < 0.1
    Mr, Me = M @ V[:, rig], M @ V[:, ~rig]
    we = np.sqrt(lam[~rig])
    Kt = K + Mr @ Mr.T * (2 * np.pi * SK_HZ) ** 2
    Ct = Mr @ Mr.T * RIGID_C + Me @ np.diag(2 * ZETA * we) @ Me.T
    nm = source["names"]
    fe_rows = []
    for nmx, grid, axes in (("tip", 101, "x y z"), ("mid", 105, "x y z rx ry rz"), ("root", 109, "x y z")):
        fe_rows += [frame.dof_row(nm[grid], a) for a in axes.split()]
    fe_rows.append(frame.dof_row(nm[103], AXIAL))
    Rw = np.vstack(fe_rows)
    worst = 0.0
    for k, fr in enumerate(FREQS):
        w = 2 * np.pi * fr
        Hfe = Rw @ np.linalg.solve(Kt - w**2 * M + 1j * w * Ct, Rw.T)
        worst = max(worst, rel(Gd[k], Hfe))
    print(f"receptance vs FE direct solve {worst:.2g}")
    assert worst <= 1e-6, worst  # measured 2.6e-8 (float32 storage)
    # positions and the rigid-body mass the modes carry (the units / normalisation check)
    assert np.allclose(m.positions_m["root"], case["xyz_m"][IDS.index(109)], atol=1e-9)
    mass, cg, _ = fe.mass_properties(frame)
    assert abs(imp.provenance["rigid_body_mass_kg"] / mass - 1) <= 1e-6  # measured 3e-8
    assert np.allclose(imp.provenance["rigid_body_cg_m"], cg + [0, 0.3, 0], atol=1e-6)


def test_units_mm_tonne_and_unnormalised_modes(cases, source):
    case = cases("mmt", length="mm", mass="t", norm_max=True)
    tmp_path = case["dir"]
    imp = import_op2(case["op2"], points_map(tmp_path, length="mm", mass="t"))
    names, Phi_ref = dof_rows(case["ref_shapes"])
    assert rel(imp.modes.shapes, Phi_ref) <= 1e-9
    assert imp.provenance["rescaled_to_unit_mass"] is True
    assert any("rescaled to unit generalised mass" in n for n in imp.notes)
    H = modal_sum(Phi_ref, case["lam32"], np.full(case["lam32"].size, ZETA), FREQS)
    Gd, _ = model_receptance(imp.model, names, FREQS)
    assert max(rel(Gd[k], H[k]) for k in range(FREQS.size)) <= 1e-9
    # the same beam as the SI import, to float32 accuracy
    mass, _, _ = fe.mass_properties(source["frame"])
    assert abs(imp.provenance["rigid_body_mass_kg"] / mass - 1) <= 1e-5
    assert np.allclose(imp.modes.positions_m["tip"], [0.0, 0.3, 0.0], atol=1e-9)
    # mass_normalisation: require refuses the same file
    with pytest.raises(ModelFileError, match="not mass-normalised"):
        import_op2(case["op2"], points_map(tmp_path, length="mm", mass="t", fname="req.yaml",
                                          mass_normalisation="require"))
    # units declared wrongly: the point position and the mass check name it
    with pytest.raises(ModelFileError, match=r"points\.root\.position_m .*units\.length = 'm'"):
        import_op2(case["op2"], points_map(tmp_path, length="m", mass="t", fname="m_t.yaml"))
    mass_map = points_map(tmp_path, length="mm", mass="kg", fname="mm_kg.yaml", checks={"mass_kg": float(mass)})
    mass_map_t = points_map(tmp_path, length="mm", mass="t", fname="mm_t.yaml", checks={"mass_kg": float(mass)})
    assert import_op2(case["op2"], mass_map_t).provenance["rigid_body_mass_kg"] == pytest.approx(mass, rel=1e-5)
    with pytest.raises(ModelFileError, match=r"rigid-body modes carry .* checks\.mass_kg"):
        import_op2(case["op2"], mass_map)
    # a BDF with WTMASS: the note says what units.mass then means
    (tmp_path / "wt.bdf").write_text(case["bdf"].read_text() + "PARAM,WTMASS,0.00259\n")
    wt = import_op2(case["op2"], points_map(tmp_path, length="mm", mass="t", fname="wt.yaml", bdf="wt.bdf"))
    assert wt.provenance["wtmass"] == pytest.approx(0.00259) and any("WTMASS = 0.00259" in n for n in wt.notes)


def test_an_op2_without_eigenvalue_table(cases, source):
    """pyNastran's plain OP2 writer leaves LAMA out: eigenvalues from the eigenvector table, a note, the mass check."""
    case = cases("nolama", lama=False)
    tmp_path = case["dir"]
    mass, _, _ = fe.mass_properties(source["frame"])
    imp = import_op2(case["op2"], points_map(tmp_path, checks={"mass_kg": float(mass), "mass_tolerance": 1e-4}))
    assert imp.provenance["has_lama"] is False and any("no eigenvalue table (LAMA)" in n for n in imp.notes)
    assert any("mode shapes read from the displacements of a real-eigenvalue analysis" in n for n in imp.notes)
    names, Phi_ref = dof_rows(case["ref_shapes"])
    assert rel(imp.modes.shapes, Phi_ref) <= 1e-9
    f_ref = np.sqrt(np.maximum(case["lam32"], 0)) / (2 * np.pi)
    assert np.max(np.abs(imp.modes.frequencies_hz - f_ref)) <= 1e-9 * f_ref.max()
    with pytest.raises(ModelFileError, match=r"no eigenvalue table \(LAMA\).*mass_normalisation is 'require'"):
        import_op2(case["op2"], points_map(tmp_path, fname="req.yaml", mass_normalisation="require"))


PER_AXIS = {"surge": 0.03, "sway": 0.1, "heave": 0.7, "roll": 2.5, "pitch": 0.8, "yaw": 0.4}


def test_per_axis_rigid_body_damping_as_the_demo(cases, source):
    """Rigid modes as the demo builds them (CG translations, principal rotations) with per-axis damping."""
    case = cases("si")
    imp = import_op2(case["op2"], points_map(case["dir"], fname="axes.yaml",
                                             rigid_body={"damping_per_s": PER_AXIS}))
    assert any("principal rigid motions" in n for n in imp.notes)
    frame = source["frame"]
    M, K, lam, V = frame.M, frame.K, source["lam"], source["vec"]
    mass, cg, J = fe.mass_properties(frame)
    evals, evecs = fe.principal_axes(J)
    assert np.allclose(imp.provenance["rigid_body_principal_moments_kgm2"], evals, rtol=1e-6)
    R = fe.rigid_body_modes(frame, cg)
    Phr = np.column_stack([R[:, :3] / np.sqrt(mass), (R[:, 3:] @ evecs) / np.sqrt(evals)])
    rig = np.sqrt(np.maximum(lam, 0)) / (2 * np.pi) < 0.1
    Mr, Me = M @ Phr, M @ V[:, ~rig]
    we = np.sqrt(lam[~rig])
    Kt = K + Mr @ Mr.T * (2 * np.pi * SK_HZ) ** 2
    Ct = Mr @ np.diag([PER_AXIS[k] for k in fe.RIGID_LABELS]) @ Mr.T + Me @ np.diag(2 * ZETA * we) @ Me.T
    nm = source["names"]
    rows = [frame.dof_row(nm[101], a) for a in "xyz"] + [frame.dof_row(nm[105], a) for a in fe.AXES]
    names = [f"tip.{a}" for a in "xyz"] + [f"mid.{a}" for a in fe.AXES]
    Rw = np.vstack(rows)
    Gd, _ = model_receptance(imp.model, names, FREQS)
    worst = 0.0
    for k, fr in enumerate(FREQS):
        w = 2 * np.pi * fr
        worst = max(worst, rel(Gd[k], Rw @ np.linalg.solve(Kt - w**2 * M + 1j * w * Ct, Rw.T)))
    print(f"per-axis rigid damping: receptance vs FE direct solve {worst:.2g}")
    # measured 6.8e-7: the beam's two bending inertias are 1 % apart, so the principal axes found
    # from float32 shapes carry the storage error amplified ~10x
    assert worst <= 5e-6, worst
    # per-axis damping needs the mass properties: not without the BDF's coordinates
    with pytest.raises(ModelFileError, match=r"damping_per_s per axis needs the rigid-body mass properties.*BDF"):
        import_op2(case["op2"], points_map(case["dir"], fname="axes_nobdf.yaml", bdf=None,
                                           rigid_body={"damping_per_s": PER_AXIS}))


def test_damping_curve_per_mode_and_truncation(cases):
    case = cases("si")
    f_ref = np.sqrt(np.maximum(case["lam32"], 0)) / (2 * np.pi)
    damping = {"curve": {"frequency_hz": [10.0, 500.0], "ratio": [0.01, 0.05]}, "per_mode": {8: 0.1}}
    imp = import_op2(case["op2"], points_map(case["dir"], fname="damp.yaml", damping=damping,
                                            modes={"max_frequency_hz": 400.0}))
    keep = f_ref <= 400.0
    assert imp.modes.frequencies_hz.size == int(keep.sum()) < f_ref.size
    z_ref = np.interp(f_ref[keep], [10.0, 500.0], [0.01, 0.05])
    z_ref[7] = 0.1
    el = f_ref[keep] >= 0.1
    assert np.allclose(imp.damping_ratios[el], z_ref[el], rtol=0, atol=1e-15)
    names, Phi_ref = dof_rows(case["ref_shapes"])
    H = modal_sum(Phi_ref[:, keep], case["lam32"][keep], z_ref, FREQS)
    Gd, _ = model_receptance(imp.model, names, FREQS)
    assert max(rel(Gd[k], H[k]) for k in range(FREQS.size)) <= 1e-9


# ----------------------------------------------------------------------------- files, CLI, errors

def test_cli_and_op2_named_directly(tmp_path, cases, capsys):
    case = cases("si")
    pm = points_map(case["dir"])
    out = tmp_path / "beam_rom.npz"
    assert main(["import-model", str(case["op2"]), "--points", str(pm), "--bdf", str(case["bdf"]),
                 "-o", str(out)]) == 0
    text = capsys.readouterr().out
    assert "wrote" in text and "6 rigid-body" in text and "root=grid 109" in text
    saved = load_model(out).model
    direct = load_model(case["op2"]).model  # the study file's way: <stem>.points.yaml next to the OP2
    ref = import_op2(case["op2"], pm).model
    for M in (saved, direct):
        assert M.inputs == ref.inputs and M.outputs == ref.outputs
        for k in "ABCD":
            assert np.array_equal(getattr(M, k), getattr(ref, k))
    side = yaml.safe_load(out.with_suffix(".yaml").read_text())
    assert side["provenance"]["format"] == "NASTRAN SOL 103 OP2" and side["provenance"]["subcase"] == 1
    assert np.allclose(side["provenance"]["point_positions_m"]["root"], [2.0, 0.3, 0.0], atol=1e-9)
    # the output may not be an input
    assert main(["import-model", str(case["op2"]), "--points", str(pm), "-o", str(case["dir"] / "beam.points.npz")]) == 2
    assert "would overwrite the input --points" in capsys.readouterr().err


def test_non_sol103_malformed_missing_grid_and_missing_tool(tmp_path, source, cases, monkeypatch, capsys):
    static = tmp_path / "static"
    static.mkdir()
    case = write_case(static, source, kind="static")
    with pytest.raises(ModelFileError, match=r"beam\.op2: not a SOL 103 normal-modes result: .*displacements "
                                             r"\(subcase 1, analysis_code 1: statics\)"):
        import_op2(case["op2"], points_map(static))
    good_dir = tmp_path
    good = cases("si")["op2"]
    pm = points_map(cases("si")["dir"], fname="errors.yaml")
    bad = good_dir / "garbage.op2"
    bad.write_bytes(bytes(range(256)) * 40)
    with pytest.raises(ModelFileError, match=r"garbage\.op2: cannot read it as an OP2 file"):
        import_op2(bad, pm)
    cut = good_dir / "cut.op2"
    cut.write_bytes(good.read_bytes()[: good.stat().st_size // 2])
    with pytest.raises(ModelFileError, match=r"cut\.op2: "):
        import_op2(cut, pm)
    # a grid that is not in the file is named with the point it stands for
    d = yaml.safe_load(pm.read_text())
    d["points"]["nose"] = 999
    pm.write_text(yaml.safe_dump(d))
    with pytest.raises(ModelFileError, match=r"grid\(s\) 999 not in the eigenvectors .*points\.nose = grid 999"):
        import_op2(good, pm)
    # an OP2 named without its points map
    lone = tmp_path / "lone.op2"
    lone.write_bytes(good.read_bytes())
    assert main(["import-model", str(lone), "--points", str(tmp_path / "nope.yaml"), "-o", str(tmp_path / "x.npz")]) == 2
    line = capsys.readouterr().err
    assert "nope.yaml" in line and line.count("\n") == 1
    with pytest.raises(ModelFileError, match=r"lone\.op2: an OP2 needs its points map.*lone\.points\.yaml"):
        load_model(lone)
    monkeypatch.setenv("HEMS_VIBRATION_NASTRAN_PYTHON", str(tmp_path / "no" / "python"))
    with pytest.raises(ModelFileError, match=r"needs the NASTRAN tool venv.*make setup"):
        import_op2(good, points_map(cases("si")["dir"], fname="errors.yaml"))


def test_points_map_errors_name_the_field(tmp_path):
    cases = [({"points": {"a": 1}, "damping": {"ratio": 0.02}}, "units: is missing"),
             ({"units": {"length": "furlong", "mass": "kg"}, "points": {"a": 1}, "damping": {"ratio": 0.02}},
              "units.length: must be one of"),
             ({"units": {"length": "m", "mass": "kg"}, "points": {"a": 1}}, "damping: is missing"),
             ({"units": {"length": "m", "mass": "kg"}, "points": {"a": -3}, "damping": {"ratio": 0.02}},
              "points.a: must be a NASTRAN grid id"),
             ({"units": {"length": "m", "mass": "kg"}, "points": {"a": {"grid": 1, "axes": ["q"]}},
               "damping": {"ratio": 0.02}}, "points.a.axes"),
             ({"units": {"length": "m", "mass": "kg"}, "points": {"a": 1}, "damping": {"ratio": 0.02},
               "dampnig": 1}, "did you mean 'damping'"),
             ({"units": {"length": "m", "mass": "kg"}, "points": {"a": 1}, "damping": {"ratio": 1.5}},
              "damping.ratio: must be < 1")]
    from hems_vibration.vehicle.nastran import load_points_map

    for k, (d, msg) in enumerate(cases):
        p = tmp_path / f"map{k}.yaml"
        p.write_text(yaml.safe_dump(d))
        with pytest.raises(ModelFileError) as ei:
            load_points_map(p)
        assert str(p) in str(ei.value) and msg in str(ei.value), str(ei.value)


def test_a_study_file_ranks_on_an_op2_of_the_demo_airframe(tmp_path, capsys):
    """The demo helicopter's FE airframe as a SOL 103 OP2: a study names the OP2 as its vehicle file."""
    from hems_vibration.vehicle.demo_helicopter import load_demo_helicopter

    heli = load_demo_helicopter()
    frame = heli.fe.frame
    lam, vec = scipy.linalg.eigh(frame.K, frame.M)
    nodes = [p.node for p in heli.points] + ["hub"]
    ids = [1001 + k for k in range(len(nodes))]
    data = np.stack([np.stack([frame.node_rows(n) @ vec[:, k] for n in nodes]) for k in range(lam.size)])
    xyz = np.array([frame.position(n) for n in nodes])
    run_writer(tmp_path / "heli", "modes", ids, xyz, np.zeros(len(ids), int), [], data, lam, np.ones(lam.size))
    pts: dict = {p.label: ids[k] for k, p in enumerate(heli.points)}
    pts["hub"] = {"grid": ids[-1], "axes": ["x", "y", "z", "rx", "ry", "rz"]}
    cfg = yaml.safe_load(Path(heli.config_path).read_text())["rom"]
    (tmp_path / "heli.points.yaml").write_text(yaml.safe_dump({
        "units": {"length": "m", "mass": "kg"}, "bdf": "heli.bdf", "points": pts,
        "damping": {"ratio": cfg["modal_damping_ratio"]}, "modes": {"max_frequency_hz": cfg["max_frequency_hz"]},
        "rigid_body": {"station_keeping_hz": cfg["station_keeping_hz"],
                       "damping_per_s": cfg["rigid_body_damping_per_s"]},
        "checks": {"mass_kg": float(heli.fe.mass_kg), "mass_tolerance": 1e-4}}))
    vm = load_model(tmp_path / "heli.op2")
    assert vm.provenance["rigid_body_mass_kg"] == pytest.approx(heli.fe.mass_kg, rel=1e-6)
    assert np.allclose(vm.provenance["rigid_body_cg_m"], heli.fe.cg_m, atol=1e-6)
    G = vm.model
    assert {"hub.fz", "3L.z:force"} <= set(G.inputs) and "5L.z:acc" in G.outputs
    # the demo's own ROM without residual vectors (same modes, damping, rigid-body treatment): float32 accuracy
    demo = load_demo_helicopter(residual_vectors=False).rom
    ins = [n for n in G.inputs if n in demo.inputs]
    outs = [n for n in G.outputs if n in demo.outputs]
    assert len(ins) == 36 and len(outs) == 99
    f = np.array([0.02, 1.0, 6.6, 20.0, 25.0, 40.0])
    A = G.freqresp(f)[:, G.output_index(outs)][:, :, G.input_index(ins)]
    B = demo.freqresp(f)[:, demo.output_index(outs)][:, :, demo.input_index(ins)]
    kinds = np.array([o.rsplit(":", 1)[1] for o in outs])
    worst = 0.0
    for kind in ("disp", "vel", "acc"):
        k = kinds == kind
        for j in range(f.size):
            worst = max(worst, rel(A[j][k], B[j][k]))
    print(f"demo airframe OP2 vs the demo's ROM without residual vectors: {worst:.2g}")
    assert worst <= 1e-5, worst
    root = Path(__file__).resolve().parents[1]
    demo = root / "config" / "cabin" / "demo_cabin.yaml"
    doc = yaml.safe_load(demo.read_text())
    for s in doc["cabin"]["subjects"]:
        s["model"] = str((demo.parent / s["model"]).resolve())
    doc["vehicle"] = {"file": "heli.op2", "tow_kg": 6500, "nb_rev_hz": 25.0}
    doc["plants"] = [{"id": "nominal"}]
    doc["costs"] = str((demo.parent / doc["costs"]).resolve())
    study = tmp_path / "study.yaml"
    study.write_text(yaml.safe_dump(doc))
    assert main(["rank", "--config", str(study), "--executor", "serial", "--phase-samples", "0", "--costs", "equal",
                 "--json", str(tmp_path / "r.json"), "--quiet"]) == 0, capsys.readouterr().err
    r = json.loads((tmp_path / "r.json").read_text())["rankings"]
    assert len(r) == 1 and len(r[0]["layouts"]) == 8
