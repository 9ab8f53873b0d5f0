"""Subject library against independent references.

References: direct descriptor solves of each subject's own second-order
matrices (massless nodes are zero-mass rows there), parameter sums read from
the YAML files, the analytic Euler–Bernoulli beam frequencies, the published
Wan–Schimmels apparent-mass peak, and the absorber's closed-form tuning law
checked by a brute-force sweep.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import scipy.linalg
import yaml

from hems_vibration.subjects import (
    absorber_for_strut,
    impedance,
    impedances,
    recumbent_patient,
    rigid_equipment,
    seated_occupant,
    transmissibilities,
    transmissibility,
    tuned_absorber,
    wan_schimmels_body,
)
from hems_vibration.subjects.absorber import tuned_spring_stiffness, tuning_frequency_hz
from hems_vibration.subjects.stretcher_beam import beam_matrices

ROOT = Path(__file__).resolve().parents[1]
CFG = ROOT / "config" / "subjects"
STRETCHER = [(-1.5, 0.9, 0.0), (-1.5, -0.9, 0.0)]  # 1.8 m, laterally
EQUIP = [(-1.5, 0.9, 0.0), (-2.25, 0.9, 0.0)]  # 0.75 m, longitudinally


def _raw(name: str) -> dict:
    return yaml.safe_load((CFG / name).read_text())


def _si(name: str) -> dict[str, float]:
    scale = {"kN/m": 1e3, "kN m^2": 1e3, "%": 1e-2}
    return {k: v["value"] * scale.get(v["unit"], 1.0) for k, v in _raw(name)["parameters"].items()}


def _subjects():
    return {
        "seated": seated_occupant("pilot1", "1L.z"),
        "patient": recumbent_patient("patient1", ("3L.z", "3R.z"), STRETCHER),
        "equipment": rigid_equipment("equipment1", ("3L.z", "4L.z"), EQUIP),
        "absorber": absorber_for_strut("strut1", 2.1e7),
    }


SUBJECTS = _subjects()


def _expected_mass(kind: str) -> float:
    if kind == "seated":
        p = _si("seated.yaml")
        return p["m1"] + p["m2"] + p["m3"] + p["m4"] + p["m_s"]
    if kind == "patient":
        p = _si("patient.yaml")
        return p["m_h"] + p["m_t"] + p["m_l"] + p["m_st"]
    if kind == "equipment":
        return _si("equipment.yaml")["m_e"]
    return _si("absorber.yaml")["m_a"]


# ---------------------------------------------------------------------- matrices
@pytest.mark.parametrize("kind", list(SUBJECTS))
def test_matrices_symmetric_and_mass_semidefinite(kind):
    mm = SUBJECTS[kind].matrices
    for X in (mm.M, mm.K, mm.C):
        np.testing.assert_allclose(X, X.T, rtol=0, atol=1e-12 * np.abs(X).max())
    ev = np.linalg.eigvalsh(mm.M)
    assert ev.min() >= -1e-12 * ev.max()
    massive = ~mm.massless
    assert np.linalg.eigvalsh(mm.M[np.ix_(massive, massive)]).min() > 0
    if kind in ("seated", "patient"):
        assert mm.massless.sum() == (1 if kind == "seated" else 4)  # cushion surfaces, no invented mass


@pytest.mark.parametrize("kind", list(SUBJECTS))
def test_low_frequency_apparent_mass_is_total_mass(kind):
    e = SUBJECTS[kind]
    f = 0.05
    Z = impedance(e, [f])[0]
    # rigid translation of every attachment DOF together
    m_app = (Z.sum() / (-(2 * np.pi * f) ** 2)).real
    assert abs(m_app / _expected_mass(kind) - 1) < 0.005
    assert e.total_mass == pytest.approx(_expected_mass(kind), rel=1e-9)


# The patient's first-order model spans poles from 0.4 rad/s to the stretcher
# FE's top mode near 1.4e6 rad/s (||A|| ~ 3e13): any first-order evaluation,
# modal or a dense solve, agrees with the descriptor solve to ~1e-8 only.
_RTOL = {"seated": 1e-9, "equipment": 1e-9, "absorber": 1e-9, "patient": 2e-7}


def _descriptor(e, f):
    """Impedance and displacement transmissibility by direct solve of the element's own matrices."""
    mm = e.matrices
    nq = len(mm.q_names)
    out_Z, out_Q = [], []
    for fk in np.atleast_1d(f):
        w = 2 * np.pi * fk
        Dq = -w * w * mm.M + 1j * w * mm.C[:nq, :nq] + mm.K[:nq, :nq]
        Dqu = 1j * w * mm.C[:nq, nq:] + mm.K[:nq, nq:]
        Q = np.linalg.solve(Dq, -Dqu)  # internal displacement per unit floor displacement
        Z = (mm.K[nq:, :nq] + 1j * w * mm.C[nq:, :nq]) @ Q + mm.K[nq:, nq:] + 1j * w * mm.C[nq:, nq:]
        out_Z.append(Z)
        out_Q.append(Q)
    return np.array(out_Z), np.array(out_Q)


