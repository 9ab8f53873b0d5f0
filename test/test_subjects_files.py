"""Subject parameter files and user elements: validation errors name file and parameter."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from hems_vibration.errors import InputError
from hems_vibration.subjects import element_from_file, impedance, seated_occupant, transmissibility, user_element
from hems_vibration.subjects.absorber import absorber_from_file
from hems_vibration.subjects.recumbent import recumbent_patient

CFG = Path(__file__).resolve().parents[1] / "config" / "subjects"


def _write(tmp_path: Path, name: str, data: dict) -> Path:
    p = tmp_path / name
    p.write_text(yaml.safe_dump(data))
    return p


def _seated(**changes) -> dict:
    d = yaml.safe_load((CFG / "seated.yaml").read_text())
    for k, v in changes.items():
        if v is None:
            del d["parameters"][k]
        else:
            d["parameters"][k] = v
    return d


@pytest.mark.parametrize(
    "changes, match",
    [
        (dict(m2={"value": -5.5, "unit": "kg"}), r"'m2'.*negative"),
        (dict(k4=None), r"missing parameter 'k4'"),
        (dict(k1={"value": 49.3, "unit": "kg"}), r"'k1'.*unit 'kg' is not a stiffness unit"),
        (dict(c1={"value": "lots", "unit": "N s/m"}), r"'c1'.*not a number"),
        (dict(m_s=13.57), r"'m_s'.*expected \{value"),
        (dict(k_cu={"value": 0.0, "unit": "N/m"}), r"'k_cu'.*must be > 0"),
        (dict(m9={"value": 1.0, "unit": "kg"}), r"unknown parameter 'm9'"),
    ],
)
def test_bad_parameters_name_file_and_parameter(tmp_path, changes, match):
    path = _write(tmp_path, "bad_seat.yaml", _seated(**changes))
    with pytest.raises(InputError, match=match) as exc:
        seated_occupant("pilot1", "1L.z", params=path)
    assert "bad_seat.yaml" in str(exc.value)


def test_units_are_converted(tmp_path):
    d = _seated(k1={"value": 49.3416, "unit": "kN/m"}, m1={"value": 36000.0, "unit": "g"})
    a = seated_occupant("a", "1L.z", params=_write(tmp_path, "s.yaml", d))
    b = seated_occupant("b", "1L.z")
    np.testing.assert_allclose(impedance(a, [5.0]), impedance(b, [5.0]), rtol=1e-12)


def test_wrong_model_and_missing_file(tmp_path):
    d = _seated()
    d["model"] = "rigid_equipment"
    with pytest.raises(InputError, match="model is 'rigid_equipment'"):
        seated_occupant("a", "1L.z", params=_write(tmp_path, "s.yaml", d))
    with pytest.raises(InputError, match="no such subject parameter file"):
        seated_occupant("a", "1L.z", params=tmp_path / "nope.yaml")
    with pytest.raises(InputError, match="exactly one attachment DOF"):
        seated_occupant("a", ("1L.z", "1R.z"))


def test_patient_element_count_must_be_whole(tmp_path):
    d = yaml.safe_load((CFG / "patient.yaml").read_text())
    d["parameters"]["n_elements"] = {"value": 2.5, "unit": "1"}
    with pytest.raises(InputError, match=r"'n_elements'.*whole number"):
        recumbent_patient("p", ("3L.z", "3R.z"), params=_write(tmp_path, "p.yaml", d))
    e = recumbent_patient("p", ("3L.z", "3R.z"), n_elements=4)
    assert "4 beam elements" in e.description


def test_factory_dispatches_on_model_key(tmp_path):
    e = element_from_file(CFG / "equipment.yaml", "equipment1", "equipment", ("3L.z", "4L.z"),
                          [(0.0, 0.9, 0.0), (-0.75, 0.9, 0.0)])
    assert e.rating_spec[0].output == "cg.z:acc"
    with pytest.raises(InputError, match="strut stiffness"):
        element_from_file(CFG / "absorber.yaml", "a", "absorber", ("s_gbx.axial", "s_af.axial"))
    a = absorber_from_file(CFG / "absorber.yaml", element_id="absorber_strut2", gbx_dof="strut2_gbx.axial",
                           af_dof="strut2_af.axial", strut_stiffness=2.1e7)
    assert a.element_id == "absorber_strut2" and a.rating is None


# ---------------------------------------------------------------------- user elements
M_U, K_U, C_U = 20.0, 8.0e4, 120.0


def _user_mats():
    # one mass on a spring-damper to the floor: x = [z, v]; force on floor side
    A = [[0.0, 1.0], [-K_U / M_U, -C_U / M_U]]
    B = [[0.0, 0.0], [K_U / M_U, C_U / M_U]]
    C = [[-K_U, -C_U]]
    D = [[K_U, C_U]]
    return A, B, C, D


def _analytic(f):
    s = 2j * np.pi * np.asarray(f)
    kc = K_U + C_U * s
    return kc * M_U * s**2 / (M_U * s**2 + kc), kc / (M_U * s**2 + kc)


def test_user_element_yaml(tmp_path):
    A, B, C, D = _user_mats()
    data = {
        "model": "user_state_space", "role": "crew", "dofs": ["p.z"],
        "ks": {"A": A, "B": B, "C": C, "D": D, "inputs": ["p.z:disp", "p.z:vel"], "outputs": ["p.z:force"]},
        "rating": {"A": A, "B": [[0.0], [K_U / M_U]], "C": [[1.0, 0.0]], "D": [[0.0]], "outputs": ["box.z:acc"]},
        "rating_spec": [{"output": "box.z:acc", "weighting": "band", "k": 1.0}],
    }
    path = _write(tmp_path, "user.yaml", data)
    e = user_element(path, "crate", dofs=("2R.z",))
    assert e.dofs == ("2R.z",) and e.ks.inputs == ("2R.z:disp", "2R.z:vel") and e.role == "crew"
    f = [1.0, 7.0, 25.0]
    Z, T = _analytic(f)
    np.testing.assert_allclose(impedance(e, f)[:, 0, 0], Z, rtol=1e-12)
    assert e.rating.outputs == ("box.z:acc",) and e.rating_spec[0].weighting == "band"
    via_factory = element_from_file(path, "crate", "crew", ("2R.z",))
    np.testing.assert_allclose(impedance(via_factory, f), impedance(e, f))


def test_user_element_npz(tmp_path):
    A, B, C, D = _user_mats()
    Ar = np.array(A)
    Br = np.array(A) @ np.array([[0.0], [C_U / M_U]]) + np.array([[0.0], [K_U / M_U]])  # acc-driven T
    path = tmp_path / "user.npz"
    np.savez(path, A=A, B=B, C=C, D=D, dofs=np.array(["p.z"]), rating_A=Ar, rating_B=Br,
             rating_C=np.array([[1.0, 0.0]]), rating_D=np.array([[0.0]]), rating_outputs=np.array(["m.z:acc"]),
             rating_weightings=np.array(["Wk"]), rating_k=np.array([1.0]))
    e = user_element(path, "u1", dofs=("4R.z",), role="crew")
    f = [0.5, 3.0, 25.0]
    Z, T = _analytic(f)
    np.testing.assert_allclose(impedance(e, f)[:, 0, 0], Z, rtol=1e-12)
    np.testing.assert_allclose(transmissibility(e, f)[:, 0, 0], T, rtol=1e-12)


def test_user_element_errors(tmp_path):
    A, B, C, D = _user_mats()
    bad_ports = {"dofs": ["p.z"], "ks": {"A": A, "B": B, "C": C, "D": D, "inputs": ["p.z:vel", "p.z:disp"]}}
    with pytest.raises(InputError, match=r"user.yaml: ks.inputs must be"):
        user_element(_write(tmp_path, "user.yaml", bad_ports), "u")
    bad_shape = {"dofs": ["p.z", "q.z"], "ks": {"A": A, "B": B, "C": C, "D": D}}
    with pytest.raises(InputError, match="user.yaml"):
        user_element(_write(tmp_path, "user.yaml", bad_shape), "u")
    with pytest.raises(InputError, match="placed on 2"):
        user_element(_write(tmp_path, "user.yaml", {"dofs": ["p.z"], "ks": {"A": A, "B": B, "C": C, "D": D}}),
                     "u", dofs=("a.z", "b.z"))
    with pytest.raises(InputError, match="missing array 'dofs'"):
        np.savez(tmp_path / "x.npz", A=A, B=B, C=C, D=D)
        user_element(tmp_path / "x.npz", "u")
