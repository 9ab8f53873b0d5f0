"""hems-vibration monitor: the screen (pure rendering), and the live command against publisher processes.

The STALE test runs the monitor under a pseudo-terminal of 100 x 50 characters (what a
user's pane shows: the screen after the last redraw, ANSI codes removed) with two real
publisher processes, stops one and waits for its row to turn STALE.
"""

from __future__ import annotations

import fcntl
import os
import pty
import re
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
from pathlib import Path
from types import SimpleNamespace

import pytest

from hems_vibration import diagnostics as dg
from hems_vibration.cli import main
from hems_vibration.nodes.monitor import DEFAULT_STALE_S, MIN_STALE_S, STALE_PERIODS, MonitorState, render

PROCS = Path(__file__).parent / "procs"
CLI = str(Path(sys.executable).with_name("hems-vibration"))
ANSI = re.compile(r"\x1b\[[0-9;?]*[A-Za-z]")
CLEAR = "\x1b[H\x1b[J"


def _stamp(sec: int) -> SimpleNamespace:
    return SimpleNamespace(stamp=SimpleNamespace(sec=sec, nanosec=500_000_000))


def _rating(sid: str, role: str, aw: float, a8: float, comfort: str) -> SimpleNamespace:
    return SimpleNamespace(header=_stamp(7), subject_id=sid, role=role, location="3L-3R", weighting="Wk",
                           k_factor=1.0, exposure_s=7.0, aw=aw, a8=a8, mtvv=0.3, vdv=0.4, crest_factor=2.5,
                           comfort=comfort)


def _state() -> MonitorState:
    st = MonitorState()
    for k in range(6):  # every 0.5 s: period 0.5 s, stale after 3 x 0.5 = 1.5 s
        st.on_vi(SimpleNamespace(header=_stamp(7), layout_id="L2", cost_id="patient", vi=0.042,
                                 subject_ids=["pilot1", "patient"], aw=[0.1, 0.2], cost=[1.0, 0.0],
                                 missing_subject_ids=[]), 95.0 + 0.5 * k)
        st.on_rating(_rating("patient", "patient", 0.2, 0.2, "not uncomfortable"), 95.0 + 0.5 * k)
    # seen once, just now: no period yet
    st.on_rating(_rating("pilot1", "pilot", 0.6, 0.6, "a little uncomfortable; fairly uncomfortable"), 99.9)
    st.on_rating(_rating("box", "equipment", 0.6, float("nan"), "-"), 99.9)
    s = dg.subject_status("patient", aw=1.2, a8=1.2, exposure_s=7.0)
    st.on_status(s, 99.0)
    st.on_ranking(SimpleNamespace(header=_stamp(7), plant_id="nominal", cost_id="patient", baseline_layout_id="L1",
                                  layouts=[SimpleNamespace(layout_id="L5", vi=0.03, vi_normalized=0.75),
                                           SimpleNamespace(layout_id="L2", vi=0.04, vi_normalized=1.0)]), 40.0)
    st.on_layout(SimpleNamespace(layout_id="L2", subject_ids=["pilot1", "patient"], locations=["1L", "3L-3R"]), 40.0)
    return st


def _row(text: str, first: str) -> str:
    return next(line for line in text.splitlines() if line.split()[:1] == [first])


def test_render_labels_ages_stale_roles() -> None:
    assert "waiting for hems/vi" in render(MonitorState(), 0.0)
    st = _state()
    text = render(st, 100.0, width=160)
    # measured (hems/vi) and predicted (the ranking's VI of the active layout), each with its age
    assert re.search(r"^measured +0\.042 +L2 +7\.500 +2\.5 +STALE$", text, re.M), text
    assert re.search(r"^predicted +0\.04 +L2 +7\.500 +60\.0 +latched$", text, re.M), text
    # by role: pilot, patient, equipment (alphabetical would be box, patient, pilot)
    subjects = [line.split()[0] for line in text.splitlines() if line.split()[:1] in (["pilot1"], ["patient"],
                                                                                      ["box"])]
    assert subjects == ["pilot1", "patient", "box"]
    # the patient's ratings came every 0.5 s and stopped 2.5 s ago: STALE (3 periods, 1.5 s, raised to the 2 s floor)
    assert re.search(r"^patient +patient +3L-3R +STALE +2\.5 +0\.2000 +0\.200 ", text, re.M), text
    assert re.search(r"^pilot1 +pilot +3L-3R +OK +0\.1 +0\.6000 +0\.600 ", text, re.M), text
    assert re.search(r"^box +equipment +3L-3R +OK +0\.1 +0\.6000 +n/a ", text, re.M), text  # no A(8): not a person
    assert "ERROR subject patient: A(8) 1.200 m/s^2 above the EU limit value" in text
    assert "[1.0 s, OK]" in text  # a status seen once: default stale time
    assert "2 of 5 inputs STALE" in text
    assert re.search(r"^ +1 +L5 +0\.03 +0\.7500$", text, re.M), text
    # later: everything is silent
    late = render(st, 100.0 + DEFAULT_STALE_S + 1, width=160)
    assert "ALL 5 INPUTS STALE: nothing received for 6.1 s" in late
    assert re.search(r"^pilot1 +pilot +3L-3R +STALE +6\.1 ", late, re.M), late
    # a fixed stale time
    st.stale_after_s = 10.0
    assert "STALE" not in _row(render(st, 100.0, width=160), "patient")


