"""Hub-load sources and the strut <-> hub-load maps through the demo helicopter."""

from __future__ import annotations

import numpy as np
import pytest
import scipy.signal

from hems_vibration.errors import InputError
from hems_vibration.vehicle.demo_helicopter import load_demo_helicopter
from hems_vibration.vehicle.sources import (G0, HUB_FORCES, HubLoads, HubLoadWarning, equivalent_hub_loads,
                                            forward_phasors, harmonic_phasors, harmonic_response_series,
                                            rotor_phase, table5_hub_loads)


@pytest.fixture(scope="module")
def heli():
    return load_demo_helicopter()


def struts_of(h):
    return [f"{s.name}:elongation" for s in h.struts]


def test_table5_loads_in_percent_of_tow_weight():
    loads = table5_hub_loads(6500.0, 25.0)
    w = 6500.0 * G0
    assert loads.channels == HUB_FORCES and loads.orders == (1,)
    assert np.allclose(loads.amplitudes()[0], [0.036 * w, 0.014 * w, 0.164 * w], rtol=1e-12)
    assert np.all(np.angle(loads.phasors) == 0)
    assert loads.units == ("N", "N", "N")
    l2 = table5_hub_loads(two_nb=True, phases_deg=(90.0, -30.0, 0.0))
    assert l2.orders == (1, 2) and np.allclose(l2.frequencies_hz, [25.0, 50.0])
    assert np.allclose(np.rad2deg(np.angle(l2.phasors[0])), [90.0, -30.0, 0.0])
    assert np.allclose(l2.amplitudes()[1], l2.amplitudes()[0] / 4)
    with pytest.raises(InputError, match="3 values"):
        table5_hub_loads(percent_tow=(1.0, 2.0))
    with pytest.raises(InputError, match="unknown channel"):
        HubLoads((1,), 25.0, ("hub.fq",), np.ones((1, 1)))


def test_sampled_loads_are_the_phasors_in_time():
    loads = table5_hub_loads(phases_deg=(40.0, 0.0, 0.0))
    fs, n = 1000.0, 400
    x = loads.sample(fs, n, first_sample_index=1000)
    t = (1000 + np.arange(n)) / fs
    A = loads.amplitudes()[0]
    assert np.allclose(x[:, 0], A[0] * np.cos(2 * np.pi * 25 * t + np.deg2rad(40)), atol=1e-9 * A[2])
    assert np.allclose(x[:, 2], A[2] * np.cos(2 * np.pi * 25 * t), atol=1e-9 * A[2])
    # constant speed ratio: the harmonic moves to 25.5 Hz; amplitude scaling; noise level
    x = loads.sample(fs, n, speed_ratio=1.02, amplitude_scale=0.5)
    assert np.allclose(x[:, 2], 0.5 * A[2] * np.cos(2 * np.pi * 25.5 * np.arange(n) / fs), atol=1e-9 * A[2])
    xn = loads.sample(fs, 20000, noise_rms=100.0, seed=3) - loads.sample(fs, 20000)
    assert np.std(xn) == pytest.approx(100.0, rel=0.02)


def test_rotor_phase_integrates_the_speed():
    t = np.arange(0, 4, 1e-3)
    r = 1.0 + 0.005 * t  # linear ramp: trapezoid rule is exact
    assert np.allclose(rotor_phase(t, 25.0, r), 2 * np.pi * 25 * (t + 0.0025 * t**2), rtol=0, atol=1e-9)
    assert np.allclose(rotor_phase(t, 25.0, lambda tt: 1.0 + 0.005 * tt), 2 * np.pi * 25 * (t + 0.0025 * t**2))


def test_forward_map_matches_direct_fe(heli):
    loads = table5_hub_loads()
    outs = struts_of(heli) + ["3L.z:acc", "5R.z:acc"]
    P = forward_phasors(heli.rom, loads, outs)
    G = heli.fe.direct_freqresp([25.0], outs, list(HUB_FORCES))[0]
    ref = G @ loads.phasors[0]
    assert np.abs(P[0] - ref).max() / np.abs(ref).max() < 0.02


