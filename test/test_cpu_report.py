"""Where a node process's CPU goes (hems_vibration.nodes.common: CallbackClock, the
``hems_vibration cpu`` line): the callbacks' thread CPU against the rest of the spinning
thread (the executor) and the other threads, as bench/graph_realtime.py reports it."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from hems_vibration.errors import InputError
from hems_vibration.nodes.common import CPU_REPORT_ENV, GraphNodeMixin, cpu_report_on

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
BURN_S = 0.03


def _burn(cpu_s: float) -> None:
    t0 = time.thread_time()
    while time.thread_time() - t0 < cpu_s:
        pass


def _node(name: str):
    from rclpy.node import Node

    class Probe(GraphNodeMixin, Node):
        pass

    return Probe(name)


def test_callbacks_are_timed_only_on_request_and_keep_their_message_info(monkeypatch) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.subscription import Subscription
    from std_msgs.msg import String

    rclpy.init()
    try:
        monkeypatch.delenv(CPU_REPORT_ENV, raising=False)
        plain = _node("cpu_report_off")
        def cb(_m):
            return None
        assert plain.create_subscription(String, "cpu_report_test", cb, 10).callback is cb
        assert plain.callback_clock is None
        plain.destroy_node()

        monkeypatch.setenv(CPU_REPORT_ENV, "1")
        node = _node("cpu_report_on")
        got: list[tuple[str, object]] = []

        def on_message(msg, info) -> None:  # two parameters: rclpy passes the MessageInfo
            _burn(BURN_S)
            got.append((msg.data, info))

        sub = node.create_subscription(String, "cpu_report_test", on_message, 10)
        assert sub._callback_type is Subscription.CallbackType.WithMessageInfo
        pub = node.create_publisher(String, "cpu_report_test", 10)
        # rclpy's EventsExecutor (Jazzy) passes no MessageInfo: the wait-set executor shows it kept
        ex = SingleThreadedExecutor()
        ex.add_node(node)
        deadline = time.monotonic() + 20
        sent = 0
        while len(got) < 3 and time.monotonic() < deadline:
            if sent < 3 and pub.get_subscription_count() > 0:
                pub.publish(String(data=f"m{sent}"))
                sent += 1
            ex.spin_once(timeout_sec=0.05)
        assert [d for d, _ in got] == ["m0", "m1", "m2"]
        assert all("source_timestamp" in info for _, info in got)
        assert node.callback_clock is not None and node.callback_clock.calls == 3
        # the callbacks burnt at least 3 x BURN_S of their thread's CPU, all of it counted
        assert 3 * BURN_S <= node.callback_clock.cpu_s < 3 * BURN_S + 1.0
        ex.shutdown()
        node.destroy_node()
    finally:
        rclpy.shutdown()


def test_a_bad_report_setting_is_refused_naming_the_variable(monkeypatch) -> None:
    monkeypatch.setenv(CPU_REPORT_ENV, "yes")
    with pytest.raises(InputError, match="HEMS_VIBRATION_CPU_REPORT = 'yes': must be '0' or '1'"):
        cpu_report_on()
    monkeypatch.setenv(CPU_REPORT_ENV, "0")
    assert cpu_report_on() is False
    res = subprocess.run([str(BIN / "rater_node")], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, **{CPU_REPORT_ENV: "yes"}))
    assert res.returncode == 2, res.stdout + res.stderr
    assert "HEMS_VIBRATION_CPU_REPORT = 'yes'" in res.stderr and "Traceback" not in res.stderr


def test_a_node_process_reports_on_sigusr1_and_at_its_end_in_the_benchs_format(tmp_path: Path) -> None:
    sys.path.insert(0, str(REPO / "bench"))
    try:
        from graph_realtime import CPU_LINE
    finally:
        sys.path.remove(str(REPO / "bench"))
    log = tmp_path / "rater.log"
    with open(log, "w") as fh:
        proc = subprocess.Popen([str(BIN / "rater_node")], stdout=fh, stderr=subprocess.STDOUT,
                                env=dict(os.environ, **{CPU_REPORT_ENV: "1"}), start_new_session=True)
    try:
        deadline = time.monotonic() + 60
        while "hems_vibration rater ready" not in log.read_text() and time.monotonic() < deadline:
            assert proc.poll() is None, log.read_text()
            time.sleep(0.1)
        proc.send_signal(signal.SIGUSR1)
        while not CPU_LINE.search(log.read_text()) and time.monotonic() < deadline:
            time.sleep(0.1)
        proc.send_signal(signal.SIGINT)
        assert proc.wait(30) == 0, log.read_text()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    lines = [m.groupdict() for m in CPU_LINE.finditer(log.read_text())]
    assert len(lines) == 2, log.read_text()
    first, last = ({k: float(v) for k, v in d.items()} for d in lines)
    for d in (first, last):
        assert d["spin"] >= 0 and d["callbacks"] >= 0 and d["other"] >= 0
        assert d["executor"] == pytest.approx(d["spin"] - d["callbacks"], abs=2e-4)
    # cumulative since the loop began: the second line never below the first
    assert all(last[k] >= first[k] for k in ("spin", "callbacks", "calls"))