@pytest.mark.parametrize("kind", list(SUBJECTS))
def test_first_order_form_matches_descriptor_solve(kind):
    e = SUBJECTS[kind]
    f = np.array([0.7, 3.0, 12.5, 25.0, 50.0, 90.0])
    Zref, _ = _descriptor(e, f)
    np.testing.assert_allclose(impedance(e, f), Zref, rtol=_RTOL[kind], atol=_RTOL[kind] * np.abs(Zref).max())


def test_rating_transmissibilities():
    f = np.array([0.5, 2.0, 5.0, 25.0, 60.0])
    # seated: seat-surface node (massless) per unit floor motion
    e = SUBJECTS["seated"]
    _, Q = _descriptor(e, f)
    np.testing.assert_allclose(transmissibility(e, f)[:, 0, 0], Q[:, 1, 0], rtol=1e-9)
    assert e.rating_spec[0].output == "seat.z:acc" and e.rating_spec[0].weighting == "Wk"
    assert e.rating_spec[0].k == 1.0
    # patient: mean of cushion surface under head, upper, lower centres; head alone
    e = SUBJECTS["patient"]
    _, Q = _descriptor(e, f)
    q = e.matrices.q_names
    iz = {n: q.index(n) for n in q}
    # contact points are symmetric about each trunk CG here (l_uh = l_ul), so the
    # surface under the centre is the mean of the segment's two cushion nodes
    under_u = 0.5 * (Q[:, iz["cushion_u1.z"]] + Q[:, iz["cushion_u2.z"]])
    under_l = 0.5 * (Q[:, iz["cushion_l1.z"]] + Q[:, iz["cushion_l2.z"]])
    mean = (Q[:, iz["head.z"]] + under_u + under_l) / 3
    T = transmissibility(e, f)
    assert e.rating.outputs == ("mean.z:acc", "head.z:acc")
    assert [r.weighting for r in e.rating_spec] == ["Wk", "Wj"]
    np.testing.assert_allclose(T[:, 0, :], mean, rtol=_RTOL["patient"] * 10)
    np.testing.assert_allclose(T[:, 1, :], Q[:, iz["head.z"]], rtol=_RTOL["patient"] * 10)
    # rigid-body limit: every rating point follows the floor
    np.testing.assert_allclose(transmissibility(e, [1e-3])[0].sum(axis=1), [1.0, 1.0], atol=1e-4)
    e = SUBJECTS["equipment"]
    assert e.rating_spec[0].output == "cg.z:acc" and e.rating_spec[0].weighting == "band"
    np.testing.assert_allclose(transmissibility(e, [1e-3])[0, 0], [0.5, 0.5], atol=1e-5)
    assert SUBJECTS["absorber"].rating is None