def test_strut_round_trip_with_sensor_noise_recovers_hub_forces(heli):
    """Hub forces -> strut elongations (+1 % rms sensor noise) -> equivalent hub forces within 2 %."""
    loads = table5_hub_loads(two_nb=True, phases_deg=(30.0, -60.0, 0.0))
    fs, n = 2000.0, 8000
    y = harmonic_response_series(heli.rom, loads, struts_of(heli), fs, n)
    rng = np.random.default_rng(7)
    y_noisy = y + 0.01 * np.std(y, axis=0) * rng.standard_normal(y.shape)
    phase = rotor_phase(np.arange(n) / fs, loads.nb_rev_hz)
    P = harmonic_phasors(y_noisy, phase, orders=loads.orders)
    est = equivalent_hub_loads(heli.rom, P, loads.frequencies_hz, struts_of(heli), orders=loads.orders,
                               moments=())
    assert est.loads.channels == HUB_FORCES and est.undetermined == ()
    err = np.abs(est.loads.phasors - loads.phasors) / np.abs(loads.phasors)
    assert err[0].max() < 0.02, err  # Nb/rev: every component within 2 % of itself
    # 2Nb/rev strut signals are ~20x smaller than the noise-setting Nb/rev ones: each component
    # within 2 % of that harmonic's resultant
    e2 = np.abs(est.loads.phasors[1] - loads.phasors[1]) / np.linalg.norm(loads.phasors[1])
    assert e2.max() < 0.02, e2
    # phasor-level noise of 1 % on every strut: error within 2 % of the resultant hub force
    P0 = forward_phasors(heli.rom, loads, struts_of(heli))
    Pn = P0 * (1 + 0.01 * (rng.standard_normal(P0.shape) + 1j * rng.standard_normal(P0.shape)) / np.sqrt(2))
    est = equivalent_hub_loads(heli.rom, Pn, loads.frequencies_hz, struts_of(heli), orders=loads.orders,
                               moments=())
    e = np.abs(est.loads.phasors - loads.phasors).max(axis=1) / np.linalg.norm(loads.phasors, axis=1)
    assert e.max() < 0.02


def test_moments_only_where_the_struts_determine_them(heli):
    loads = table5_hub_loads()
    P = forward_phasors(heli.rom, loads, struts_of(heli))
    with pytest.warns(HubLoadWarning, match=r"hub\.mx.*hub\.my|hub\.my.*hub\.mx"):
        est = equivalent_hub_loads(heli.rom, P, loads.frequencies_hz, struts_of(heli))
    # pitch/roll moments are confounded with fx/fy through the hub height (4 struts, 4 equations)
    assert set(est.undetermined) == {"hub.mx", "hub.my"}
    assert est.loads.channels[:3] == HUB_FORCES
    assert np.all(est.condition < 30)
    assert np.allclose(est.loads.phasors[0, :3], loads.phasors[0], rtol=1e-8)
    assert np.abs(est.loads.phasors[0, 3:]).max() < 1e-6 * np.abs(loads.phasors).max()
    assert est.residual.max() < 1e-10


def test_too_few_struts_is_an_error(heli):
    loads = table5_hub_loads()
    P = forward_phasors(heli.rom, loads, struts_of(heli)[:2])
    with pytest.raises(InputError, match="do not determine the three hub forces"):
        equivalent_hub_loads(heli.rom, P, loads.frequencies_hz, struts_of(heli)[:2])
    with pytest.raises(InputError, match=r"must be \[1 harmonics x 4 struts\]"):
        equivalent_hub_loads(heli.rom, P, loads.frequencies_hz, struts_of(heli))


def test_quasi_steady_series_matches_time_simulation_under_speed_change(heli):
    """Rotor speed ramp 1.00 -> 1.02: quasi-steady synthesis vs an exact (FOH) time simulation."""
    loads = table5_hub_loads()
    outs = struts_of(heli)[:2] + ["3L.z:acc"]
    sub = heli.rom.select(outputs=outs, inputs=list(HUB_FORCES))
    fs, n = 4000.0, 12000
    t = np.arange(n) / fs
    ratio = 1.0 + 0.02 * t / t[-1]
    y_qs = harmonic_response_series(heli.rom, loads, outs, fs, n, speed_ratio=ratio)
    u = loads.sample(fs, n, speed_ratio=ratio)
    # start from the steady state of the initial harmonic so only the speed change matters
    s0 = 2j * np.pi * 25.0
    X = np.linalg.solve(s0 * np.eye(sub.n_states) - sub.A, sub.B @ loads.phasors[0])
    _, y_sim, _ = scipy.signal.lsim((sub.A, sub.B, sub.C, sub.D), u, t, X0=X.real, interp=True)
    err = np.abs(y_sim - y_qs).max(axis=0) / np.abs(y_sim).max(axis=0)
    assert err.max() < 0.03, err
