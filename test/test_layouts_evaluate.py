"""Layout evaluation: fast path vs the closed-loop state space, time domain, VI, robustness."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from hems_vibration.layouts import evaluate as ev
from hems_vibration.layouts.cabin import load_cabin
from hems_vibration.layouts.cost import table6_costs, vibration_index
from hems_vibration.layouts.enumerate import enumerate_layouts
from hems_vibration.layouts.robustness import (
    Limit,
    limit_violations,
    pareto_front,
    phase_robustness,
    rank_order,
    weight_sensitivity,
)
from hems_vibration.layouts.synthetic import modal_floor
from hems_vibration.subjects.base import RatingPoint, mechanical_element

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "config" / "cabin" / "demo_cabin.yaml"
STRUT = ("strut1_gbx.axial", "strut1_af.axial")
HUB = ("hub.fx", "hub.fy", "hub.fz")


# ----------------------------------------------------------------------------- a small hand-built plant
def _seat(eid, role, dof):
    m, k, c = 80.0, 4.0e4, 800.0
    L = np.array([[1.0, -1.0], [-1.0, 1.0]])
    return mechanical_element(eid, role, (dof,), np.array([[m]]), k * L, c * L, ("body",),
                              rating_rows=np.array([[1.0]]), rating_spec=(RatingPoint("seat.z:acc", "Wk", 1.0),))


def _bar(eid, role, dofs, span, head):
    m, k, c = 100.0, 2.26e4, 750.0
    M = np.diag([m, m * span**2 / 12])
    K = np.zeros((4, 4))
    C = np.zeros((4, 4))
    for i, s in enumerate((-span / 2, span / 2)):
        a = np.zeros(4)
        a[[0, 1, 2 + i]] = [1.0, s, -1.0]
        K += k * np.outer(a, a)
        C += c * np.outer(a, a)
    if head:
        rows = [[1.0, 0.0], [1.0, -span / 2 + 0.1]]
        spec = (RatingPoint("mean.z:acc", "Wk", 1.0), RatingPoint("head.z:acc", "Wj", 1.0))
    else:
        rows, spec = [[1.0, 0.0]], (RatingPoint("cg.z:acc", "band", 1.0),)
    return mechanical_element(eid, role, tuple(dofs), M, K, C, ("z", "th"), rating_rows=np.array(rows),
                              rating_spec=spec)


def toy_builder(cabin, spec, points):
    dofs = tuple(cabin.dof(p) for p in points)
    if len(points) == 1:
        return _seat(spec.subject_id, spec.role, dofs[0])
    span = float(np.linalg.norm(np.subtract(cabin.point(points[0]).position, cabin.point(points[1]).position)))
    return _bar(spec.subject_id, spec.role, dofs, span, head=spec.oriented)


def toy_absorber():
    """A beater mass between two springs to the two strut ends (no rating point)."""
    m, k1, k2, c = 10.0, 1.2e5, 1.3e5, 40.0
    K = np.zeros((3, 3))
    C = np.zeros((3, 3))
    for j, kk in ((1, k1), (2, k2)):
        a = np.zeros(3)
        a[[0, j]] = [1.0, -1.0]
        K += kk * np.outer(a, a)
        C += c * np.outer(a, a)
    return mechanical_element("absorber_strut1", "absorber", STRUT, np.array([[m]]), K, C, ("beater",))


@pytest.fixture(scope="module")
def toy():
    cabin = load_cabin(DEMO)
    layouts = enumerate_layouts(cabin)
    G = modal_floor({p.label: p.position for p in cabin.points}, extra_dofs=STRUT, seed=3)
    loads = np.array([[0.036, 0.014, 0.164], [0.01, 0.004, 0.03]]) * 6500 * 9.81
    exc = ev.Excitation("cruise", np.array([25.0, 50.0]), HUB, loads).with_sampled_phases(4, seed=7)
    plants = (ev.Plant("nominal", G), ev.Plant("modified", G, (toy_absorber(),)))
    return cabin, layouts, plants, exc


def _fast(cabin, layouts, plant, exc, builder):
    comp = ev.plant_compliance(plant, [cabin.dof(p) for p in cabin.labels], exc)
    tables = ev.subject_tables(layouts, exc.freqs_hz, builder)
    return ev.evaluate_choice(comp, tables, layouts.choice), tables


def test_fast_path_equals_closed_loop_state_space_on_a_hand_built_plant(toy):
    cabin, layouts, plants, exc = toy
    for plant in plants:
        aw, _ = _fast(cabin, layouts, plant, exc, toy_builder)
        assert aw.shape == (exc.n_cases, 8, 7)
        for i, lay in enumerate(layouts):
            ref = ev.closed_loop_aw(plant, exc, cabin, lay, toy_builder)
            np.testing.assert_allclose(aw[:, i], ref, rtol=1e-9, atol=0)


def test_batching_and_condensation_do_not_change_numbers(toy):
    cabin, layouts, plants, exc = toy
    comp = ev.plant_compliance(plants[1], [cabin.dof(p) for p in cabin.labels], exc)
    tables = ev.subject_tables(layouts, exc.freqs_hz, toy_builder)
    whole = ev.evaluate_choice(comp, tables, layouts.choice)  # pilots condensed into the plant
    one_by_one = np.concatenate([ev.evaluate_choice(comp, tables, layouts.choice[i : i + 1])
                                 for i in range(len(layouts))], axis=1)
    np.testing.assert_allclose(whole, one_by_one, rtol=1e-12)
    blocked = ev.evaluate_choice(comp, tables, layouts.choice, block=3)
    np.testing.assert_allclose(whole, blocked, rtol=1e-12)


def test_absorber_plant_is_the_same_vehicle_with_feedback_elements(toy):
    cabin, layouts, (nominal, modified), exc = toy
    assert modified.vehicle is nominal.vehicle
    aw_n, _ = _fast(cabin, layouts, nominal, exc, toy_builder)
    aw_m, _ = _fast(cabin, layouts, modified, exc, toy_builder)
    assert np.max(np.abs(aw_m / aw_n - 1)) > 1e-3  # the absorber changes the floor motion
    # a vehicle with the absorber folded in by the dynamics core gives the same numbers
    from hems_vibration.coupling import couple

    folded = couple(nominal.vehicle, modified.elements)
    aw_f, _ = _fast(cabin, layouts, ev.Plant("folded", folded), exc, toy_builder)
    np.testing.assert_allclose(aw_m, aw_f, rtol=1e-9)


def test_vi_is_the_quadratic_form_of_table6(toy):
    cabin, layouts, plants, exc = toy
    aw, tables = _fast(cabin, layouts, plants[0], exc, toy_builder)
    starts = np.cumsum([0] + [len(t.columns) for t in tables])[:-1]
    y = aw[0][:, [s + t.primary for s, t in zip(starts, tables)]]
    costs = {c.cost_id: c for c in table6_costs(cabin.subject_ids, [s.role for s in cabin.subjects])}
    # pilot1 pilot2 crew1 crew2 patient equipment
    by_hand = {"equal": [1, 1, 1, 1, 1, 1], "patient": [1, 1, 0, 0, 1, 0],
               "two_crew": [1, 1, 1, 1, 0, 0], "equipment": [1, 1, 0, 0, 0, 1]}
    for cid, w in by_hand.items():
        np.testing.assert_allclose(vibration_index(y, costs[cid].W), (np.array(w) * y**2).sum(axis=1), rtol=1e-14)


def test_phase_samples_keep_amplitudes_and_the_reference_phase(toy):
    *_, exc = toy
    amp = exc.amplitudes
    np.testing.assert_allclose(np.abs(amp), np.abs(amp[:1]).repeat(amp.shape[0], axis=0), rtol=1e-14)
    np.testing.assert_array_equal(amp[:, :, 2], amp[:1, :, 2].repeat(amp.shape[0], axis=0))  # hub.fz
    assert np.ptp(np.angle(amp[:, 0, 0])) > 0.5


# ----------------------------------------------------------------------------- robustness helpers
def test_pareto_front_matches_brute_force():
    rng = np.random.default_rng(1)
    obj = rng.integers(0, 6, size=(300, 3)).astype(float)  # ties and duplicates on purpose
    mask = pareto_front(obj, block=17)
    for i in range(len(obj)):
        dominated = np.any(np.all(obj <= obj[i], axis=1) & np.any(obj < obj[i], axis=1))
        assert mask[i] == (not dominated)


def test_weight_sensitivity_switch_points_are_exact():
    rng = np.random.default_rng(2)
    aw = rng.uniform(0.1, 1.0, size=(40, 6))
    W = np.diag([1.0, 1.0, 1.0, 1.0, 1.0, 1.0])
    groups = {"pilot": [0, 1], "crew": [2, 3], "patient": [4], "equipment": [5]}
    best, sens = weight_sensitivity(aw, W, groups)
    assert best == int(np.argmin(vibration_index(aw, W)))
    for s in sens:
        Wg = W.copy()
        for t in (s.low * 1.001 if s.low > 0 else None, s.high * 0.999 if np.isfinite(s.high) else None):
            if t is None:
                continue
            Wt = W.copy()
            Wt[groups[s.group], groups[s.group]] *= t
            assert int(np.argmin(vibration_index(aw, Wt))) == best
        if np.isfinite(s.high):
            Wg[groups[s.group], groups[s.group]] *= s.high * 1.001
            assert int(np.argmin(vibration_index(aw, Wg))) == s.above
        if s.below is not None:
            Wl = W.copy()
            Wl[groups[s.group], groups[s.group]] *= s.low * 0.999
            assert int(np.argmin(vibration_index(aw, Wl))) == s.below


def test_limits_exclude_layouts_and_the_ranking_skips_them(toy):
    cabin, layouts, plants, exc = toy
    aw, tables = _fast(cabin, layouts, plants[0], exc, toy_builder)
    cols = tuple(c for t in tables for c in t.columns)
    W = np.eye(6)
    starts = np.cumsum([0] + [len(t.columns) for t in tables])[:-1]
    y = aw[0][:, [s + t.primary for s, t in zip(starts, tables)]]
    vi = vibration_index(y, W)
    best = int(np.argmin(vi))
    head = [i for i, c in enumerate(cols) if c.output == "head.z:acc"][0]
    lim = Limit("patient", float(aw[0, best, head]) * 0.999, "head.z:acc")
    viol = limit_violations(aw[0], cols, [lim])[:, 0]
    assert viol[best]
    order = rank_order(vi, ~viol)
    assert order[0] != best and not viol[order[0]]
    assert list(order[-int(viol.sum()):]) == sorted(np.flatnonzero(viol), key=lambda i: vi[i])
    rob = phase_robustness(vibration_index(aw[1:][..., [s + t.primary for s, t in zip(starts, tables)]], W),
                           float(vi[0]))
    assert rob.p_best.sum() == pytest.approx(1.0)
    assert np.all(rob.spread[:, 0] <= rob.spread[:, 2]) and np.all(rob.spread[:, 2] <= rob.spread[:, 4])


# ----------------------------------------------------------------------------- the demo helicopter
@pytest.fixture(scope="module")
def demo():
    from hems_vibration.layouts.study import load_study

    return load_study(DEMO)


def test_demo_fast_path_equals_closed_loop_every_layout_both_plants(demo):
    exc = demo.conditions[0].with_sampled_phases(2, seed=11)
    dofs = [demo.cabin.dof(p) for p in demo.cabin.labels]
    tables = ev.subject_tables(demo.layouts, exc.freqs_hz, demo.builder)
    assert [p.plant_id for p in demo.plants] == ["nominal", "modified"]
    for plant in demo.plants:
        aw = ev.evaluate_choice(ev.plant_compliance(plant, dofs, exc), tables, demo.layouts.choice)
        for i, lay in enumerate(demo.layouts):
            ref = ev.closed_loop_aw(plant, exc, demo.cabin, lay, demo.builder)
            np.testing.assert_allclose(aw[:, i], ref, rtol=1e-9, atol=0, err_msg=f"{plant.plant_id} {lay.layout_id}")
    # the patient's head-alone rating (Wj) is reported beside the paper's mean-cushion Wk rating
    cols = [c for t in tables for c in t.columns]
    assert [(c.output, c.weighting) for c in cols if c.subject_id == "patient"] == [
        ("mean.z:acc", "Wk"), ("head.z:acc", "Wj")]


def test_demo_modified_plant_is_absorbers_as_feedback_elements(demo):
    nominal, modified = demo.plants
    assert modified.vehicle is nominal.vehicle and not nominal.elements
    assert [e.role for e in modified.elements] == ["absorber"] * 4
    assert {d for e in modified.elements for d in e.dofs} == {
        f"strut{i}_{end}.axial" for i in range(1, 5) for end in ("gbx", "af")}
    from hems_vibration.layouts.study import run_study

    res = run_study(demo, phase_samples=0, progress=False)
    r_n = res.ranking("nominal", "cruise", "equal")
    r_m = res.ranking("modified", "cruise", "equal")
    # same layouts, same normalisation (the nominal baseline), different numbers
    assert r_n.baseline_vi == r_m.baseline_vi and r_n.vi_norm[demo.baseline] == pytest.approx(1.0)
    assert np.all(np.abs(r_m.vi / r_n.vi - 1) > 1e-3)
    # and the absorbers alone, coupled by the dynamics core, reproduce them
    from hems_vibration.coupling import couple

    folded = ev.Plant("folded", couple(nominal.vehicle, modified.elements))
    exc = demo.conditions[0]
    dofs = [demo.cabin.dof(p) for p in demo.cabin.labels]
    tables = ev.subject_tables(demo.layouts, exc.freqs_hz, demo.builder)
    aw_f = ev.evaluate_choice(ev.plant_compliance(folded, dofs, exc), tables, demo.layouts.choice)
    np.testing.assert_allclose(aw_f[0], res.aw[1, 0, 0], rtol=1e-9)


def test_demo_harmonic_rating_equals_time_domain_rating_of_best_layout(demo):
    """Closed loop with rating outputs, simulated by the streaming simulator from
    the discrete steady state, rated by the streaming ISO rater."""
    import scipy.linalg

    from hems_vibration.layouts.study import run_study
    from hems_vibration.rating_stream import StreamingRater
    from hems_vibration.simulate import StreamingSimulator, discretize_zoh

    res = run_study(demo, phase_samples=0, progress=False)
    r = res.ranking("nominal", "cruise", "equal")
    lay = demo.layouts.layout(r.best)
    exc = demo.conditions[0]
    elements = ev.layout_elements(demo.cabin, lay, demo.builder)
    cl = ev.closed_loop_model(demo.plants[0], elements, with_rating=True)
    names = [f"{c.subject_id}/{c.output}" for c in res.columns]
    sys_ = cl.select(outputs=names, inputs=list(exc.inputs))
    fs, f0 = 2000.0, float(exc.freqs_hz[0])
    F = exc.amplitudes[0, 0]  # complex peak loads at Nb/rev
    d = discretize_zoh(sys_, fs)
    z = np.exp(2j * np.pi * f0 / fs)
    # discrete steady state (balanced: the stretcher's stiff states scale the matrix badly)
    Ab, (sc, _) = scipy.linalg.matrix_balance(d.Ad, permute=False, separate=True)
    X = sc * np.linalg.solve(z * np.eye(Ab.shape[0]) - Ab, (d.Bd @ F) / sc)
    sim = StreamingSimulator(sys_, fs, x0=X.real)
    n = int(6 * fs)
    t = np.arange(n) / fs
    u = (F[None, :] * np.exp(2j * np.pi * f0 * t)[:, None]).real
    rater = StreamingRater(names, fs, [c.weighting for c in res.columns], [c.k for c in res.columns],
                           settle_s=2.0)
    for a in range(0, n, 500):  # blocks, as a node would stream them
        rater.update(sim.step(u[a : a + 500]))
    aw_time = np.array([x.aw for x in rater.results()])
    np.testing.assert_allclose(aw_time, res.aw[0, 0, 0, r.best], rtol=5e-3)
