"""Coupling: feedback formula, closed-loop state space and hand-built monolithic models agree.

The monolithic reference is a second-order model of floor + subject assembled
by hand from the paper's parameters and solved directly in the frequency
domain, ``(-w^2 M + j w C + K) q = F``: massless nodes are just zero-mass rows
there, so the reference is independent of the first-order construction used by
the subject library and of the feedback algebra.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from hems_vibration.coupling import FrequencyCoupler, couple, coupled_freqresp
from hems_vibration.errors import InputError
from hems_vibration.statespace import StateSpace
from hems_vibration.subjects.base import FeedbackElement, ks_input_names, ks_output_names
from hems_vibration.subjects.equipment import rigid_equipment
from hems_vibration.subjects.seated import seated_occupant

ROOT = Path(__file__).resolve().parents[1]
FREQS = np.linspace(0.5, 100.0, 200)
RTOL = 1e-9


def _si(name: str) -> dict[str, float]:
    """Parameter file values; the default files hold SI units except those converted here."""
    raw = yaml.safe_load((ROOT / "config" / "subjects" / name).read_text())["parameters"]
    scale = {"kN/m": 1e3, "kN m^2": 1e3}
    return {k: v["value"] * scale.get(v["unit"], 1.0) for k, v in raw.items()}


def _spring(K: np.ndarray, i: int, j: int | None, k: float) -> None:
    K[i, i] += k
    if j is not None:
        K[j, j] += k
        K[i, j] -= k
        K[j, i] -= k


def _floor_model(M: np.ndarray, K: np.ndarray, C: np.ndarray, points: list[str], hub: np.ndarray) -> StateSpace:
    """Vehicle stand-in: second-order floor, inputs point forces + hub.fz, outputs disp/vel/acc."""
    n = M.shape[0]
    Mi = np.linalg.inv(M)
    A = np.block([[np.zeros((n, n)), np.eye(n)], [-Mi @ K, -Mi @ C]])
    Bf = np.hstack([np.eye(n), hub[:, None]])
    B = np.vstack([np.zeros((n, n + 1)), Mi @ Bf])
    Cm = np.vstack([np.hstack([np.eye(n), np.zeros((n, n))]), np.hstack([np.zeros((n, n)), np.eye(n)]),
                    np.hstack([-Mi @ K, -Mi @ C])])
    D = np.vstack([np.zeros((2 * n, n + 1)), Mi @ Bf])
    outs = [f"{p}.z:disp" for p in points] + [f"{p}.z:vel" for p in points] + [f"{p}.z:acc" for p in points]
    return StateSpace(A, B, Cm, D, inputs=tuple(f"{p}.z:force" for p in points) + ("hub.fz",),
                      outputs=tuple(outs), input_units=("N",) * (n + 1),
                      output_units=("m",) * n + ("m/s",) * n + ("m/s^2",) * n, name="floor")


def _solve(M, C, K, F, freqs):
    out = []
    for f in freqs:
        w = 2 * np.pi * f
        out.append(np.linalg.solve(-w * w * M + 1j * w * C + K, F))
    return np.array(out)


# --------------------------------------------------------------------- seated on a 1-DOF floor
MF, KF, CF = 400.0, 4.0e6, 2000.0


@pytest.fixture(scope="module")
def seated_case():
    G = _floor_model(np.array([[MF]]), np.array([[KF]]), np.array([[CF]]), ["3L"], np.array([1.0]))
    pilot = seated_occupant("pilot1", "3L.z")
    p = _si("seated.yaml")
    # q = [floor, seat mass, seat surface (massless), m1, m2, m3, m4]
    M = np.diag([MF, p["m_s"], 0.0, p["m1"], p["m2"], p["m3"], p["m4"]])
    K = np.zeros((7, 7))
    C = np.zeros((7, 7))
    for X, pre in ((K, "k"), (C, "c")):
        _spring(X, 0, None, KF if pre == "k" else CF)
        _spring(X, 1, 0, p[f"{pre}_s"])
        _spring(X, 2, 1, p[f"{pre}_cu"])
        _spring(X, 3, 2, p[f"{pre}1"])
        _spring(X, 4, 3, p[f"{pre}2"])
        _spring(X, 5, 4, p[f"{pre}3"])
        _spring(X, 6, 5, p[f"{pre}4"])
        _spring(X, 5, 3, p[f"{pre}5"])
    F = np.zeros(7)
    F[0] = 1.0  # hub.fz acts on the floor
    q = _solve(M, C, K, F, FREQS)
    w = 2 * np.pi * FREQS
    ref = {
        "3L.z:acc": -(w**2) * q[:, 0],
        "pilot1/seat.z:acc": -(w**2) * q[:, 2],
        # force the floor applies to the seat: k_s (z_f - z_s) + c_s (v_f - v_s)
        "pilot1/3L.z:force": (p["k_s"] + 1j * w * p["c_s"]) * (q[:, 0] - q[:, 1]),
    }
    return G, pilot, ref


def test_seated_feedback_formula_matches_monolithic(seated_case):
    G, pilot, ref = seated_case
    names = list(ref)
    H = coupled_freqresp(G, [pilot], FREQS, outputs=names, inputs=["hub.fz"])
    for k, n in enumerate(names):
        np.testing.assert_allclose(H[:, k, 0], ref[n], rtol=RTOL, err_msg=n)
    # the test means something: the occupant changes the floor response
    bare = G.select(["3L.z:acc"], ["hub.fz"]).freqresp(FREQS)[:, 0, 0]
    assert np.max(np.abs(H[:, 0, 0] / bare - 1)) > 0.05


def test_seated_closed_loop_state_space_matches_monolithic(seated_case):
    G, pilot, ref = seated_case
    cl = couple(G, [pilot], with_rating=True)
    assert cl.n_states == G.n_states + pilot.ks.n_states + pilot.rating.n_states
    names = list(ref)
    H = cl.select(outputs=names, inputs=["hub.fz"]).freqresp(FREQS)
    for k, n in enumerate(names):
        np.testing.assert_allclose(H[:, k, 0], ref[n], rtol=RTOL, err_msg=n)
    cl.check_stable("coupled seat")
    # default: vehicle + element states stacked, vehicle outputs kept, forces appended
    cl0 = couple(G, [pilot])
    assert cl0.n_states == G.n_states + pilot.ks.n_states
    assert cl0.outputs[: G.n_outputs] == G.outputs and cl0.outputs[-1] == "pilot1/3L.z:force"
    assert cl0.inputs == G.inputs


def test_uncoupled_response_is_the_vehicle(seated_case):
    G, _, _ = seated_case
    H = coupled_freqresp(G, [], FREQS[:5], outputs=["3L.z:acc"], inputs=["hub.fz"])
    np.testing.assert_allclose(H, G.select(["3L.z:acc"], ["hub.fz"]).freqresp(FREQS[:5]), rtol=1e-14)


# --------------------------------------------------------------------- equipment on a 2-point floor
def _two_point_floor():
    Mf = np.diag([300.0, 250.0])
    Kf = np.zeros((2, 2))
    Cf = np.zeros((2, 2))
    _spring(Kf, 0, None, 3e6)
    _spring(Kf, 1, None, 2e6)
    _spring(Kf, 0, 1, 1e6)
    _spring(Cf, 0, None, 1500.0)
    _spring(Cf, 1, None, 900.0)
    _spring(Cf, 0, 1, 300.0)
    hub = np.array([1.0, 0.4])
    return Mf, Kf, Cf, hub


def test_equipment_on_two_point_floor_three_ways():
    Mf, Kf, Cf, hub = _two_point_floor()
    G = _floor_model(Mf, Kf, Cf, ["4L", "5L"], hub)
    pos = [(-0.75, 0.9, 0.0), (-1.5, 0.9, 0.0)]
    eq = rigid_equipment("equipment1", ("4L.z", "5L.z"), pos)
    p = _si("equipment.yaml")
    span = 0.75
    # q = [floor a, floor b, cg heave z, pitch t]; support i acts on (z + arm_i t) - floor_i
    M = np.diag([Mf[0, 0], Mf[1, 1], p["m_e"], p["I_e"]])
    K = np.zeros((4, 4))
    C = np.zeros((4, 4))
    K[:2, :2] = Kf
    C[:2, :2] = Cf
    for X, val in ((K, p["k_s"]), (C, p["c_s"])):
        for fl, arm in ((0, -span / 2), (1, span / 2)):
            a = np.zeros(4)
            a[2], a[3], a[fl] = 1.0, arm, -1.0
            X += val * np.outer(a, a)
    F = np.array([hub[0], hub[1], 0.0, 0.0])
    q = _solve(M, C, K, F, FREQS)
    w2 = (2 * np.pi * FREQS) ** 2
    ref = np.stack([-w2 * q[:, 0], -w2 * q[:, 1], -w2 * q[:, 2]], axis=1)
    names = ["4L.z:acc", "5L.z:acc", "equipment1/cg.z:acc"]
    H1 = coupled_freqresp(G, [eq], FREQS, outputs=names, inputs=["hub.fz"])[:, :, 0]
    H2 = couple(G, [eq], with_rating=True).select(names, ["hub.fz"]).freqresp(FREQS)[:, :, 0]
    np.testing.assert_allclose(H1, ref, rtol=RTOL)
    np.testing.assert_allclose(H2, ref, rtol=RTOL)


def test_frequency_coupler_reuses_the_vehicle_response():
    Mf, Kf, Cf, hub = _two_point_floor()
    G = _floor_model(Mf, Kf, Cf, ["4L", "5L"], hub)
    fc = FrequencyCoupler(G, [25.0, 50.0], outputs=["4L.z:acc", "5L.z:acc"], inputs=["hub.fz"],
                          dofs=["4L.z", "5L.z"])
    a = seated_occupant("crew1", "4L.z", role="crew")
    b = seated_occupant("crew2", "5L.z", role="crew")
    for layout in ([a], [b], [a, b]):
        np.testing.assert_allclose(
            fc.response(layout),
            coupled_freqresp(G, layout, [25.0, 50.0], outputs=["4L.z:acc", "5L.z:acc"], inputs=["hub.fz"]),
            rtol=1e-12,
        )


def test_two_elements_on_one_dof_add_their_forces():
    G = _floor_model(np.array([[MF]]), np.array([[KF]]), np.array([[CF]]), ["3L"], np.array([1.0]))
    a = seated_occupant("a", "3L.z")
    b = seated_occupant("b", "3L.z")
    f = FREQS[::20]
    both = coupled_freqresp(G, [a, b], f, outputs=["3L.z:acc"], inputs=["hub.fz"])
    # reference: one element with twice the impedance, through a scalar loop
    from hems_vibration.subjects.base import impedance

    Z = 2 * impedance(a, f)[:, 0, 0]
    g = G.select(["3L.z:disp", "3L.z:acc"], ["3L.z:force", "hub.fz"]).freqresp(f)
    ref = g[:, 1, 1] - g[:, 1, 0] * Z * g[:, 0, 1] / (1 + Z * g[:, 0, 0])
    np.testing.assert_allclose(both[:, 0, 0], ref, rtol=1e-9)
    np.testing.assert_allclose(couple(G, [a, b]).select(["3L.z:acc"], ["hub.fz"]).freqresp(f)[:, 0, 0],
                               ref, rtol=1e-9)


# --------------------------------------------------------------------- errors
def test_missing_dof_is_a_clear_error():
    G = _floor_model(np.array([[MF]]), np.array([[KF]]), np.array([[CF]]), ["3L"], np.array([1.0]))
    crew = seated_occupant("crew1", "9R.z", role="crew")
    with pytest.raises(InputError, match=r"crew1.*9R\.z.*no output '9R\.z:disp'"):
        couple(G, [crew])
    with pytest.raises(InputError, match="9R.z"):
        coupled_freqresp(G, [crew], [25.0])


def _static_element(eid: str, dof: str, gain: float) -> FeedbackElement:
    ks = StateSpace(np.zeros((0, 0)), np.zeros((0, 2)), np.zeros((1, 0)), [[gain, 0.0]],
                    ks_input_names((dof,)), ks_output_names((dof,)), ("m", "m/s"), ("N",), name=f"{eid}/ks")
    return FeedbackElement(eid, "user", (dof,), ks, None)


def test_ill_posed_loop_is_rejected():
    # vehicle output with direct feed-through from its force (a static compliance 1/k) and
    # an element with Ds = -k: I + D Ds = 0
    k = 1e5
    G = StateSpace(np.zeros((0, 0)), np.zeros((0, 1)), np.zeros((2, 0)), [[1.0 / k], [0.0]],
                   ("p.z:force",), ("p.z:disp", "p.z:vel"), ("N",), ("m", "m/s"), name="compliance")
    bad = _static_element("rigid", "p.z", -k)
    with pytest.raises(InputError, match="ill-posed"):
        couple(G, [bad])
    with pytest.raises(InputError, match="ill-posed"):
        coupled_freqresp(G, [bad], [1.0, 2.0])
    ok = _static_element("spring", "p.z", 2 * k)  # well posed: 1 + 2 = 3
    cl = couple(G, [ok])
    np.testing.assert_allclose(cl.D[0, 0], (1 / k) / 3)


def test_duplicate_element_ids_rejected():
    G = _floor_model(np.array([[MF]]), np.array([[KF]]), np.array([[CF]]), ["3L"], np.array([1.0]))
    a = seated_occupant("x", "3L.z")
    with pytest.raises(InputError, match="used twice"):
        couple(G, [a, a])
