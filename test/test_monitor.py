"""hems-vibration monitor: the table (pure rendering) and the live command against a publisher process."""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from types import SimpleNamespace

from hems_vibration import diagnostics as dg
from hems_vibration.cli import main
from hems_vibration.nodes.monitor import MonitorState, render

PROCS = Path(__file__).parent / "procs"
CLI = str(Path(sys.executable).with_name("hems-vibration"))


def _stamp(sec: int) -> SimpleNamespace:
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=500_000_000))


def test_render_shows_vi_ratings_diagnostics_and_ranking() -> None:
    st = MonitorState()
    assert "waiting for /hems/vi" in render(st, 0.0)
    st.vi = SimpleNamespace(header=_stamp(7), layout_id="L2", cost_id="patient", vi=0.042,
                            subject_ids=["pilot1", "patient"], aw=[0.1, 0.2], cost=[1.0, 0.0])
    st.vi_wall_s = 99.0
    st.ratings["patient"] = SimpleNamespace(subject_id="patient", role="patient", location="3L-3R",
                                            weighting="Wk", k_factor=1.0, exposure_s=7.0, aw=0.2, a8=0.2,
                                            mtvv=0.3, vdv=0.4, crest_factor=2.5, comfort="not uncomfortable")
    s = dg.subject_status("patient", aw=1.2, a8=1.2, exposure_s=7.0)
    st.diagnostics[s.name] = s
    st.ranking = SimpleNamespace(header=_stamp(7), plant_id="nominal", cost_id="patient", baseline_layout_id="L1",
                                 layouts=[SimpleNamespace(layout_id="L5", vi=0.03, vi_normalized=0.75)])
    text = render(st, 100.0)
    assert "VI 0.042 (m/s^2)^2  layout L2  cost patient  data t=7.500 s  (1.0 s ago" in text
    assert any(line.startswith("patient") and "3L-3R" in line and "0.2000" in line and "not uncomfortable" in line
               for line in text.splitlines())
    assert "ERROR subject patient: A(8) 1.200 m/s^2 above the EU limit value" in text
    assert "1. L5       VI       0.03  normalized  0.7500" in text


def test_monitor_shows_vi_of_another_process_and_stops_on_sigint(ros_procs) -> None:
    ros_procs.python("pub", PROCS / "mon_pub.py", ready="READY")
    mon = ros_procs.start("monitor", [CLI, "monitor", "--no-tty", "--period", "0.2"], ready="==== monitor")
    mon.wait_for(r"^VI 0.0123457 \(m/s\^2\)\^2  layout L3  cost equal", 30)
    mon.wait_for(r"^pilot1 +pilot +1L +Wk .* 0\.6000 +0\.600 .*a little uncomfortable; fairly uncomfortable", 30)
    mon.wait_for(r"WARN +subject pilot1: A\(8\) 0\.600 m/s\^2 above the EU action value", 30)
    mon.wait_for(r"^ +1\. L3 ", 30)  # transient-local ranking published before the monitor started
    assert mon.stop(10, sig=signal.SIGINT) == 0
    assert "Traceback" not in mon.output()


def test_monitor_once_prints_one_table(ros_procs) -> None:
    ros_procs.python("pub", PROCS / "mon_pub.py", ready="READY")
    mon = ros_procs.start("monitor", [CLI, "monitor", "--once", "--timeout", "30"])
    assert mon.wait(60) == 0
    out = mon.output()
    assert "VI 0.0123457" in out and "==== monitor" not in out


def test_monitor_once_without_graph_fails_and_rejects_bad_input(capsys) -> None:
    assert main(["monitor", "--once", "--timeout", "0.3"]) == 1
    assert "no message on /hems/vi within 0.3 s" in capsys.readouterr().err
    assert main(["monitor", "--period", "0"]) == 2
