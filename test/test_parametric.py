"""Parametric vehicle models (hems_vibration.vehicle.parametric) and the demo helicopter family.

References: an analytic modal family whose modal data are bilinear in the two
parameters (multilinear interpolation must reproduce it exactly), fed to the
family the way an eigen-solver delivers modes (sorted by frequency, random
signs, a crossing); the demo family against a ROM and the full FE model
built directly at an off-grid gross weight.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace
from hems_vibration.vehicle.modal import modal_state_space
from hems_vibration.vehicle.parametric import (ModalROM, Parameter, ParametricModel, load_parametric,
                                               modal_rom_from_state_space, save_parametric)

KINDS = ("disp", "disp", "vel", "vel", "acc", "acc")
OUTS = ("p1.z:disp", "p2.z:disp", "p1.z:vel", "p2.z:vel", "p1.z:acc", "p2.z:acc")
OUNITS = ("m", "m", "m/s", "m/s", "m/s^2", "m/s^2")
INS = ("hub.fz", "hub.fx")
P_GRID = (0.0, 1.0, 2.0)
Q_GRID = (0.0, 1.0)
F0_HZ = np.array([3.0, 7.0, 12.0])


def analytic(p: float, q: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Modal data bilinear in (p, q): omega^2, damping rate, Bq [3x2], Co [6x3] (consistent mode order).

    Mode 1 stiffens and mode 2 softens with p: they cross between p = 1 and 2.
    """
    w20 = (2 * np.pi * F0_HZ) ** 2
    w2 = w20 * np.array([1 + 2.0 * p + 0.1 * q, 1 - 0.2 * p + 0.05 * p * q, 1 + 0.1 * p + 0.1 * q])
    dr = 2 * 0.02 * np.sqrt(w20) * (1 + 0.05 * p + 0.02 * q)
    rng = np.random.default_rng(7)
    base_o = np.linalg.qr(rng.standard_normal((6, 3)))[0]
    base_i = np.linalg.qr(rng.standard_normal((3, 2)))[0] * 0.5
    d1, d2, d3 = (0.05 * rng.standard_normal((6, 3)) for _ in range(3))
    e1, e2, e3 = (0.03 * rng.standard_normal((3, 2)) for _ in range(3))
    Co = base_o + p * d1 + q * d2 + p * q * d3
    Bq = base_i + 0.5 * np.eye(3, 2) + p * e1 + q * e2 + p * q * e3
    return w2, dr, Bq, Co


def analytic_ss(p: float, q: float) -> StateSpace:
    w2, dr, Bq, Co = analytic(p, q)
    return modal_state_space(w2, dr, Bq, Co, KINDS, INS, ("N", "N"), OUTS, OUNITS, name="analytic")


def as_solver_delivers(p: float, q: float, seed: int) -> StateSpace:
    """The analytic model with modes sorted by frequency and random signs (a similarity transform)."""
    ss = analytic_ss(p, q)
    w2 = analytic(p, q)[0]
    order = np.argsort(w2)
    signs = np.random.default_rng(seed).choice([-1.0, 1.0], size=3)
    n = 3
    Ps = np.zeros((n, n))
    Ps[np.arange(n), order] = signs
    T = np.block([[Ps, np.zeros((n, n))], [np.zeros((n, n)), Ps]])   # x' = T x, T orthogonal
    return StateSpace(T @ ss.A @ T.T, T @ ss.B, ss.C @ T.T, ss.D, inputs=ss.inputs, outputs=ss.outputs,
                      input_units=ss.input_units, output_units=ss.output_units, name=f"grid {p},{q}")


def params() -> list[Parameter]:
    return [Parameter("advance_ratio", "1", P_GRID), Parameter("rotor_speed_rpm", "rpm", Q_GRID)]


def family(models: dict | None = None) -> ParametricModel:
    if models is None:
        models = {(i, j): as_solver_delivers(p, q, 10 * i + j)
                  for i, p in enumerate(P_GRID) for j, q in enumerate(Q_GRID)}
    return ParametricModel.from_models(params(), models, name="analytic_family", reference=(0, 0))


def freqs() -> np.ndarray:
    return np.linspace(0.5, 20.0, 60)


def rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / np.abs(b).max())