def test_vectorised_helpers_cover_many_elements():
    els = list(SUBJECTS.values())
    f = [25.0, 50.0]
    Z = impedances(els, f)
    T = transmissibilities(els, f)
    assert set(Z) == {e.element_id for e in els}
    assert "absorber_strut1" not in T and T["patient1"].shape == (2, 2, 2)
    np.testing.assert_allclose(Z["equipment1"], impedance(SUBJECTS["equipment"], f))


# ---------------------------------------------------------------------- seated
def test_wan_schimmels_apparent_mass():
    body = wan_schimmels_body("ws", "seat.z")
    p = _si("seated.yaml")
    m_body = p["m1"] + p["m2"] + p["m3"] + p["m4"]
    f = np.linspace(0.5, 15.0, 2901)
    am = np.abs(impedance(body, f)[:, 0, 0] / (-(2 * np.pi * f) ** 2))
    assert 3.0 < f[np.argmax(am)] < 6.0
    assert am.max() > 1.1 * m_body
    static = (impedance(body, [0.01])[0, 0, 0] / (-(2 * np.pi * 0.01) ** 2)).real
    assert static == pytest.approx(m_body, rel=1e-3)


# ---------------------------------------------------------------------- stretcher beam
def test_beam_frequencies_converge_to_euler_bernoulli():
    p = _si("patient.yaml")
    n, L, EI, m = int(p["n_elements"]), p["default_span"], p["EI"], p["m_st"]
    M, K = beam_matrices(n, L, EI, m)
    c = np.sqrt(EI / (m / L)) / L**2
    # free-free: beta L roots of cos cosh = 1; pinned-pinned: n pi
    free = np.array([4.730040744862704, 7.853204624095838, 10.995607838001671]) ** 2 * c
    pinned = (np.pi * np.arange(1, 4)) ** 2 * c
    w_free = np.sqrt(np.clip(scipy.linalg.eigh(K, M, eigvals_only=True), 0, None))
    assert np.all(w_free[:2] < 1e-3 * free[0])  # two rigid-body modes
    keep = [i for i in range(M.shape[0]) if i not in (0, 2 * n)]  # w = 0 at both ends
    w_pin = np.sqrt(scipy.linalg.eigh(K[np.ix_(keep, keep)], M[np.ix_(keep, keep)], eigvals_only=True))
    assert np.max(np.abs(w_free[2:5] / free - 1)) < 1e-3
    assert np.max(np.abs(w_pin[:3] / pinned - 1)) < 1e-3
    # and it is a convergence, not a coincidence: coarser meshes are worse
    M4, K4 = beam_matrices(4, L, EI, m)
    w4 = np.sqrt(np.clip(scipy.linalg.eigh(K4, M4, eigvals_only=True), 0, None))
    assert np.abs(w4[4] / free[2] - 1) > np.abs(w_free[4] / free[2] - 1)


def test_stretcher_length_comes_from_positions():
    short = recumbent_patient("p", ("a.z", "b.z"), [(0, 0.8, 0), (0, -0.8, 0)])
    assert "1.600 m stretcher" in short.description
    from hems_vibration.errors import InputError

    with pytest.raises(InputError, match="does not fit"):
        recumbent_patient("p", ("a.z", "b.z"), [(0, 0.6, 0), (0, -0.6, 0)])


# ---------------------------------------------------------------------- patient, floor fixed
def _undamped_hz(e) -> np.ndarray:
    mm = e.matrices
    nq = len(mm.q_names)
    K = mm.K[:nq, :nq]
    ml = mm.massless
    im = ~ml
    # massless DOFs condensed statically: exact for the undamped problem
    Kc = K[np.ix_(im, im)] - K[np.ix_(im, ml)] @ np.linalg.solve(K[np.ix_(ml, ml)], K[np.ix_(ml, im)])
    w2 = scipy.linalg.eigh(Kc, mm.M[np.ix_(im, im)], eigvals_only=True)
    return np.sqrt(np.clip(w2, 0, None)) / (2 * np.pi)


