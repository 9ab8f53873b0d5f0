"""Vehicle model files: bit-exact save/load, MATLAB v5 and v7.3, modal data, and each malformed file."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.io
import yaml

from matlab_files import write_mat73
from hems_vibration.statespace import StateSpace, UnstableModelError
from hems_vibration.vehicle.demo_helicopter import load_demo_helicopter
from hems_vibration.vehicle.model_files import (ModelFileError, load_mat_model, load_modal_data, load_model,
                                                load_npz_model, modal_model, save_model)


def small_model(stable: bool = True) -> StateSpace:
    """Two-mode modal model with contract names."""
    w = np.array([2 * np.pi * 7.0, 2 * np.pi * 23.0])
    z = 0.02 if stable else -0.02
    A = np.block([[np.zeros((2, 2)), np.eye(2)], [-np.diag(w**2), -np.diag(2 * z * w)]])
    B = np.vstack([np.zeros((2, 2)), np.array([[0.3, -0.1], [0.2, 0.4]])])
    C = np.hstack([np.array([[0.3, 0.2], [-0.1, 0.4], [0.05, 0.07]]), np.zeros((3, 2))])
    D = np.zeros((3, 2))
    return StateSpace(A, B, C, D, inputs=("hub.fz", "3L.z:force"), outputs=("3L.z:disp", "3R.z:disp", "strut1:elongation"),
                      input_units=("N", "N"), output_units=("m", "m", "m"), name="small")


# ----------------------------------------------------------------- npz + sidecar

def test_demo_rom_round_trip_is_bit_exact(tmp_path):
    heli = load_demo_helicopter()
    npz, side = save_model(tmp_path / "demo", heli.rom, provenance={"config": heli.config_path},
                           flight_condition=heli.flight_condition)
    assert npz.name == "demo.npz" and side.name == "demo.yaml"
    back = load_model(npz)
    m = back.model
    for k in "ABCD":
        assert getattr(m, k).tobytes() == getattr(heli.rom, k).tobytes()
    assert m.inputs == heli.rom.inputs and m.outputs == heli.rom.outputs
    assert m.input_units == heli.rom.input_units and m.output_units == heli.rom.output_units
    assert m.name == heli.rom.name
    assert back.flight_condition["airspeed_kt"] == 120
    assert back.provenance["config"] == heli.config_path
    assert npz.stat().st_size < 5_000_000
    with pytest.raises(Exception, match="already exists"):
        save_model(tmp_path / "demo", heli.rom)


def _tamper(tmp_path, fn):
    npz, side = save_model(tmp_path / "m", small_model())
    meta = yaml.safe_load(side.read_text())
    arrays = dict(np.load(npz))
    fn(meta, arrays)
    with npz.open("wb") as fh:
        np.savez(fh, **arrays)
    meta["arrays"].pop("sha256", None)
    side.write_text(yaml.safe_dump(meta, sort_keys=False))
    return npz


@pytest.mark.parametrize("edit, message", [
    (lambda m, a: a.update(B=a["B"][:, :1]), r"matrix B has shape \(4, 1\), expected \(4, 2\)"),
    (lambda m, a: a.update(A=a["A"][:3]), "A must be square"),
    (lambda m, a: a.pop("D"), "matrix D is missing"),
    (lambda m, a: m["outputs"].pop(), r"matrix C has shape \(3, 4\), expected \(2, 4\)"),
    (lambda m, a: m["inputs"][1].update(name=""), "input name #1 is missing"),
    (lambda m, a: m["inputs"][1].pop("name"), r"inputs\[1\] has no 'name'"),
    (lambda m, a: m["outputs"][1].update(name="3L.z:disp"), "output name '3L.z:disp' appears more than once"),
    (lambda m, a: m["outputs"][0].pop("unit"), r"outputs\[0\] \('3L.z:disp'\) has no 'unit'"),
    (lambda m, a: a["C"].__setitem__((1, 0), np.nan), r"matrix C\[1, 0\] = nan is not finite"),
    (lambda m, a: a["A"].__setitem__((2, 0), np.inf), r"matrix A\[2, 0\] = inf is not finite"),
    (lambda m, a: a.update(A=small_model(stable=False).A), "unstable"),
    (lambda m, a: a.update(A=a["A"].astype(np.float32)), "dtype float32"),
    (lambda m, a: m.update(format="something/else"), "field 'format'"),
])
def test_malformed_npz_model_names_file_and_problem(tmp_path, edit, message):
    npz = _tamper(tmp_path, edit)
    with pytest.raises(ModelFileError, match=message) as exc:
        load_model(npz)
    assert str(npz.with_suffix("")) in str(exc.value)


def test_unstable_model_error_is_the_statespace_kind(tmp_path):
    npz = _tamper(tmp_path, lambda m, a: a.update(A=small_model(stable=False).A))
    with pytest.raises(ModelFileError):
        load_npz_model(npz)
    with pytest.raises(UnstableModelError):
        small_model(stable=False).check_stable()


def test_sidecar_of_another_model_and_missing_files(tmp_path):
    npz, side = save_model(tmp_path / "a", small_model())
    npz2, _ = save_model(tmp_path / "b", load_demo_helicopter().rom)
    side.write_text((tmp_path / "b.yaml").read_text())
    with pytest.raises(ModelFileError, match="sha256 does not match"):
        load_model(npz)
    (tmp_path / "b.yaml").unlink()
    with pytest.raises(ModelFileError, match="sidecar b.yaml"):
        load_npz_model(npz2)
    with pytest.raises(ModelFileError, match="no such model file"):
        load_model(tmp_path / "nothing.npz")
    with pytest.raises(ModelFileError, match="unknown model file type"):
        load_model(tmp_path / "model.txt")


# ----------------------------------------------------------------- MATLAB

def _mat_vars(m: StateSpace) -> dict:
    return {"A": m.A, "B": m.B, "C": m.C, "D": m.D, "InputName": list(m.inputs), "OutputName": list(m.outputs)}


def test_mat_v5_and_v73_give_the_same_model(tmp_path):
    m = small_model()
    v = _mat_vars(m)
    p5 = tmp_path / "m5.mat"
    scipy.io.savemat(p5, {**v, "InputName": np.array(v["InputName"], dtype=object),
                          "OutputName": np.array(v["OutputName"], dtype=object)})
    p73 = tmp_path / "m73.mat"
    write_mat73(p73, v)
    for p in (p5, p73):
        got = load_model(p).model
        for k in "ABCD":
            assert np.array_equal(getattr(got, k), getattr(m, k)), (p, k)
        assert got.inputs == m.inputs and got.outputs == m.outputs
        assert got.input_units == ("N", "N") and got.output_units == ("m", "m", "m")  # inferred from names
    # char-matrix names and explicit units (v5)
    p = tmp_path / "chars.mat"
    scipy.io.savemat(p, {"A": m.A, "B": m.B, "C": m.C, "D": m.D, "inputs": np.array(["hub.fz", "3L.z:force"]),
                         "outputs": np.array(["3L.z:disp", "3R.z:disp", "strut1:elongation"]),
                         "input_units": np.array(["N", "N"]), "output_units": np.array(["m", "m", "m"])})
    got = load_mat_model(p).model
    assert got.inputs == m.inputs and got.output_units == ("m", "m", "m")


@pytest.mark.parametrize("edit, message", [
    (lambda v: v.pop("C"), "variable C is missing"),
    (lambda v: v.pop("OutputName"), "the outputs names are missing"),
    (lambda v: v.update(B=v["B"][:3]), r"matrix B has shape \(3, 2\), expected \(4, 2\)"),
    (lambda v: v.update(InputName=["hub.fz"]), r"matrix B has shape \(4, 2\), expected \(4, 1\)"),
    (lambda v: v.update(D=np.full((3, 2), np.nan)), r"matrix D\[0, 0\] = nan is not finite"),
    (lambda v: v.update(A=small_model(stable=False).A), "unstable"),
    (lambda v: v.update(InputName=["hub.fz", "hub.fz"]), "input name 'hub.fz' appears more than once"),
    (lambda v: v.update(OutputName=["a", "b", "c"]), "no output units given and none implied by the name 'a'"),
])
@pytest.mark.parametrize("version", ["v5", "v7.3"])
def test_malformed_mat_files(tmp_path, edit, message, version):
    v = _mat_vars(small_model())
    edit(v)
    p = tmp_path / "bad.mat"
    if version == "v5":
        scipy.io.savemat(p, {k: (np.array(x, dtype=object) if isinstance(x, list) else x) for k, x in v.items()})
    else:
        write_mat73(p, v)
    with pytest.raises(ModelFileError, match=message) as exc:
        load_model(p)
    assert str(p) in str(exc.value)


def test_not_a_mat_file(tmp_path):
    p = tmp_path / "junk.mat"
    p.write_bytes(b"this is not MATLAB")
    with pytest.raises(ModelFileError, match="not a readable MATLAB"):
        load_model(p)


# ----------------------------------------------------------------- modal data

def _two_dof_modal():
    """Free-free 2-mass chain m1 - k - m2 (z), masses 2 and 3 kg, k = 6e4 N/m: exact modal data."""
    M = np.diag([2.0, 3.0])
    K = 6e4 * np.array([[1.0, -1.0], [-1.0, 1.0]])
    import scipy.linalg

    lam, V = scipy.linalg.eigh(K, M)
    lam[0] = 0.0
    return M, K, np.sqrt(lam) / (2 * np.pi), V


def test_modal_data_reproduces_the_physical_model(tmp_path):
    M, K, f, V = _two_dof_modal()
    zeta = 0.02
    np.savez(tmp_path / "modes.npz", frequencies_hz=f, damping_ratios=np.array([0.0, zeta]), mode_shapes=V,
             dofs=np.array(["3L.z", "hub.z"]))
    ss = load_model(tmp_path / "modes.npz").model
    assert "hub.fz" in ss.inputs and "3L.z:force" in ss.inputs and "3L.z:acc" in ss.outputs
    ss.check_stable()
    # direct solve with the same damping: C = M V diag(2 zeta w) V^T M (elastic), rigid as documented
    w_el = 2 * np.pi * f[1]
    w_sk = 2 * np.pi * 0.05
    Mr, Me = M @ V[:, :1], M @ V[:, 1:]
    Kt = K + w_sk**2 * Mr @ Mr.T
    C = 0.5 * Mr @ Mr.T + 2 * zeta * w_el * Me @ Me.T
    for fr in (3.0, 20.0, 60.0):
        w = 2 * np.pi * fr
        H = np.linalg.inv(Kt + 1j * w * C - w * w * M)
        G = ss.select(outputs=["3L.z:disp", "hub.z:disp"], inputs=["3L.z:force", "hub.fz"]).freqresp([fr])[0]
        assert np.allclose(G, H, rtol=1e-10, atol=1e-14)
    # same data as YAML
    doc = {"name": "chain", "frequencies_hz": f.tolist(), "damping_ratios": [0.0, zeta],
           "mode_shapes": {"3L.z": V[0].tolist(), "hub.z": V[1].tolist()}}
    (tmp_path / "modes.yaml").write_text(yaml.safe_dump(doc))
    ss2 = load_modal_data(tmp_path / "modes.yaml").model
    assert ss2.name == "chain"
    assert np.allclose(ss2.freqresp([20.0]), ss.freqresp([20.0]), rtol=1e-12)


def test_modal_strut_ports_give_elongation():
    Phi = np.array([[0.1, 0.3], [0.05, -0.2]])
    ss = modal_model([12.0, 30.0], 0.015, Phi, ["strut1_gbx.axial", "strut1_af.axial"])
    assert "strut1:elongation" in ss.outputs and "strut1_gbx.axial:force" in ss.inputs
    e, g, a = ss.output_index(["strut1:elongation", "strut1_gbx.axial:disp", "strut1_af.axial:disp"])
    assert np.allclose(ss.C[e], ss.C[g] - ss.C[a])


@pytest.mark.parametrize("kw, message", [
    (dict(frequencies_hz=[5.0, np.nan]), "frequencies_hz has 1 non-finite"),
    (dict(damping_ratios=[0.02, 0.0]), "damping ratio of mode 2"),
    (dict(damping_ratios=[0.02]), "1 damping ratios for 2 modes"),
    (dict(mode_shapes=np.ones((2, 3))), r"must be \[dofs x modes\]"),
    (dict(mode_shapes=np.ones((3, 2))), "2 dof names for 3 mode-shape rows"),
    (dict(dofs=["3L.q", "hub.z"]), "dof name '3L.q'"),
    (dict(dofs=["3L.z", "3L.z"]), "dof '3L.z' appears more than once"),
    (dict(frequencies_hz=[-1.0, 5.0]), "must be >= 0"),
])
def test_malformed_modal_data(tmp_path, kw, message):
    data = dict(frequencies_hz=[5.0, 20.0], damping_ratios=[0.02, 0.02], mode_shapes=np.eye(2),
                dofs=["3L.z", "hub.z"])
    data.update(kw)
    p = tmp_path / "bad_modes.npz"
    np.savez(p, **{k: np.asarray(v) for k, v in data.items()})
    with pytest.raises(ModelFileError, match=message) as exc:
        load_model(p)
    assert str(p) in str(exc.value)
    np.savez(p, frequencies_hz=[5.0])
    with pytest.raises(ModelFileError, match="array 'damping_ratios' is missing"):
        load_model(p)