def test_crossing_is_real_and_solver_order_differs():
    # guard: the input models really are reordered at p = 2 (else the tracking test proves nothing)
    assert np.argsort(analytic(2.0, 0.0)[0]).tolist() != [0, 1, 2]
    assert np.argsort(analytic(0.0, 0.0)[0]).tolist() == [0, 1, 2]


def test_grid_points_equal_the_input_models():
    fam = family()
    for i, p in enumerate(P_GRID):
        for j, q in enumerate(Q_GRID):
            src = as_solver_delivers(p, q, 10 * i + j)
            got = fam.model_at({"advance_ratio": p, "rotor_speed_rpm": q})
            # same transfer function as the model given for that grid point ...
            assert rel(got.freqresp(freqs()), src.freqresp(freqs())) < 1e-12
            # ... and, in the tracked coordinates, the analytic model's matrices themselves
            want = analytic_ss(p, q)
            ref_signs = np.random.default_rng(0).choice([-1.0, 1.0], size=3)   # the reference's (seed 0)
            T = np.diag(np.concatenate([ref_signs, ref_signs]))
            for a, b in ((got.A, T @ want.A @ T), (got.B, T @ want.B), (got.C, want.C @ T), (got.D, want.D)):
                assert np.abs(a - b).max() <= 1e-12 * np.abs(b).max()


def test_between_grid_points_reproduces_the_bilinear_reference():
    fam = family()
    for p, q in ((0.5, 0.3), (1.7, 0.9), (1.25, 0.0), (2.0, 0.5)):
        got = fam.model_at({"advance_ratio": p, "rotor_speed_rpm": q}).freqresp(freqs())
        want = analytic_ss(p, q).freqresp(freqs())
        assert rel(got, want) < 1e-11, (p, q)


def test_tracking_survives_sign_flip_and_mode_swap():
    clean = {(i, j): analytic_ss(p, q) for i, p in enumerate(P_GRID) for j, q in enumerate(Q_GRID)}
    fam0 = family(clean)
    # tamper with (1, 1): swap modes 1 and 3, flip the sign of mode 2
    ss = clean[(1, 1)]
    Ps = np.array([[0, 0, 1], [0, -1, 0], [1, 0, 0]], dtype=float)
    T = np.block([[Ps, np.zeros((3, 3))], [np.zeros((3, 3)), Ps]])
    tampered = dict(clean)
    tampered[(1, 1)] = StateSpace(T @ ss.A @ T.T, T @ ss.B, ss.C @ T.T, ss.D, inputs=ss.inputs, outputs=ss.outputs,
                                  input_units=ss.input_units, output_units=ss.output_units)
    fam1 = family(tampered)
    for name in ("omega2", "damping_rate", "input_shapes", "output_shapes"):
        a, b = getattr(fam0, name), getattr(fam1, name)
        assert np.abs(a - b).max() <= 1e-12 * np.abs(a).max(), name
    assert np.all(fam1.tracking_mac > 0.9)


def test_out_of_grid_and_bad_conditions_are_errors():
    fam = family()
    with pytest.raises(InputError, match=r"advance_ratio = 2\.5 1 is outside the grid range \[0, 2\]"):
        fam.model_at({"advance_ratio": 2.5, "rotor_speed_rpm": 0.5})
    with pytest.raises(InputError, match=r"rotor_speed_rpm = -0\.1 rpm is outside the grid range \[0, 1\] rpm"):
        fam.model_at({"advance_ratio": 1.0, "rotor_speed_rpm": -0.1})
    with pytest.raises(InputError, match="'rotor_speed_rpm' .* is missing"):
        fam.model_at({"advance_ratio": 1.0})
    with pytest.raises(InputError, match="unknown parameter.*'weight'"):
        fam.model_at({"advance_ratio": 1.0, "rotor_speed_rpm": 0.0, "weight": 1.0})
    with pytest.raises(InputError, match="strictly increasing"):
        Parameter("x", "1", (0.0, 0.0))


def test_tracking_failure_names_grid_point_and_mode():
    models = {(i, j): analytic_ss(p, q) for i, p in enumerate(P_GRID) for j, q in enumerate(Q_GRID)}
    w2, dr, Bq, Co = analytic(2.0, 1.0)
    rng = np.random.default_rng(1)
    models[(2, 1)] = modal_state_space(w2, dr, rng.standard_normal(Bq.shape), rng.standard_normal(Co.shape),
                                       KINDS, INS, ("N", "N"), OUTS, OUNITS)
    with pytest.raises(InputError, match=r"mode \d of grid point \(2, 1\) matches its neighbour's only with MAC"):
        family(models)