@pytest.mark.parametrize("k_ul", [None, 0.0, 2.0])
def test_patient_has_no_mechanism(tmp_path, k_ul):
    params = _raw("patient.yaml")
    if k_ul is not None:
        params["parameters"]["k_ul"] = {"value": k_ul, "unit": "kN/m"}
    e = recumbent_patient("patient1", ("3L.z", "3R.z"), STRETCHER, params=params)
    assert _undamped_hz(e).min() > 0.5
    e.ks.check_stable("patient on stretcher, floor fixed")


# ---------------------------------------------------------------------- absorber
K_STRUT = 2.1e7


def _transmitted(e, f, K=K_STRUT):
    """Force strut + absorber pass to a fixed airframe per unit gearbox-end displacement (N/m)."""
    Z = impedance(e, f)
    # the element pulls the airframe terminal with -f_s(af) = -Z[af, gbx] u
    return K - Z[:, 1, 0]


def _absorber_params(zeta_percent: float) -> dict:
    p = _raw("absorber.yaml")
    p["parameters"]["damping_ratio"] = {"value": zeta_percent, "unit": "%"}
    return p


def test_absorber_tuning_law():
    p = _si("absorber.yaml")
    k = tuned_spring_stiffness(p["m_a"], p["tuning_frequency"], K_STRUT)
    assert p["m_a"] * (2 * np.pi * p["tuning_frequency"]) ** 2 == pytest.approx(2 * k + k * k / K_STRUT, rel=1e-12)
    assert tuning_frequency_hz(p["m_a"], k, k, K_STRUT) == pytest.approx(p["tuning_frequency"], rel=1e-12)
    e = absorber_for_strut("strut1", K_STRUT)
    assert e.dofs == ("strut1_gbx.axial", "strut1_af.axial")
    assert e.ks.outputs == ("strut1_gbx.axial:force", "strut1_af.axial:force")
    # spring values in the element are those of the law
    assert e.matrices.K[0, 0] == pytest.approx(2 * k, rel=1e-12)


def test_absorber_cancels_strut_force_at_tuning():
    f_t = _si("absorber.yaml")["tuning_frequency"]
    undamped = tuned_absorber("a", "s_gbx.axial", "s_af.axial", K_STRUT, params=_absorber_params(0.0))
    ratio = np.abs(_transmitted(undamped, [f_t]))[0] / K_STRUT
    assert ratio < 0.01
    assert ratio < 1e-6  # a true zero, limited by round-off
    # brute-force sweep of the transmitted force: its minimum is at the tuning frequency
    for K in (K_STRUT, 2e6, 3e5):
        e = tuned_absorber("a", "s_gbx.axial", "s_af.axial", K, params=_absorber_params(0.0))
        f = np.linspace(20.0, 30.0, 20001)
        F = np.abs(_transmitted(e, f, K))
        assert abs(f[np.argmin(F)] - f_t) <= 1e-3
        assert F.min() / K < 1e-3


def test_damped_absorber_notch_depth_follows_closed_form():
    """The 1 % default damping limits the notch: |F/(K u)| = |w c / (-k^2/K + j w c)| roughly.

    (With the demo's stiff strut the default absorber hardly cancels: see docs/dynamics.md.)
    """
    p = _si("absorber.yaml")
    w = 2 * np.pi * p["tuning_frequency"]
    for K in (K_STRUT, 1e6, 1e5):
        e = tuned_absorber("a", "s_gbx.axial", "s_af.axial", K)
        k = tuned_spring_stiffness(p["m_a"], p["tuning_frequency"], K)
        c = 2 * p["damping_ratio"] * np.sqrt(2 * k * p["m_a"])
        # exact at w_t: F/u = K + (k + j w c/2)^2 / (2k - m w^2 + j w c)
        exact = K + (k + 1j * w * c / 2) ** 2 / (2 * k - p["m_a"] * w * w + 1j * w * c)
        np.testing.assert_allclose(_transmitted(e, [p["tuning_frequency"]], K)[0], exact, rtol=1e-9)