def test_stale_rule() -> None:
    st = MonitorState()
    r = _rating("a", "crew", 0.1, 0.1, "")
    for t in (0.0, 0.05, 0.10, 0.15):  # 50 ms blocks: 3 periods are 0.15 s, under the floor
        st.on_rating(r, t)
    seen = st.ratings["a"]
    assert seen.period_s == pytest.approx(0.05) and seen.stale_after_s(None) == MIN_STALE_S
    for t in (1.15, 2.15, 3.15, 4.15, 5.15):  # then 1 s periods: the median follows
        st.on_rating(r, t)
    assert seen.period_s == pytest.approx(1.0) and seen.stale_after_s(None) == pytest.approx(STALE_PERIODS)
    assert not seen.stale(5.15 + 2.9, None) and seen.stale(5.15 + 3.1, None)
    assert seen.stale_after_s(0.5) == 0.5


@pytest.mark.parametrize("width", [60, 80, 100, 160])
def test_render_fits_the_width(width: int) -> None:
    text = render(_state(), 100.0, width=width)
    assert max(len(line) for line in text.splitlines()) <= width, text
    for sid in ("pilot1", "patient", "box"):  # every row there, possibly in split parts of the table
        assert sum(line.split()[:1] == [sid] for line in text.splitlines()) >= 1


def test_monitor_shows_vi_of_another_process_and_stops_on_sigint(ros_procs) -> None:
    ros_procs.python("pub", PROCS / "mon_pub.py", ready="READY")
    mon = ros_procs.start("monitor", [CLI, "monitor", "--no-tty", "--period", "0.2"], ready="==== monitor")
    mon.wait_for(r"^measured +0\.0123457 +L3 ", 30)
    mon.wait_for(r"^predicted +0\.01 +L3 .* latched$", 30)  # transient-local ranking published before the monitor
    mon.wait_for(r"^pilot1 +pilot +1L +OK +[0-9.]+ +0\.6000 +0\.600", 30)
    mon.wait_for(r"WARN +\S*subject pilot1: A\(8\) 0\.600 m/s\^2 above the EU action value", 30)
    mon.wait_for(r"^ +1 +L3 ", 30)
    assert mon.stop(10, sig=signal.SIGINT) == 0
    assert "Traceback" not in mon.output()


def test_monitor_once_prints_one_screen(ros_procs) -> None:
    ros_procs.python("pub", PROCS / "mon_pub.py", ready="READY")
    mon = ros_procs.start("monitor", [CLI, "monitor", "--once", "--timeout", "30"])
    assert mon.wait(60) == 0
    out = "\n".join(mon.lines)
    assert re.search(r"^measured +0\.0123457", out, re.M) and "==== monitor" not in out


def test_monitor_once_without_graph_fails_and_rejects_bad_input(capsys) -> None:
    assert main(["monitor", "--once", "--timeout", "0.3"]) == 1
    assert "no message on /hems/vi within 0.3 s" in capsys.readouterr().err
    assert main(["monitor", "--period", "0"]) == 2
    assert main(["monitor", "--stale-after", "-1"]) == 2
    assert "--stale-after must be > 0 s" in capsys.readouterr().err


