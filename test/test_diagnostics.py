"""Diagnostic levels at the EU 2002/44/EC thresholds, staleness, gaps, and the ROS message."""

from __future__ import annotations

import math
import subprocess
import sys

import pytest

from hems_vibration import diagnostics as dg

ABOVE = math.inf


def up(x: float) -> float:
    return math.nextafter(x, ABOVE)


@pytest.mark.parametrize(("a8", "level"), [
    (0.0, dg.OK), (0.49, dg.OK), (0.5, dg.OK), (up(0.5), dg.WARN), (1.0, dg.WARN),
    (1.15, dg.WARN), (up(1.15), dg.ERROR), (3.0, dg.ERROR)])
def test_exposure_levels_at_eu_action_and_limit_values(a8: float, level: int) -> None:
    # Directive 2002/44/EC Art. 3: action value 0.5 m/s^2, limit value 1.15 m/s^2, "exceeded" = strictly above
    assert dg.exposure_level(a8) == level
    s = dg.subject_status("pilot1", aw=a8, a8=a8, exposure_s=60.0)
    assert s.level == level and s.name == "subject pilot1" and s.hardware_id == "pilot1"
    assert s.value("a8") == f"{a8:.6g}"


@pytest.mark.parametrize(("aw", "labels"), [
    (0.2, "not uncomfortable"),
    (0.315, "a little uncomfortable"),
    (0.55, "a little uncomfortable; fairly uncomfortable"),
    (0.9, "fairly uncomfortable; uncomfortable"),
    (2.2, "very uncomfortable; extremely uncomfortable")])
def test_comfort_labels_from_aw_iso2631_annex_c(aw: float, labels: str) -> None:
    s = dg.subject_status("crew1", aw=aw, a8=0.1, exposure_s=10.0)
    assert s.value("comfort") == labels and s.message.endswith(labels)
    assert dg.subject_status("crew1", aw=aw, a8=0.1, exposure_s=10.0, comfort=("x", "y")).value("comfort") == "x; y"


def test_lost_samples_warn_but_do_not_hide_an_error() -> None:
    s = dg.subject_status("patient", aw=0.2, a8=0.2, exposure_s=9.5, lost_samples=500, lost_s=0.5)
    assert s.level == dg.WARN and "500 samples lost" in s.message and s.value("lost_samples") == "500"
    s = dg.subject_status("patient", aw=2.0, a8=2.0, exposure_s=9.5, lost_samples=1, lost_s=0.001)
    assert s.level == dg.ERROR
    assert dg.subject_status("p", aw=math.nan, a8=0.1, exposure_s=1.0).level == dg.ERROR


def test_stale_inputs_by_wall_time() -> None:
    assert dg.input_status("/hems/floor_accel", None, 100.0, 2.0).level == dg.STALE
    assert dg.input_status("/hems/floor_accel", 98.0, 100.0, 2.0).level == dg.OK  # exactly the limit
    assert dg.input_status("/hems/floor_accel", 97.9, 100.0, 2.0).level == dg.STALE
    watch = dg.InputWatch(2.0, expected=["/a", "/b"])
    watch.seen("/a", 10.0)
    assert [(s.name, s.level) for s in watch.statuses(11.0)] == [("input a", dg.OK),
                                                                 ("input b", dg.STALE)]
    assert [s.level for s in watch.statuses(12.5)] == [dg.STALE, dg.STALE]
    assert dg.summary_level(watch.statuses(11.0)) == dg.STALE and dg.summary_level([]) == dg.OK


def test_to_diagnostic_array_round_trip() -> None:
    statuses = [dg.subject_status("pilot1", aw=0.7, a8=0.7, exposure_s=30.0, role="pilot", location="1L"),
                dg.input_status("/hems/floor_accel", None, 0.0, 1.0)]
    msg = dg.to_diagnostic_array(statuses, 12_345_678_901)
    assert (msg.header.stamp.sec, msg.header.stamp.nanosec) == (12, 345_678_901)
    from diagnostic_msgs.msg import DiagnosticStatus
    assert msg.status[0].level == DiagnosticStatus.WARN and msg.status[1].level == DiagnosticStatus.STALE
    assert [dg.from_diagnostic_status(s) for s in msg.status] == statuses
    # published by a node: its fully qualified name once, before the status's own name
    named = dg.to_diagnostic_array(statuses, 0, "/heli1/rater")
    assert [s.name for s in named.status] == ["/heli1/rater: subject pilot1", "/heli1/rater: input hems/floor_accel"]


def test_module_imports_without_ros() -> None:
    code = ("import sys; sys.modules['rclpy'] = None; sys.modules['diagnostic_msgs'] = None; "
            "import hems_vibration.diagnostics as d; print(d.subject_status('a', aw=1, a8=1, exposure_s=1).level)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "1"


def test_fault_log_counts_rules_and_names_the_latest_rejections() -> None:
    from hems_vibration.block_gate import Rejection

    log = dg.FaultLog("subject_pilot1", keep=2)
    assert log.status().level == dg.OK and log.dropped == 0
    for seq, rule in ((3, "non-finite"), (5, "data-shape"), (9, "non-finite")):
        log.record(Rejection("/hems/floor_accel", seq, rule, "detail", "pilot1"))
    s = log.status()
    assert (s.name, s.level, s.hardware_id) == ("faults", dg.WARN, "subject_pilot1")
    assert s.value("dropped") == "3" and s.value("dropped.non-finite") == "2" and s.value("dropped.data-shape") == "1"
    assert s.value("rejected.0").startswith("topic=/hems/floor_accel sequence=5 rule=data-shape subject=pilot1")
    assert "sequence=9 rule=non-finite" in s.value("rejected.1") and "rejected.2" not in dict(s.values)
    assert "3 blocks dropped (data-shape 1, non-finite 2)" in s.message


def test_vi_status_names_missing_subjects() -> None:
    ok = dg.vi_status("L1", ["pilot1", "crew1"], {})
    assert ok.level == dg.OK and ok.value("complete") == "true" and ok.value("missing") == ""
    s = dg.vi_status("L1", ["pilot1", "crew1", "patient"], {"patient": 3.5, "crew1": 2.0})
    assert s.level == dg.WARN and s.value("complete") == "false" and s.value("missing") == "crew1,patient"
    assert s.value("missing_since_s.patient") == "3.5" and "crew1 since 2.000 s" in s.message
    watch = dg.InputWatch(2.0)
    assert watch.stale("/a", 0.0)
    watch.seen("/a", 1.0)
    assert not watch.stale("/a", 3.0) and watch.stale("/a", 3.01)
