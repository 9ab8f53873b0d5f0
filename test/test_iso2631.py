"""ISO 2631-1 metrics against analytic sine oracles, exposure arithmetic, comfort, posture, harmonic rating."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hems_vibration import iso2631 as iso
from hems_vibration.rating_stream import rate_record
from hems_vibration.weighting import apply_weighting_fft, frequency_response

FS = 1000.0


def sine(f: float, amp: float, seconds: float, fs: float = FS) -> np.ndarray:
    t = np.arange(int(round(seconds * fs))) / fs
    return amp * np.sin(2 * np.pi * f * t)


@pytest.mark.parametrize("f", [1.0, 4.0, 12.5, 25.0, 63.0])
def test_sine_oracles_streaming(f):
    """Digital weighting, start-up excluded: rms, crest factor, VDV, running rms of a steady sine."""
    amp, settle, T = 2.0, 10.0, 20.0
    (r,) = rate_record(sine(f, amp, settle + T), FS, ["z"], "Wk", settle_s=settle)
    w = abs(frequency_response("Wk", f))
    assert r.exposure_s == pytest.approx(T, abs=1e-12)
    assert r.aw == pytest.approx(w * amp / math.sqrt(2), rel=0.005)
    assert r.crest_factor == pytest.approx(math.sqrt(2), rel=0.01)
    assert r.vdv == pytest.approx(w * amp * (3 * T / 8) ** 0.25, rel=0.005)
    assert r.running_rms == pytest.approx(r.aw, rel=0.005)
    assert r.mtvv == pytest.approx(r.aw, rel=0.01)
    # exponential: a^2 = m (1 - cos 2wt) through 1/(1 + s tau) ripples by r = 1/sqrt(1 + (2 w tau)^2)
    ripple = 1.0 / math.sqrt(1.0 + (4 * math.pi * f * iso.TAU_S) ** 2)
    assert r.mtvv_exp == pytest.approx(r.aw * math.sqrt(1.0 + ripple), rel=0.005)
    assert r.aw * math.sqrt(1.0 - ripple) * 0.995 <= r.running_rms_exp <= r.mtvv_exp


def test_sine_oracles_functions_on_fft_weighted_signal():
    """The array functions, on an exactly steady weighted sine (FFT, whole periods)."""
    f, amp, T = 25.0, 1.5, 16.0
    aw_sig = apply_weighting_fft(sine(f, amp, T), FS, "Wk")
    w = abs(frequency_response("Wk", f))
    assert iso.rms(aw_sig) == pytest.approx(w * amp / math.sqrt(2), rel=1e-9)
    assert iso.crest_factor(aw_sig) == pytest.approx(math.sqrt(2), rel=0.01)
    assert iso.vdv(aw_sig, FS) == pytest.approx(w * amp * (3 * T / 8) ** 0.25, rel=1e-6)
    rr = iso.running_rms(aw_sig, FS)
    assert rr[int(FS):] == pytest.approx(iso.rms(aw_sig), rel=1e-6)  # 25 whole periods per window
    rre = iso.running_rms(aw_sig, FS, method="exponential")
    assert rre[-1] == pytest.approx(iso.rms(aw_sig), rel=0.005)
    assert iso.mtvv(aw_sig, FS) == pytest.approx(iso.rms(aw_sig), rel=1e-6)


def test_running_rms_linear_against_brute_force_and_exponential_against_step():
    rng = np.random.default_rng(5)
    fs = 50.0
    x = rng.standard_normal((400, 2))
    n = iso.window_samples(fs)
    brute = np.array([[math.sqrt(np.sum(x[max(0, i - n + 1):i + 1, j] ** 2) / n) for j in range(2)]
                      for i in range(len(x))])
    assert np.allclose(iso.running_rms(x, fs), brute, rtol=1e-12)
    # a^2 = 1 switched on at t = 0: Eq. 3 gives 1 - exp(-t/tau) for the mean square
    step = np.ones(1000)
    ms = iso.running_rms(step, FS, method="exponential") ** 2
    t = np.arange(1, 1001) / FS
    assert np.allclose(ms, 1 - np.exp(-t / iso.TAU_S), atol=1e-12)
    with pytest.raises(ValueError):
        iso.running_rms(x, fs, method="peak")


def test_same_aw_in_g_and_in_ms2():
    g_sig = sine(25.0, 0.05, 12.0)  # in g
    (in_g,) = rate_record(iso.to_si(g_sig, "g"), FS, ["z"], "Wk")
    (in_si,) = rate_record(g_sig * 9.80665, FS, ["z"], "Wk")
    assert in_g.aw == pytest.approx(in_si.aw, rel=1e-14)
    assert in_g.aw == pytest.approx(abs(frequency_response("Wk", 25.0)) * 0.05 * 9.80665 / math.sqrt(2), rel=0.01)


def test_msdv_with_wf():
    f, amp, settle, T = 0.16, 1.0, 60.0, 200.0
    fs = 20.0
    (r,) = rate_record(sine(f, amp, settle + T, fs), fs, ["z"], "Wf", msdv=True, settle_s=settle)
    wf = abs(frequency_response("Wf", f))
    assert r.msdv == pytest.approx(wf * amp / math.sqrt(2) * math.sqrt(T), rel=0.01)
    assert r.msdv == pytest.approx(r.aw * math.sqrt(T), rel=1e-9)
    assert iso.msdv(np.full(100, 2.0), 10.0) == pytest.approx(2.0 * math.sqrt(10.0), rel=1e-14)


def test_a8_of_two_exposures_is_the_energy_sum():
    rng = np.random.default_rng(2)
    a = rng.standard_normal(7200) * 0.7
    b = rng.standard_normal(3600) * 1.9
    fs = 2.0
    ta, tb = len(a) / fs, len(b) / fs
    two = iso.daily_exposure([iso.rms(a), iso.rms(b)], [ta, tb])
    joined = iso.a8(iso.rms(np.concatenate([a, b])), ta + tb)
    assert two == pytest.approx(joined, rel=1e-12)
    assert two == pytest.approx(math.hypot(iso.a8(iso.rms(a), ta), iso.a8(iso.rms(b), tb)), rel=1e-12)
    assert iso.a8(0.5, iso.EIGHT_HOURS_S) == 0.5
    assert iso.a8(1.0, 2 * 3600.0) == pytest.approx(0.5, rel=1e-15)
    assert iso.vdv_total([iso.vdv(a, fs), iso.vdv(b, fs)]) == pytest.approx(iso.vdv(np.concatenate([a, b]), fs),
                                                                            rel=1e-12)
    assert iso.vdv_daily(2.0, 3600.0, 16 * 3600.0) == pytest.approx(4.0, rel=1e-15)


def test_eu_action_and_limit_values():
    assert (iso.EU_ACTION_A8, iso.EU_LIMIT_A8, iso.EU_ACTION_VDV, iso.EU_LIMIT_VDV) == (0.5, 1.15, 9.1, 21.0)
    assert iso.eu_assessment(0.4) == iso.EUAssessment(0.4, None, False, False)
    assert iso.eu_assessment(0.6).exceeds_action and not iso.eu_assessment(0.6).exceeds_limit
    assert iso.eu_assessment(1.2).exceeds_limit
    assert iso.eu_assessment(vdv_value=10.0).exceeds_action and not iso.eu_assessment(vdv_value=10.0).exceeds_limit
    assert iso.eu_assessment(0.1, 22.0).exceeds_limit
    with pytest.raises(ValueError):
        iso.eu_assessment()
    value, axis = iso.eu_daily_a8(0.4, 0.1, 0.5, iso.EIGHT_HOURS_S)
    assert axis == "x" and value == pytest.approx(0.56, rel=1e-14)


@pytest.mark.parametrize("aw, labels", [
    (0.0, ("not uncomfortable",)),
    (0.3, ("not uncomfortable",)),
    (0.315, ("a little uncomfortable",)),
    (0.55, ("a little uncomfortable", "fairly uncomfortable")),
    (0.7, ("fairly uncomfortable",)),
    (0.9, ("fairly uncomfortable", "uncomfortable")),
    (1.3, ("uncomfortable", "very uncomfortable")),
    (2.0, ("very uncomfortable",)),
    (2.2, ("very uncomfortable", "extremely uncomfortable")),
    (5.0, ("extremely uncomfortable",)),
])
def test_comfort_labels_every_overlapping_band(aw, labels):
    assert iso.comfort_labels(aw) == labels


def test_comfort_rejects_nonsense():
    for bad in (-0.1, math.nan, math.inf):
        with pytest.raises(ValueError):
            iso.comfort_labels(bad)


def test_validity_flags_from_a_shock():
    fs = 1000.0
    x = sine(25.0, 0.1, 30.0)
    x[15000] = 10.0  # one shock
    (r,) = rate_record(x, fs, ["z"], "band", settle_s=0.0)
    assert r.crest_factor > 9 and r.flags.crest_factor_above_9
    assert r.flags.mtvv_ratio_above_1_5 == (r.mtvv / r.aw > 1.5)
    assert r.flags.vdv_ratio_above_1_75 == (r.vdv / (r.aw * r.exposure_s**0.25) > 1.75)
    assert not r.flags.basic_method_valid
    calm = iso.validity_flags(1.0, 3.0, 1.2, 1.6 * 100**0.25, 100.0)
    assert calm.basic_method_valid
    assert iso.validity_flags(1.0, 3.0, 1.6, 1.0, 100.0).mtvv_ratio_above_1_5
    assert iso.validity_flags(1.0, 3.0, 1.0, 1.8 * 100**0.25, 100.0).vdv_ratio_above_1_75


def test_posture_factors_and_vector_sum():
    seat = iso.posture_factors("seated_seat")
    assert (seat["x"].k, seat["y"].k, seat["z"].k) == (1.0, 1.0, 1.0)
    assert (seat["x"].weighting, seat["z"].weighting) == ("Wd", "Wk")
    back = iso.posture_factors("seated_backrest")
    assert (back["x"].k, back["y"].k, back["z"].k) == (0.8, 0.5, 0.4) and back["x"].weighting == "Wc"
    feet = iso.posture_factors("seated_feet")
    assert (feet["x"].k, feet["y"].k, feet["z"].k) == (0.25, 0.25, 0.4)
    assert all(v.k == 1.0 for v in iso.posture_factors("standing_floor").values())
    assert all(v.k == 1.0 for v in iso.posture_factors("recumbent").values())
    health = iso.posture_factors("seated_health")
    assert (health["x"].k, health["y"].k, health["z"].k) == (1.4, 1.4, 1.0)
    assert iso.vector_sum(0.3, 0.4, 1.2) == pytest.approx(1.3, rel=1e-15)
    assert iso.vector_sum(0.3, 0.4, 1.2, k=(1.4, 1.4, 1.0)) == pytest.approx(math.sqrt(0.42**2 + 0.56**2 + 1.44),
                                                                             rel=1e-15)
    assert np.allclose(iso.vector_sum(np.array([3.0, 0.0]), np.array([4.0, 0.0]), np.array([0.0, 2.0])), [5.0, 2.0])


def test_harmonic_aw_equals_time_domain_rating():
    fs, T = 1000.0, 8.0  # whole periods of every line below
    t = np.arange(int(fs * T)) / fs
    freqs = np.array([6.25, 12.5, 25.0, 50.0])
    amps = np.array([[0.3 + 0.1j, 0.2], [0.05j, 0.1], [1.0 - 0.5j, 0.7j], [0.2, -0.3]])  # (n_freq, 2)
    x = np.real(amps[None, :, :] * np.exp(2j * np.pi * freqs[None, :, None] * t[:, None, None])).sum(axis=1)
    k = np.array([1.0, 1.4])
    harm = iso.harmonic_aw(freqs, amps, "Wk", k)
    assert harm.shape == (2,)
    # exact steady state in the frequency domain
    assert np.allclose(harm, iso.rms(apply_weighting_fft(x, fs, "Wk") * k), rtol=1e-10)
    # the streaming rater (digital filter, start-up excluded) on the same signal
    xs = np.vstack([x, x, x])
    ratings = rate_record(xs, fs, ["a", "b"], "Wk", k, settle_s=2 * T)
    assert [r.aw for r in ratings] == pytest.approx(harm, rel=0.005)
    # 1-D amplitudes give a float; k scales
    one = iso.harmonic_aw(freqs, amps[:, 0], "Wk")
    assert isinstance(one, float) and one == pytest.approx(harm[0])
    single = iso.harmonic_aw([25.0], [2.0], "Wd", 1.4)
    assert single == pytest.approx(abs(frequency_response("Wd", 25.0)) * 1.4 * 2.0 / math.sqrt(2), rel=1e-14)


def test_harmonic_aw_rejects_repeated_frequencies_and_bad_shapes():
    with pytest.raises(ValueError, match="distinct"):
        iso.harmonic_aw([25.0, 25.0], [1.0, 1.0], "Wk")
    with pytest.raises(ValueError):
        iso.harmonic_aw([25.0, 50.0], [1.0], "Wk")
    with pytest.raises(ValueError):
        iso.harmonic_aw([-1.0], [1.0], "Wk")


def test_units():
    assert iso.to_si(np.array([1.0]), "g")[0] == 9.80665
    assert iso.to_si(np.array([1.0]), "m/s2")[0] == 1.0
    with pytest.raises(ValueError, match="unknown acceleration units"):
        iso.to_si(np.array([1.0]), "ft/s2")