class _Pty:
    """A process on a pseudo-terminal of ``cols`` x ``rows``; :meth:`screens` are its complete redraws."""

    def __init__(self, argv: list[str], cols: int = 100, rows: int = 50) -> None:
        master, slave = pty.openpty()
        fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", rows, cols, 0, 0))
        self.proc = subprocess.Popen(argv, stdin=slave, stdout=slave, stderr=slave, start_new_session=True)
        os.close(slave)
        self.master = master
        self._buf = bytearray()
        self._lock = threading.Lock()
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        while True:
            try:
                data = os.read(self.master, 65536)
            except OSError:
                return
            if not data:
                return
            with self._lock:
                self._buf += data

    def text(self) -> str:
        with self._lock:
            return self._buf.decode("utf-8", "replace")

    def screens(self) -> list[list[str]]:
        """Every complete screen (a redraw followed by the next one), ANSI codes removed."""
        frames = self.text().split(CLEAR)[1:-1]
        return [ANSI.sub("", f).replace("\r", "").splitlines() for f in frames]

    def wait_screen(self, pred, timeout: float) -> list[str]:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for s in reversed(self.screens()[-5:]):
                if pred(s):
                    return s
            if self.proc.poll() is not None:
                break
            time.sleep(0.1)
        raise AssertionError(f"no such screen within {timeout} s; output:\n{ANSI.sub('', self.text())[-4000:]}")

    def stop(self) -> int:
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(15)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(5)
        self._t.join(5)
        os.close(self.master)
        return self.proc.returncode


def _subject_row(screen: list[str], sid: str) -> str | None:
    return next((line for line in screen if line.split()[:1] == [sid]), None)


def test_stopped_publisher_turns_its_row_stale_on_the_terminal(ros_procs) -> None:
    ros_procs.python("pub", PROCS / "mon_pub.py", ready="READY")
    crew = ros_procs.python("crew", PROCS / "mon_pub.py", "rating-only", "crew1", "crew", ready="READY")
    term = _Pty([CLI, "monitor", "--period", "0.2"], cols=100, rows=50)  # default stale rule
    try:
        both = term.wait_screen(lambda s: all((r := _subject_row(s, sid)) is not None and " OK " in r
                                              for sid in ("pilot1", "crew1")), 60)
        assert all(len(line.rstrip()) <= 100 for line in both), both  # fits the pane
        rows = [line.split()[0] for line in both if _subject_row([line], "pilot1") or _subject_row([line], "crew1")]
        assert rows[:2] == ["pilot1", "crew1"]  # by role: pilot before crew
        assert crew.stop(10) == 0  # the crew publisher stops; the other goes on
        stale = term.wait_screen(lambda s: "STALE" in (_subject_row(s, "crew1") or ""), 30)
        row = _subject_row(stale, "crew1").split()
        assert row[:4] == ["crew1", "crew", "3R", "STALE"]
        # its age is past the stale time (3 periods of 0.1 s are under the floor); shown to 0.1 s
        assert float(row[4]) >= MIN_STALE_S
        assert " OK " in _subject_row(stale, "pilot1")  # still receiving
        assert any(re.match(r"^1 of \d+ inputs STALE", line) for line in stale), stale
    finally:
        assert term.stop() == 0
    assert "Traceback" not in term.text()


class _FakeNode:
    """Enough of an rclpy node for Monitor's wiring (no DDS)."""

    def __init__(self, namespace: str) -> None:
        self.ns = namespace
        self.subs: dict[str, object] = {}

    def get_namespace(self) -> str:
        return self.ns

    def resolve_topic_name(self, name: str) -> str:
        return name if name.startswith("/") else self.ns.rstrip("/") + "/" + name

    def create_subscription(self, _cls, topic, callback, _qos):
        self.subs[self.resolve_topic_name(topic)] = callback

    def create_timer(self, *_a):
        return None

    def get_topic_names_and_types(self):
        return [("/heli1/hems/subjects/pilot1/rating", []), ("/heli2/hems/subjects/pilot1/rating", [])]


def test_monitor_follows_its_namespace() -> None:
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus

    from hems_vibration.nodes.monitor import Monitor

    node = _FakeNode("/heli1")
    mon = Monitor(node)
    assert {"/heli1/hems/vi", "/heli1/hems/layout_ranking", "/heli1/hems/active_layout", "/diagnostics"} <= set(
        node.subs)
    assert mon.rating_topics == ["/heli1/hems/subjects/pilot1/rating"]  # not the other aircraft's
    node.subs["/diagnostics"](DiagnosticArray(status=[DiagnosticStatus(name="/heli1/rater: vi", message="a"),
                                                      DiagnosticStatus(name="/heli2/rater: vi", message="b")]))
    assert list(mon.state.diagnostics) == ["/heli1/rater: vi"]
    assert "namespace /heli1" in render(mon.state, time.time())