def test_not_a_modal_model_is_an_error():
    ss = analytic_ss(0.0, 0.0)
    A = ss.A.copy()
    A[0, 1] = 0.3
    bad = StateSpace(A, ss.B, ss.C, ss.D, inputs=ss.inputs, outputs=ss.outputs, input_units=ss.input_units,
                     output_units=ss.output_units, name="bad")
    with pytest.raises(InputError, match="'bad': A is not of the modal form"):
        modal_rom_from_state_space(bad)
    rom = modal_rom_from_state_space(ss)
    assert rom.output_kinds == KINDS
    assert isinstance(rom, ModalROM)


def test_save_load_round_trip_is_exact(tmp_path):
    fam = family()
    npz, side = save_parametric(tmp_path / "fam.npz", fam)
    assert side.is_file()
    back = load_parametric(npz)
    for name in ("omega2", "damping_rate", "input_shapes", "output_shapes", "tracking_mac"):
        assert np.array_equal(getattr(back, name), getattr(fam, name)), name
    assert back.parameters == fam.parameters
    assert (back.inputs, back.outputs, back.output_kinds, back.input_units, back.output_units) == \
        (fam.inputs, fam.outputs, fam.output_kinds, fam.input_units, fam.output_units)
    c = {"advance_ratio": 1.3, "rotor_speed_rpm": 0.4}
    a, b = fam.model_at(c), back.model_at(c)
    assert all(np.array_equal(x, y) for x, y in ((a.A, b.A), (a.B, b.B), (a.C, b.C), (a.D, b.D)))
    with pytest.raises(InputError, match="already exists"):
        save_parametric(tmp_path / "fam.npz", fam)
    # a sidecar that does not belong to its arrays is rejected
    save_parametric(tmp_path / "other.npz", dataclasses.replace(fam, omega2=fam.omega2 * 1.01))
    (tmp_path / "fam.yaml").write_text((tmp_path / "other.yaml").read_text())
    with pytest.raises(InputError, match="sha256 does not match"):
        load_parametric(tmp_path / "fam.npz")


# --------------------------------------------------------------------------- the demo helicopter family

@pytest.fixture(scope="module")
def demo():
    from hems_vibration.vehicle.demo_family import build_demo_family, demo_variant

    fam = build_demo_family()
    direct = demo_variant(6000.0, fam.config)          # off-grid, built from the FE at that weight
    return fam, direct


FLOOR_ACC = [f"{r}{s}.{ax}:acc" for r in "12345" for s in "LR" for ax in "xyz"]
HUB_F = ["hub.fx", "hub.fy", "hub.fz"]


def test_demo_reference_point_is_the_shipped_model(demo):
    from hems_vibration.vehicle.demo_helicopter import load_demo_helicopter

    fam, _ = demo
    shipped = load_demo_helicopter().rom
    got = fam.rom.model_at({"gross_weight_kg": 6500.0})
    for a, b in ((got.A, shipped.A), (got.B, shipped.B), (got.C, shipped.C), (got.D, shipped.D)):
        assert np.abs(a - b).max() <= 1e-12 * max(np.abs(b).max(), 1.0)
    # the modes that matter at Nb/rev are tracked cleanly across the whole weight range
    mac = fam.rom.tracking_mac.min(axis=0)
    freqs = fam.mode_frequencies_hz[-1]
    assert np.all(mac[(freqs > 1.0) & (freqs < 28.0)] > 0.95)


def test_demo_grid_points_equal_the_built_models(demo):
    fam, _ = demo
    f = np.linspace(5.0, 50.0, 46)
    for w, built in zip(fam.config.grid_kg, fam.grid_roms):
        got = fam.rom.model_at({"gross_weight_kg": w}).freqresp(f)
        assert rel(got, built.freqresp(f)) < 1e-12, w


