"""Demo helicopter: FE elements against beam theory, mass budget, ROM against the full FE model."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import scipy.linalg

from hems_vibration.errors import InputError
from hems_vibration.vehicle import frame_fe as fe
from hems_vibration.vehicle.demo_helicopter import (build_demo_helicopter, build_fe, demo_helicopter,
                                                    load_demo_helicopter, read_config)


@pytest.fixture(scope="module")
def heli():
    return load_demo_helicopter()


@pytest.fixture(scope="module")
def heli_no_resvec():
    return load_demo_helicopter(residual_vectors=False)


# ----------------------------------------------------------------- frame elements vs beam theory

def _cantilever(n: int = 16, L: float = 2.0):
    s = fe.Section(E=70e9, G=27e9, A=1e-3, Iy=2e-6, Iz=5e-6, J=3e-6, mass_per_m=3.0)
    d = np.array([1.0, 0.4, 0.3])
    d /= np.linalg.norm(d)  # skewed axis: exercises the rotation matrices
    nodes = {f"n{i}": tuple(i * L / n * d) for i in range(n + 1)}
    model = fe.assemble(nodes, [fe.Beam(f"n{i}", f"n{i + 1}", s) for i in range(n)])
    R, _ = fe.beam_rotation(np.zeros(3), d, None)
    return model, s, R, L, n


def test_cantilever_tip_deflection_and_frequency_match_beam_theory():
    model, s, R, L, n = _cantilever()
    free = np.arange(6, model.n_dof)
    K, M = model.K[np.ix_(free, free)], model.M[np.ix_(free, free)]
    for axis, inertia in ((1, s.Iz), (2, s.Iy)):
        F = np.zeros(model.n_dof)
        F[6 * n:6 * n + 3] = R[axis]
        u = np.linalg.solve(K, F[free])
        assert R[axis] @ u[-6:-3] == pytest.approx(L**3 / (3 * s.E * inertia), rel=1e-9)
    f = np.sqrt(scipy.linalg.eigh(K, M, eigvals_only=True)[:2]) / (2 * np.pi)
    beta = 1.875104
    ref = sorted(beta**2 * np.sqrt(s.E * I / (s.mass_per_m * L**4)) / (2 * np.pi) for I in (s.Iy, s.Iz))
    assert f == pytest.approx(ref, rel=1e-4)


def test_rigid_links_and_offsets_keep_rigid_body_modes_exact(heli):
    frame = heli.fe.frame
    R = fe.rigid_body_modes(frame, [0.3, -0.2, 1.0])
    assert np.abs(frame.K @ R).max() <= 1e-9 * np.abs(frame.K).max()


def test_bushing_needs_coincident_nodes():
    with pytest.raises(InputError, match="non-coincident"):
        fe.assemble({"a": (0, 0, 0), "b": (0, 0, 0.1)}, bushings=[fe.Bushing("a", "b", (1.0,) * 6)])


# ----------------------------------------------------------------- mass budget and geometry

def test_airframe_plus_payload_is_tow_and_cg_where_yaml_says(heli):
    data, _ = read_config()
    assert heli.tow_kg == 6500.0
    assert heli.airframe_mass_kg + heli.payload_kg == pytest.approx(6500.0, rel=0.005)
    # payload masses are the paper's: 4 x (60.67 body + 13.57 seat) + 56.8 + 14.34 + 150
    assert heli.payload_kg == pytest.approx(4 * (60.67 + 13.57) + 56.8 + 14.34 + 150.0, abs=1e-9)
    want = np.array(data["mass_budget"]["expected_airframe_cg_m"], dtype=float)
    tol = float(data["mass_budget"]["cg_tolerance_m"])
    assert np.abs(np.array(heli.cg_m) - want).max() <= tol
    # total mass from the FE mass matrix agrees with the sum of what the YAML declares
    declared = sum(float(m["kg"]) for m in data["masses"]) + data["gearbox"]["mass_kg"] + data["rotor"]["mass_kg"]
    assert heli.airframe_mass_kg > declared  # plus the beams' distributed mass
    assert heli.fe.mass_kg == pytest.approx(heli.airframe_mass_kg)


def test_grid_geometry_and_rotor(heli):
    assert [p.label for p in heli.points] == ["1L", "1R", "2L", "2R", "3L", "3R", "4L", "4R", "5L", "5R"]
    pos = heli.point_positions
    for r in range(1, 6):
        (xl, yl, _), (xr, yr, _) = pos[f"{r}L"], pos[f"{r}R"]
        assert xl == xr and yl > 0 > yr and yl - yr == pytest.approx(1.8)
    for r in range(2, 5):
        assert pos[f"{r}L"][0] - pos[f"{r + 1}L"][0] == pytest.approx(0.75)
    assert heli.nb_rev_hz == pytest.approx(25.0)
    assert [s.name for s in heli.struts] == ["strut1", "strut2", "strut3", "strut4"]
    for s in heli.struts:
        assert np.linalg.norm(s.axis) == pytest.approx(1.0) and s.stiffness_n_per_m > 0


def test_modes_rigid_then_elastic_to_50hz_then_residual(heli):
    kinds = [m.kind for m in heli.modes]
    assert kinds[:6] == ["rigid"] * 6
    el = [m for m in heli.modes if m.kind == "elastic"]
    assert 10 <= len(el) and all(0.5 < m.frequency_hz <= 50.0 for m in el)
    assert all(m.damping_ratio == 0.015 for m in el)
    res = [m for m in heli.modes if m.kind == "residual"]
    assert res and min(m.frequency_hz for m in res) > 50.0
    assert 100 <= heli.rom.n_states <= 300
    heli.rom.check_stable("demo ROM")


def test_mechanism_is_rejected():
    data, src = read_config()
    bad = copy.deepcopy(data)
    del bad["gearbox"]["struts"]["strut4"]
    del bad["gearbox"]["struts"]["strut3"]
    bad["gearbox"]["anti_torque_plate"]["stiffness"] = [6e7, 6e7, 0.0, 0.0, 0.0, 1.5e7]
    with pytest.raises(InputError, match="rigid-body modes"):
        build_fe(bad, src)


def test_config_errors_name_file_and_field(tmp_path):
    data, _ = read_config()
    bad = copy.deepcopy(data)
    bad["gearbox"]["struts"]["strut1"]["af_node"] = "R_S99_DL"
    with pytest.raises(InputError, match=r"cfg\.yaml.*gearbox\.struts\.strut1.*R_S99_DL"):
        build_demo_helicopter(bad, "cfg.yaml")
    bad = copy.deepcopy(data)
    bad["rom"]["modal_damping_ratio"] = -0.01
    with pytest.raises(InputError, match="rom.modal_damping_ratio"):
        build_demo_helicopter(bad, "cfg.yaml")
    with pytest.raises(InputError, match="no such vehicle configuration"):
        load_demo_helicopter(tmp_path / "missing.yaml")


# ----------------------------------------------------------------- ROM properties

def test_heave_accelerance_at_cg_is_one_over_mass(heli):
    G = heli.rom.select(outputs=["cg.z:acc"], inputs=["cg.z:force"])
    f = np.array([1.0, 1.4, 2.0])  # above the 0.05 Hz rigid poles, well below the 6.6 Hz first mode
    h = G.freqresp(f)[:, 0, 0] * heli.airframe_mass_kg
    assert np.abs(np.abs(h) - 1).max() < 0.02
    # the heave damping (0.7 1/s) shows as an imaginary part ~ c/w; the real part is the mass line
    assert np.abs(h.real[:2] - 1).max() < 0.02
    assert np.abs(h.imag - 0.7 / (2 * np.pi * f)).max() < 0.01
    first = min(m.frequency_hz for m in heli.modes if m.kind == "elastic")
    assert first > 3 * f.max()


def _attachment_block(h, kind="disp"):
    pts = [p.label for p in h.points]
    return ([f"{p}.{a}:{kind}" for p in pts for a in "xyz"], [f"{p}.{a}:force" for p in pts for a in "xyz"])


def test_maxwell_betti_reciprocity(heli):
    outs, ins = _attachment_block(heli)
    G = heli.rom.select(outputs=outs, inputs=ins).freqresp([3.0, 12.5, 25.0, 40.0])
    for g in G:
        assert np.abs(g - g.T).max() <= 1e-8 * np.abs(g).max()
    # strut-end axial ports are collocated too
    ends = [e for s in heli.struts for e in (s.gbx_point, s.af_point)]
    g = heli.rom.select(outputs=[f"{e}.axial:disp" for e in ends],
                        inputs=[f"{e}.axial:force" for e in ends]).freqresp([25.0])[0]
    assert np.abs(g - g.T).max() <= 1e-8 * np.abs(g).max()


def test_rom_matches_direct_fe_solve_and_residual_vectors_help(heli, heli_no_resvec):
    outs, ins = _attachment_block(heli)
    f = np.linspace(10.0, 40.0, 13)
    ref = heli.fe.direct_freqresp(f, outs, ins)

    def err(h):
        G = h.rom.select(outputs=outs, inputs=ins).freqresp(f)
        return np.linalg.norm(G - ref, axis=(1, 2)) / np.linalg.norm(ref, axis=(1, 2))

    e_res, e_modes = err(heli), err(heli_no_resvec)
    assert e_res.max() < 0.02
    assert e_res.max() < 0.25 * e_modes.max()  # residual vectors measurably reduce the error
    # hub loads to floor accelerations and strut elongations as well
    outs2 = [f"{p.label}.z:acc" for p in heli.points] + [f"{s.name}:elongation" for s in heli.struts]
    ins2 = ["hub.fx", "hub.fy", "hub.fz", "hub.mx"]
    ref2 = heli.fe.direct_freqresp([25.0], outs2, ins2)
    G2 = heli.rom.select(outputs=outs2, inputs=ins2).freqresp([25.0])
    assert np.linalg.norm(G2 - ref2) / np.linalg.norm(ref2) < 0.02


def test_velocity_and_acceleration_are_derivatives_of_displacement(heli):
    rom = heli.rom
    f = np.array([0.01, 0.3, 2.0, 7.7, 25.0, 49.0, 80.0, 300.0])
    jw = 2j * np.pi * f
    base = [o[:-5] for o in rom.outputs if o.endswith(":disp")]
    ins = list(rom.inputs)
    d = rom.select(outputs=[f"{b}:disp" for b in base], inputs=ins).freqresp(f)
    v = rom.select(outputs=[f"{b}:vel" for b in base], inputs=ins).freqresp(f)
    a_names = [b for b in base if f"{b}:acc" in rom.outputs]
    assert len(a_names) == 12 * 3
    a = rom.select(outputs=[f"{b}:acc" for b in a_names], inputs=ins).freqresp(f)
    d_a = rom.select(outputs=[f"{b}:disp" for b in a_names], inputs=ins).freqresp(f)
    for k in range(f.size):
        scale_v = np.abs(v[k]).max()
        assert np.abs(v[k] - jw[k] * d[k]).max() <= 1e-9 * scale_v
        scale_a = np.abs(a[k]).max()
        assert np.abs(a[k] - jw[k] ** 2 * d_a[k]).max() <= 1e-9 * scale_a
    # only accelerations have feedthrough (proper, not strictly proper)
    for i, o in enumerate(rom.outputs):
        if not o.endswith(":acc"):
            assert not rom.D[i].any()


def test_port_names_and_units_follow_the_contract(heli):
    rom = heli.rom
    assert rom.inputs[:6] == ("hub.fx", "hub.fy", "hub.fz", "hub.mx", "hub.my", "hub.mz")
    assert rom.input_units[:6] == ("N",) * 3 + ("N m",) * 3
    for p in heli.points:
        for a in "xyz":
            assert f"{p.label}.{a}:force" in rom.inputs
            for q, u in (("disp", "m"), ("vel", "m/s"), ("acc", "m/s^2")):
                assert rom.output_units[rom.output_index(f"{p.label}.{a}:{q}")[0]] == u
    for s in heli.struts:
        for end in ("gbx", "af"):
            assert f"{s.name}_{end}.axial:force" in rom.inputs
            assert f"{s.name}_{end}.axial:disp" in rom.outputs and f"{s.name}_{end}.axial:vel" in rom.outputs
        i = rom.output_index(f"{s.name}:elongation")[0]
        g, a = rom.output_index([f"{s.name}_gbx.axial:disp", f"{s.name}_af.axial:disp"])
        # the elongation row is (rows_gbx - rows_af) @ Phi, the end rows rows @ Phi: equal to round-off of
        # the product, a few ulps (2 ulps = 1.0e-15 of the row's largest entry with one BLAS thread)
        assert np.allclose(rom.C[i], rom.C[g] - rom.C[a], rtol=0, atol=1e-14 * np.abs(rom.C[g]).max())
    assert "hub.z:acc" in rom.outputs and "cg.z:acc" in rom.outputs


def test_demo_helicopter_function_is_cached(heli):
    assert demo_helicopter() is demo_helicopter()
    assert demo_helicopter() is heli.rom


# ----------------------------------------------------------------- modified plant

def test_modified_plant_adds_one_tuned_absorber_per_strut(heli):
    from hems_vibration.subjects.absorber import tuned_spring_stiffness
    from hems_vibration.vehicle.modified import modified_plant
    from hems_vibration.vehicle.sources import table5_hub_loads

    A_before = heli.rom.A.copy()
    mp = modified_plant()
    assert mp.nominal is heli.rom and np.array_equal(heli.rom.A, A_before)  # vehicle model untouched
    assert [e.element_id for e in mp.absorbers] == [f"absorber_{s.name}" for s in heli.struts]
    for e, s in zip(mp.absorbers, heli.struts):
        assert e.dofs == (f"{s.name}_gbx.axial", f"{s.name}_af.axial")
        k = tuned_spring_stiffness(10.0, heli.nb_rev_hz, s.stiffness_n_per_m)
        assert f"k1=k2={k:.6g}" in e.description
    cl = mp.closed_loop()
    cl.check_stable("modified plant")
    loads = table5_hub_loads(heli.tow_kg, heli.nb_rev_hz)
    outs = [f"{p.label}.z:acc" for p in heli.points]
    a0 = np.abs(heli.rom.select(outputs=outs, inputs=list(loads.channels)).freqresp([25.0])[0] @ loads.phasors[0])
    a1 = np.abs(cl.select(outputs=outs, inputs=list(loads.channels)).freqresp([25.0])[0] @ loads.phasors[0])
    assert np.all(a1 < a0)  # the absorbers reduce the Nb/rev floor vibration everywhere


def test_mass_item_with_unknown_key_is_rejected():
    data, src = read_config()
    bad = copy.deepcopy(data)
    bad["masses"][0]["ECS)"] = None  # what an unquoted "name: a (b, c)" in a flow mapping parses to
    with pytest.raises(InputError, match=r"masses\[0\].*unknown key"):
        build_fe(bad, src)
