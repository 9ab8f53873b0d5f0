"""Modal numerics on the stiff coupled demo models: poles, stability, the modal/dense switch.

Every candidate layout of the demo cabin has the recumbent patient, whose
stretcher FE and massless cushion nodes make the closed loop stiff (poles up
to ~1e6 rad/s, |A| ~ 1e13) and its eigenvectors ill-conditioned once the
rating states are stacked on it (``couple(..., with_rating=True)``). The
references here are independent of the path under test:

* frequency response: the per-frequency LU solve (``method="dense"``) and the
  force-space feedback formula (:func:`coupled_freqresp`, which never builds
  the closed loop);
* poles: LAPACK eigenvalues of the closed loop balanced *with permutation*
  in the test, and, since the rating states are driven by the loop but do not
  feed it back (block lower-triangular A), the union of the spectra of the
  loop without rating states and of each rating model;
* the patient's apparent mass at 0.01 Hz: its total mass (body + litter),
  and its rating transmissibility: 1 (the patient moves with the floor).
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg

from hems_vibration.coupling import couple, coupled_freqresp
from hems_vibration.graph_core.models import demo_models, layout_elements
from hems_vibration.subjects.base import impedance, transmissibility

#: the ISO 2631-1 band's harmonics of interest, and the Nb/rev of the demo rotor
FREQS = np.array([0.5, 2.0, 5.0, 12.5, 25.0, 50.0, 100.0])
HUB = ["hub.fx", "hub.fy", "hub.fz"]


@pytest.fixture(scope="module")
def demo():
    return demo_models()


def _layout_ids():
    return [lay.layout_id for lay in demo_models(vehicle=False).candidates]


def _rated_loop(demo, layout_id):
    lay = next(lay for lay in demo.candidates if lay.layout_id == layout_id)
    els = layout_elements(demo, lay)
    return couple(demo.vehicle, els, with_rating=True), els


def _rowwise_rel(H, ref):
    """max over frequencies and outputs of |H - ref| / max |ref| over that output's inputs."""
    scale = np.abs(ref).max(axis=2, keepdims=True)
    return float(np.max(np.abs(H - ref) / np.where(scale > 0, scale, 1.0)))


def test_every_demo_layout_has_the_patient(demo):
    assert len(demo.candidates) == 8
    for lay in demo.candidates:
        assert "patient" in [p.role for p in lay.placements]


@pytest.mark.parametrize("layout_id", _layout_ids())
def test_rated_closed_loop_response_matches_dense_and_feedback(demo, layout_id):
    T, els = _rated_loop(demo, layout_id)
    assert not T.modal_form.freqresp_modal  # the switch is exercised: cond(V) ~ 1e12 here
    dofs = list(dict.fromkeys(d for e in els for d in e.dofs))
    acc = [f"{d}:acc" for d in dofs]
    rating = [f"{e.element_id}/{o}" for e in els if e.rating is not None for o in e.rating.outputs]
    forces = [f"{e.element_id}/{o}" for e in els for o in e.ks.outputs]
    names = acc + rating + forces
    sub = T.select(outputs=names, inputs=HUB)
    H = sub.freqresp(FREQS)
    Hd = sub.freqresp(FREQS, method="dense")
    assert _rowwise_rel(H, Hd) < 1e-9
    # the feedback formula: vehicle modal response + element responses, no closed loop
    Hf = coupled_freqresp(demo.vehicle, els, FREQS, outputs=names, inputs=HUB)
    assert _rowwise_rel(H, Hf) < 1e-8


@pytest.mark.parametrize("layout_id", _layout_ids())
def test_rated_closed_loop_poles_and_stability(demo, layout_id):
    T, els = _rated_loop(demo, layout_id)
    lam = T.poles()
    assert lam.shape == (T.n_states,)
    # monolithic: the whole rated loop, balanced with permutation here
    Ab, _ = scipy.linalg.matrix_balance(T.A, permute=True, scale=True)
    ref = scipy.linalg.eigvals(Ab)
    # block-triangular: loop without rating states + each rating model
    blocks = [couple(demo.vehicle, els).A] + [e.rating.A for e in els if e.rating is not None]
    parts = np.concatenate([scipy.linalg.eigvals(scipy.linalg.matrix_balance(B, permute=True)[0])
                            for B in blocks])
    assert parts.size == T.n_states
    worst = lam.real.max()
    assert worst < 0
    for other in (ref, parts):
        assert abs(worst - other.real.max()) <= 1e-6 * abs(worst)
    # the spectra agree as sets for the slow (physically relevant) poles, below 1e4 rad/s:
    # each has a partner within 1e-6 relative or 1e-9 of the spectral radius (the
    # round-off of an eigenvalue is ~eps |A_b| times its condition number: a few
    # slow loop poles of these stiff models move by ~5e-5 rad/s between methods)
    slow = lam[np.abs(lam) < 1e4]
    tol = 1e-6 * np.abs(slow) + 1e-9 * np.abs(lam).max()
    for other in (ref, parts):
        o = other[np.abs(other) < 1e4]
        assert o.size == slow.size
        gap = np.abs(slow[:, None] - o[None, :]).min(axis=1)
        assert np.all(gap <= tol), (slow[gap > tol], gap[gap > tol])
    assert T.is_stable()
    T.check_stable(f"demo layout {layout_id} with rating states")


def _patients(demo):
    seen = {}
    for lay in demo.candidates:
        for e in layout_elements(demo, lay):
            if e.role == "patient":
                seen[e.dofs] = e
    return list(seen.values())


def test_patient_low_frequency_apparent_mass_is_its_total_mass(demo):
    f = np.array([0.01])
    w2 = (2 * np.pi * f[0]) ** 2
    for e in _patients(demo):
        assert not e.ks.modal_form.freqresp_modal  # the patient is on the refined solve
        Z = impedance(e, f)[0]  # default path
        m_app = float((Z.sum() / -w2).real)
        assert abs(m_app / e.total_mass - 1) < 1e-4, (e.dofs, m_app, e.total_mass)
        # rating points move with the floor at 0.01 Hz
        Tr = transmissibility(e, f)[0]
        np.testing.assert_allclose(Tr.sum(axis=1), 1.0, rtol=1e-4)


def test_well_conditioned_models_keep_the_modal_sum(demo):
    # vehicle ROM and the seated occupants: modal sum, and it is accurate
    lay = demo.candidates[0]
    models = [demo.vehicle.select(outputs=[f"{d}:acc" for d in ("1L.z", "2L.z", "3R.z")], inputs=HUB)]
    models += [e.ks for e in layout_elements(demo, lay) if e.role in ("pilot", "crew", "equipment")]
    for G in models:
        assert G.modal_form.freqresp_modal, G.name
        assert _rowwise_rel(G.freqresp(FREQS), G.freqresp(FREQS, method="dense")) < 1e-11, G.name
