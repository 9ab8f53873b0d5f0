"""The nodes' executor (hems_vibration.nodes.common.make_executor): rclpy's EventsExecutor by
default, the SingleThreadedExecutor on request, a clear error for anything else -- and a
graph on either executor gives the same numbers."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from hems_vibration.errors import InputError
from hems_vibration.nodes.common import EXECUTOR_ENV, make_executor

HERE = Path(__file__).parent
BIN = Path(sys.executable).parent


def test_the_executor_is_chosen_by_the_environment(monkeypatch) -> None:
    import rclpy
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor

    rclpy.init()
    try:
        monkeypatch.delenv(EXECUTOR_ENV, raising=False)
        assert type(make_executor()).__name__ == "EventsExecutor"
        monkeypatch.setenv(EXECUTOR_ENV, "single")
        assert isinstance(make_executor(), SingleThreadedExecutor)
        assert isinstance(make_executor(multithreaded=True), MultiThreadedExecutor)
        monkeypatch.setenv(EXECUTOR_ENV, "fast")
        with pytest.raises(InputError, match="HEMS_VIBRATION_EXECUTOR = 'fast': must be 'events' or 'single'"):
            make_executor()
    finally:
        rclpy.shutdown()


def test_a_node_with_a_bad_executor_choice_exits_2_naming_it() -> None:
    import os

    res = subprocess.run([str(BIN / "rater_node")], capture_output=True, text=True, timeout=120,
                         env=dict(os.environ, **{EXECUTOR_ENV: "fast"}))
    assert res.returncode == 2, res.stdout + res.stderr
    assert "HEMS_VIBRATION_EXECUTOR = 'fast'" in res.stderr and "Traceback" not in res.stderr


def test_the_composed_graph_gives_the_same_numbers_on_both_executors(tmp_path: Path) -> None:
    import os

    out = {}
    for kind in ("events", "single"):
        params = tmp_path / f"{kind}.yaml"
        params.write_text("\n".join([
            "/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
            "    source: model", "    duration_s: 3.0", "    block_s: 0.25", "    advisor_window_s: 1.0"]) + "\n")
        js = tmp_path / f"{kind}.json"
        res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--config", str(params), "--json", str(js)],
                             capture_output=True, text=True, timeout=180, env=dict(os.environ, **{EXECUTOR_ENV: kind}))
        assert res.returncode == 0, res.stdout + res.stderr
        out[kind] = json.loads(js.read_text())
    assert out["events"]["final_vi"] == out["single"]["final_vi"]
    assert out["events"]["ratings"] == out["single"]["ratings"]
    assert out["events"]["ranking"] == out["single"]["ranking"] and out["events"]["ranking"]
    assert out["events"]["complete"] is out["single"]["complete"] is True
