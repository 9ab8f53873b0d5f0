"""ISO 2631-1 postures, assessment and the EU 2002/44/EC daily exposure against values written out by hand."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hems_vibration import diagnostics as dg
from hems_vibration import iso2631 as iso
from hems_vibration.errors import InputError
from hems_vibration.graph_core.rater_bank import Metrics, assessed_for_exposure
from hems_vibration.rating_stream import rate_record

H = 3600.0

# ISO 2631-1:1997 Table 1 / 7.2.3 (health, seated: 1.4, 1.4, 1) and 8.2 (comfort: k = 1),
# weightings Wd horizontal, Wk vertical; written out, not read from the library
ISO_TABLE = {
    "seated-health": {"x": ("Wd", 1.4), "y": ("Wd", 1.4), "z": ("Wk", 1.0)},
    "seated-comfort": {"x": ("Wd", 1.0), "y": ("Wd", 1.0), "z": ("Wk", 1.0)},
    "standing": {"x": ("Wd", 1.0), "y": ("Wd", 1.0), "z": ("Wk", 1.0)},
    "recumbent": {"x": ("Wd", 1.0), "y": ("Wd", 1.0), "z": ("Wk", 1.0)},
}


@pytest.mark.parametrize("posture", sorted(ISO_TABLE))
def test_posture_defaults_are_iso_2631_1(posture):
    plan = iso.plan_axes(["seat_x", "accel_y", "az"], posture)
    assert not plan.assumed and plan.notices == ()
    assert plan.assessment == ("health" if posture == "seated-health" else "comfort")
    for s, axis in zip(plan.settings, "xyz"):
        assert s.axis == axis and (s.weighting, s.k) == ISO_TABLE[posture][axis] and s.source == "posture"


@pytest.mark.parametrize(("name", "axis"), [
    ("seat_z", "z"), ("accel_x", "x"), ("ax", "x"), ("AY", "y"), ("3L.x", "x"), ("acc z", "z"), ("floor-accz", "z"),
    ("time", None), ("seat", None), ("x_to_z", None), ("col0", None)])
def test_axis_from_channel_name(name, axis):
    assert iso.infer_axis(name) == axis


def test_no_posture_is_said_and_channels_without_axis_are_named():
    plan = iso.plan_axes(["ax", "ay", "az", "pedal"])
    assert plan.assumed and plan.posture == "seated-health"
    assert "no --posture given: assumed seated-health" in plan.notices[0]
    assert "ax->x, ay->y, az->z" in plan.notices[0]
    assert any("'pedal'" in n and "Wk, k=1" in n and "--axis pedal=" in n for n in plan.notices)
    assert [(s.weighting, s.k) for s in plan.settings] == [("Wd", 1.4), ("Wd", 1.4), ("Wk", 1.0), ("Wk", 1.0)]
    # a given posture never guesses: a channel of no axis is an error naming it
    with pytest.raises(InputError, match=r"column 'pedal': no axis .*--axis pedal=x\|y\|z"):
        iso.plan_axes(["ax", "pedal"], "seated-comfort")
    with pytest.raises(InputError, match="--posture 'sitting': unknown"):
        iso.plan_axes(["ax"], "sitting")


def test_axis_map_and_overrides():
    plan = iso.plan_axes(["c1", "c2", "c3"], "seated-health", axes={"c1": "z", "c2": "x", "c3": "y"},
                         weightings={"c3": "Wc"}, ks={None: 1.0})
    got = [(s.channel, s.axis, s.weighting, s.k, s.source) for s in plan.settings]
    assert got == [("c1", "z", "Wk", 1.0, "option"), ("c2", "x", "Wd", 1.0, "option"), ("c3", "y", "Wc", 1.0, "option")]
    with pytest.raises(InputError, match="--axis c1=w: the axis must be one of x, y, z"):
        iso.plan_axes(["c1"], "standing", axes={"c1": "w"})
    with pytest.raises(InputError, match="--axis zz=x: column 'zz' is not rated"):
        iso.plan_axes(["c1"], "standing", axes={"zz": "x"})


def values(aws, ks=(1.4, 1.4, 1.0), vdvs=(1.0, 1.0, 1.0), msdv=(0.1, 0.2, 0.3)):
    return [iso.AxisValues(f"seat_{a}", a, w, k, aw, v, m)
            for a, w, k, aw, v, m in zip("xyz", ("Wd", "Wd", "Wk"), ks, aws, vdvs, msdv)]


def test_vector_sum_dominant_axis_and_msdv_z():
    aws = (0.21, 0.14, 0.317)  # k a_w, m/s^2
    health = iso.assess(iso.plan_axes(["seat_x", "seat_y", "seat_z"], "seated-health"), values(aws))
    av = math.sqrt(0.21**2 + 0.14**2 + 0.317**2)  # ISO 2631-1 Eq. 10 with the k inside a_w
    assert health.vector_sum == pytest.approx(av, rel=1e-15)
    assert health.kind == "health" and health.dominant_axis == "z" and health.value == 0.317
    assert health.msdv_z == 0.3  # Annex D: vertical only
    comfort = iso.assess(iso.plan_axes(["seat_x", "seat_y", "seat_z"], "seated-comfort"), values(aws))
    assert comfort.kind == "comfort" and comfort.value == pytest.approx(av, rel=1e-15)
    assert comfort.comfort == ("a little uncomfortable",)  # a_v 0.406: Annex C 0.315-0.63
    two = iso.assess(iso.plan_axes(["seat_x", "seat_z"], "seated-health"), values(aws)[::2])
    assert two.vector_sum is None and any("no vector sum" in n for n in two.notes)


def test_eu_daily_exposure_by_hand_for_two_days():
    # a_w z 0.317 m/s^2 (Wk, k 1) over a 5 min measurement; x, y small
    aw = {"x": 1.4 * 0.05, "y": 1.4 * 0.04, "z": 0.317}
    vdv = {"x": 1.4 * 0.2, "y": 1.4 * 0.2, "z": 1.9}
    day1 = iso.daily_exposure_eu(aw, vdv, 300.0, [iso.Task("cruise", 2.5 * H)])
    # A(8) = 0.317 sqrt(2.5/8) = 0.317 * 0.5590170 = 0.1772084
    assert day1.a8 == pytest.approx(0.1772084, abs=5e-7) and day1.a8_axis == "z"
    # VDV = 1.9 (9000/300)^(1/4) = 1.9 * 2.3403473 = 4.4466599
    assert day1.vdv == pytest.approx(4.4466599, abs=5e-7) and day1.vdv_axis == "z"
    day2 = iso.daily_exposure_eu(aw, vdv, 300.0, [iso.Task("a", 4 * H), iso.Task("b", 1 * H)])
    # energy sum: 0.317 sqrt((4 + 1)/8) = 0.317 * 0.7905694 = 0.2506105
    assert day2.a8 == pytest.approx(0.2506105, abs=5e-7)
    # VDV of the day: (VDV_a^4 + VDV_b^4)^(1/4) = 1.9 (18000/300)^(1/4) = 1.9 * 2.7831577 = 5.2879996
    assert day2.vdv == pytest.approx(5.2879996, abs=5e-7)
    for d in (day1, day2):
        assert not d.eu.exceeds_action and not d.eu.exceeds_limit
        # time to reach, analytic: 8 h (0.5/0.317)^2 = 8 h * 2.4878345 = 19.90268 h,
        # 8 h (1.15/0.317)^2 = 8 h * 13.160645 = 105.28516 h
        assert d.time_to_action_a8_s / H == pytest.approx(19.90268, abs=5e-5)
        assert d.time_to_limit_a8_s / H == pytest.approx(105.28516, abs=5e-5)
        # 300 s (9.1/1.9)^4 = 300 s * 526.20039 = 43.85003 h;  300 s (21/1.9)^4 = 300 s * 14923.228 = 1243.602 h
        assert d.time_to_action_vdv_s / H == pytest.approx(43.85003, abs=5e-5)
        assert d.time_to_limit_vdv_s / H == pytest.approx(1243.602, abs=5e-3)
    # at the time to reach, the day's value is the action value
    at = iso.daily_exposure_eu(aw, vdv, 300.0, [iso.Task("t", day1.time_to_action_a8_s / 2)] * 2)
    assert at.a8 == pytest.approx(iso.EU_ACTION_A8, rel=1e-12)


def test_eu_verdicts_and_the_horizontal_factor():
    # x at 0.45 m/s^2 Wd rated with comfort k = 1: the directive's 1.4 makes it 0.63, the dominant axis
    v = [iso.AxisValues("seat_x", "x", "Wd", 1.0, 0.45, 1.0), iso.AxisValues("seat_z", "z", "Wk", 1.0, 0.5, 1.0)]
    aw, vdv, notes = iso.eu_axis_values(v)
    assert aw == {"x": pytest.approx(0.63, rel=1e-15), "z": 0.5} and notes == ()
    d = iso.daily_exposure_eu(aw, vdv, 60.0, [iso.Task("day", 8 * H)])
    assert d.a8_axis == "x" and d.a8 == pytest.approx(0.63) and d.eu.exceeds_action and not d.eu.exceeds_limit
    d = iso.daily_exposure_eu({"z": 1.2}, {"z": 1.0}, 60.0, [iso.Task("day", 8 * H)])
    assert d.eu.exceeds_limit
    # a z channel weighted otherwise has no EU value, and says why
    aw, _, notes = iso.eu_axis_values([iso.AxisValues("seat_z", "z", "Wb", 1.0, 0.5, 1.0)])
    assert aw == {} and "weighted Wb, the EU directive needs Wk" in notes[0]


@pytest.mark.parametrize(("text", "seconds"), [("2h30m", 9000.0), ("4h", 14400.0), ("45m", 2700.0), ("90s", 90.0),
                                               ("1.5h", 5400.0), ("1h15m30s", 4530.0), ("20min", 1200.0)])
def test_durations(text, seconds):
    assert iso.parse_duration(text) == seconds


@pytest.mark.parametrize("text", ["2.5", "", "h", "25h", "0m", "2h-30m", "two hours"])
def test_bad_durations_are_named(text):
    with pytest.raises(InputError, match=f"--exposure {text!r}"):
        iso.parse_duration(text)


def test_graph_a8_is_the_configured_day_and_absent_for_equipment():
    fs = 500.0
    t = np.arange(int(20 * fs)) / fs
    (r,) = rate_record(0.4 * np.sin(2 * np.pi * 5 * t), fs, ["a"], "Wk", 1.0)
    assert Metrics.of(r).a8 == pytest.approx(r.aw, rel=1e-15)  # default day of 8 h: A(8) = a_w
    assert Metrics.of(r, 2 * H).a8 == pytest.approx(r.aw * 0.5, rel=1e-15)  # sqrt(2/8)
    assert math.isnan(Metrics.of(r, None).a8)
    assert not assessed_for_exposure("equipment", "band") and not assessed_for_exposure("crew", "band")
    assert assessed_for_exposure("patient", "Wk")
    # no EU verdict, no comfort label for a box, however strong its vibration
    box = dg.subject_status("equipment1", aw=3.0, a8=math.nan, exposure_s=60.0)
    assert box.level == dg.OK and "no exposure verdict" in box.message and box.value("a8") == "none"
    person = dg.subject_status("pilot1", aw=1.2, a8=1.2, exposure_s=60.0)
    assert person.level == dg.ERROR and "EU limit value" in person.message


@pytest.mark.parametrize("settle_s", [0.0, 0.5])
def test_running_history_peaks_at_the_raters_mtvv(settle_s):
    from scipy import signal

    from hems_vibration.wbv_report import running_history
    from hems_vibration.weighting import digital_sos

    fs = 400.0
    t = np.arange(int(12 * fs)) / fs
    rng = np.random.default_rng(5)
    data = np.vstack([9.81 + 0.3 * np.sin(2 * np.pi * 6 * t) + 0.05 * rng.standard_normal(len(t)),
                      np.where((t > 5) & (t < 5.4), 1.0, 0.0) * np.sin(2 * np.pi * 3 * t)])
    rs = rate_record(data.T, fs, ["seat_z", "seat_x"], ["Wk", "Wd"], [1.0, 1.4], settle_s=settle_s)
    h = running_history(data, fs, rs, {}, settle_s)
    for j, r in enumerate(rs):
        mtvv, at = h.peak(r.channel)
        assert mtvv == pytest.approx(r.mtvv, rel=1e-9)
        # second path: filter from the lead-in mean's steady state, moving mean of squares by convolution
        sos = digital_sos(r.weighting, fs)
        zi = signal.sosfilt_zi(sos) * np.mean(data[j, :int(fs)])
        y = r.k * signal.sosfilt(sos, data[j], zi=zi)[0][int(round(settle_s * fs)):]
        ms = np.convolve(y * y, np.ones(int(fs)) / fs, mode="full")[:len(y)]
        assert mtvv == pytest.approx(math.sqrt(ms.max()), rel=1e-9)
        assert at == pytest.approx(h.time_s[int(np.argmax(ms))], abs=1 / fs)
    assert h.vector_sum is None


def test_graph_daily_exposure_parameter_scales_a8_of_people_only():
    """GraphConfig.daily_exposure_h (a graph parameter, live and offline alike): a person's
    SubjectRating.a8 is a_w sqrt(T / 8 h); a subject that is not a person has none."""
    from pathlib import Path

    from hems_vibration import pipeline as pl

    models = pl.load_models(str(Path(__file__).parent / "graph_models.py") + ":small_models")
    out = {}
    for hours in (8.0, 2.0):
        cfg = pl.GraphConfig(source="model", duration_s=3.0, block_s=0.5, daily_exposure_h=hours)
        blocks = pl.model_source(pl.table5_loads(), cfg.sample_rate_hz, cfg.duration_s, cfg.block_s)
        out[hours] = {r.subject_id: r for r in pl.Pipeline(cfg, models).run(blocks).ratings}
    people = 0
    for sid, r8 in out[8.0].items():
        r2 = out[2.0][sid]
        assert r2.metrics.aw == r8.metrics.aw
        if math.isnan(r8.a8):
            assert math.isnan(r2.a8)
        else:
            people += 1
            assert r8.a8 == pytest.approx(r8.metrics.aw, rel=1e-12)
            assert r2.a8 == pytest.approx(r8.metrics.aw * 0.5, rel=1e-12)
    assert people >= 1
    with pytest.raises(InputError, match="daily_exposure_h"):
        pl.GraphConfig(daily_exposure_h=25.0)