def test_demo_between_grid_points_matches_direct_build(demo):
    """Interpolated (6000 kg, between 5900 and 6100) vs ROM and FE built at 6000 kg.

    Stated tolerance: 3 % of the largest floor-acceleration/hub-force response
    at each frequency over 20-30 Hz (Nb/rev +-3 % and beyond); measured 1.7 %.
    The nearest grid point alone is off by up to 16 %, so the test tells
    interpolation from no interpolation.
    """
    fam, direct = demo
    f = np.linspace(20.0, 30.0, 41)
    got = fam.rom.model_at({"gross_weight_kg": 6000.0}).select(FLOOR_ACC, HUB_F).freqresp(f)
    rom = direct.rom.select(FLOOR_ACC, HUB_F).freqresp(f)
    full = direct.fe.direct_freqresp(f, FLOOR_ACC, HUB_F)
    near = fam.rom.model_at({"gross_weight_kg": 5900.0}).select(FLOOR_ACC, HUB_F).freqresp(f)

    def err(a, b):
        return np.abs(a - b).max(axis=(1, 2)) / np.abs(b).max(axis=(1, 2))

    assert err(rom, full).max() < 1e-3            # the direct ROM is the FE model (residual vectors)
    assert err(got, rom).max() < 0.03
    assert err(got, full).max() < 0.03
    assert err(near, full).max() > 0.05


def test_demo_hub_load_schedule_shape_and_table5(demo):
    from hems_vibration.vehicle.sources import table5_hub_loads

    fam, _ = demo
    v = np.linspace(0.0, fam.vne_m_s, 801)
    a = fam.hub_load_fraction(v)
    assert a[0] == pytest.approx(0.30)
    peak = v[(v > 5) & (v < 35)][np.argmax(a[(v > 5) & (v < 35)])]
    assert 15.0 <= peak <= 25.0 and a.max() <= 1.0
    bucket = v[(v > peak) & (v < fam.vne_m_s)][np.argmin(a[(v > peak) & (v < fam.vne_m_s)])]
    assert 40.0 <= bucket <= 55.0
    assert np.all(np.diff(a[v >= bucket]) >= 0)                # rising towards VNE
    c = fam.at(fam.vne_m_s, 300.0, 6500.0)
    t5 = table5_hub_loads(6500.0, 25.0)
    assert np.array_equal(c.hub_loads.phasors, t5.phasors) and c.hub_loads.nb_rev_hz == 25.0
    c = fam.at(20.0, 309.0, 5900.0)
    assert c.hub_loads.nb_rev_hz == pytest.approx(5 * 309.0 / 60)
    assert np.allclose(np.abs(c.hub_loads.phasors), np.abs(t5.phasors) * 5900.0 / 6500.0 * c.load_fraction)
    with pytest.raises(InputError, match=r"rotor_speed_rpm = 310 rpm is outside the range \[291, 309\] rpm"):
        fam.at(20.0, 310.0, 6000.0)
    with pytest.raises(InputError, match=r"airspeed_m_s = 81 m/s is outside the range \[0, 80\] m/s"):
        fam.at(81.0, 300.0, 6000.0)
    with pytest.raises(InputError, match=r"gross_weight_kg = 6600 kg is outside the grid range \[5700, 6500\] kg"):
        fam.at(20.0, 300.0, 6600.0)


def test_demo_family_config_errors_name_file_and_field(tmp_path):
    import yaml

    from hems_vibration.vehicle.demo_family import build_demo_family, default_family_path, read_family_config

    src = default_family_path()
    data = yaml.safe_load(src.read_text())
    data["base"] = str(src.with_name("demo_helicopter.yaml"))

    def write(mod) -> str:
        d = yaml.safe_load(yaml.safe_dump(data))
        mod(d)
        p = tmp_path / "fam.yaml"
        p.write_text(yaml.safe_dump(d))
        return str(p)

    with pytest.raises(InputError, match=r"fam\.yaml: field 'airspeed\.schedule\[2\]\[1\]' = 1\.2 exceeds 1"):
        read_family_config(write(lambda d: d["airspeed"]["schedule"][2].__setitem__(1, 1.2)))
    with pytest.raises(InputError, match=r"'gross_weight\.grid_kg' must be strictly increasing"):
        read_family_config(write(lambda d: d["gross_weight"].__setitem__("grid_kg", [6000.0, 5900.0])))
    with pytest.raises(InputError, match=r"6600 kg exceeds the base tow_kg 6500 kg"):
        build_demo_family(write(lambda d: d["gross_weight"].__setitem__("grid_kg", [6000.0, 6600.0])))
    with pytest.raises(InputError, match=r"airspeeds must increase from 0 \(hover\) to vne_m_s"):
        read_family_config(write(lambda d: d["airspeed"].__setitem__("vne_m_s", 90.0)))
