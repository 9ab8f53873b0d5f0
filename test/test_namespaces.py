"""Namespaces, simulated time and read-only parameters of the node graph.

* Two aircraft in one ROS domain, at once: ``hems-vibration graph --namespace /heli1``
  (every node in one process) and the node executables one per process with
  ``--ros-args -r __ns:=/heli2``, on two different bags (the first seconds of the
  shipped strut bag; the same elongations times 1.5, an hour later). Each MCAP log
  holds only its own namespace's topics, and each VI equals the offline ``replay``
  of its own bag (to 1e-9) -- and the second is 1.5^2 times the first (the chain
  strut -> hub force -> floor -> a_w is linear, the VI quadratic in a_w), so neither
  graph heard the other's data.
* ``use_sim_time``: heli1 runs with ``--use-sim-time`` (its start protocol's timers are
  on the wall clock, so it must still start and finish), and a probe node in
  ``/heli1``, built like the graph's nodes, sees only heli1's data times on its ROS clock.
* Every parameter our nodes declare is read-only: ``set_parameters`` through the
  parameter service is refused; rclpy's ``use_sim_time`` stays settable.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import graph_models as gm  # noqa: E402

from hems_vibration import bagio, pipeline as pl  # noqa: E402

HERE = Path(__file__).parent
BIN = Path(sys.executable).parent
SHIPPED = HERE.parent / "bags" / "synthetic_flight_struts.mcap"
TOPIC = "/hems/strut_elongation"
SECONDS = 4.0
BLOCK_S = 0.5  # the graph's blocks (the bag's are re-blocked to this)
SCALE = 1.5
SHIFT_NS = 3600 * 10**9
SUBJECTS = ("pilot1", "crew1", "patient")  # of the small test models
RTOL = 1e-9
pytestmark = pytest.mark.skipif(not SHIPPED.exists(), reason="shipped strut bag not in this checkout")


def write_bags(tmp: Path) -> tuple[Path, Path]:
    """The first SECONDS of the shipped bag (last block ends the stream), and a scaled, shifted copy."""
    blocks = []
    for b in bagio.read_blocks(SHIPPED, TOPIC):
        blocks.append(b)
        if b.next_sample_index >= SECONDS * b.sample_rate_hz:
            break
    blocks[-1] = replace(blocks[-1], end_of_stream=True)
    a, b = tmp / "heli1_struts", tmp / "heli2_struts"
    bagio.write_blocks(a, TOPIC, blocks)
    # the elongations scaled, the rotor speed channel as it was
    gain = np.array([SCALE if c.endswith(":elongation") else 1.0 for c in blocks[0].channels])
    assert (gain == SCALE).sum() == 4
    bagio.write_blocks(b, TOPIC, [replace(x, data=x.data * gain, stream_start_ns=x.stream_start_ns + SHIFT_NS)
                                  for x in blocks])
    return a, b


def write_params(tmp: Path, name: str, bag: Path) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text("\n".join([
        "/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
        "    advisor_window_s: 1.0", '    source: "strut_bag"', f"    bag_path: {json.dumps(str(bag))}",
        f"    block_s: {BLOCK_S}"]) + "\n")
    return p


def log_topics(rec: Path) -> tuple[dict[str, int], list[float]]:
    """Messages per topic of the one complete bag under ``rec``, and its VI values in order."""
    from rosbags.highlevel import AnyReader

    (bag,) = [p for p in rec.iterdir() if (p / "metadata.yaml").exists()]
    counts: dict[str, int] = {}
    vis: list[float] = []
    with AnyReader([bag], default_typestore=bagio.typestore()) as r:
        for c, _t, raw in r.messages():
            counts[c.topic] = counts.get(c.topic, 0) + 1
            if c.topic.endswith("/hems/vi"):
                vis.append(float(r.deserialize(raw, c.msgtype).vi))
    return counts, vis


def test_two_aircraft_in_one_domain_keep_their_data_apart(ros_procs, tmp_path: Path) -> None:
    bags = write_bags(tmp_path)
    params = {ns: write_params(tmp_path, ns, bag) for ns, bag in zip(("heli1", "heli2"), bags)}
    refs = {ns: pl.replay(None, pl.config_from_params_file(p), models=gm.small_models(), progress=False)
            for ns, p in params.items()}
    # data time of each block the vehicle publishes (and of its clock message)
    n_blocks = math.ceil(SECONDS / BLOCK_S)
    starts = {ns: next(bagio.read_blocks(bag, TOPIC)).stream_start_ns for ns, bag in zip(params, bags)}
    stamps = {ns: {s0 + k * int(BLOCK_S * 1e9) for k in range(n_blocks)} for ns, s0 in starts.items()}

    probe = ros_procs.python("clock_probe", HERE / "procs" / "clock_probe.py", "--ros-args", "-r", "__ns:=/heli1",
                             ready="READY")
    # heli1: the composed graph, on the replay's clock; real-time pacing spreads its clock messages
    # over 4 s of wall time, so the probe (a reader the vehicle does not wait for) has matched the
    # clock writer before they are over. In fast pacing, once, on a loaded CI machine, all were
    # published before it had; at 2x (2 s) once too, after the graph's start-up got faster.
    graphs = {"heli1": ros_procs.start("heli1", [
        str(BIN / "hems-vibration"), "graph", "--config", str(params["heli1"]), "--namespace", "/heli1",
        "--record-dir", str(tmp_path / "rec_heli1"), "--json", str(tmp_path / "heli1.json"), "--log-level", "warn",
        "--use-sim-time", "--pacing", "realtime", "--rate-factor", "1"])}
    # heli2: one process per node, as `ros2 run` starts them
    ros_args = ["--ros-args", "--params-file", str(params["heli2"]), "-r", "__ns:=/heli2"]
    for s in SUBJECTS:
        graphs[s] = ros_procs.start(f"{s}_heli2", [str(BIN / "subject_node"), *ros_args, "-p", f"subject_id:={s}"])
    graphs["rater"] = ros_procs.start("rater_heli2", [str(BIN / "rater_node"), *ros_args])
    graphs["advisor"] = ros_procs.start("advisor_heli2", [str(BIN / "layout_advisor_node"), *ros_args,
                                                         "-p", f"record_dir:={tmp_path / 'rec_heli2'}"])
    graphs["vehicle"] = ros_procs.start("vehicle_heli2", [str(BIN / "vehicle_node"), *ros_args])
    finals = {"heli2": json.loads(graphs["rater"].wait_for(r"hems_vibration rater final (\{.*\})", 300).group(1))}
    for name, g in graphs.items():
        if name not in SUBJECTS:  # the subject nodes spin until stopped
            assert g.wait(300) == 0, g.output()
    probe.stop()
    got = json.loads((tmp_path / "heli1.json").read_text())
    finals["heli1"] = {"vi": got["final_vi"]["vi"], "complete": got["complete"]}

    vi = {}
    for ns, ref in refs.items():
        assert finals[ns]["complete"] is True
        vi[ns] = finals[ns]["vi"]
        assert math.isclose(vi[ns], ref.final_vi.vi, rel_tol=RTOL), (ns, vi[ns], ref.final_vi.vi)
        counts, log_vi = log_topics(tmp_path / f"rec_{ns}")
        other = "heli2" if ns == "heli1" else "heli1"
        # the log is this aircraft's: its namespace's topics only, every stream topic of it there
        assert counts and all(t.startswith(f"/{ns}/") for t in counts), sorted(counts)
        for t in ("hems/floor_accel", "hems/hub_loads", "clock"):
            assert counts.get(f"/{ns}/{t}") == n_blocks, (t, counts)
        assert counts.get(f"/{ns}/hems/stream_end") == 1 and counts.get(f"/{ns}/hems/active_layout") == 1
        assert not any(other in t for t in counts)
        assert math.isclose(log_vi[-1], ref.final_vi.vi, rel_tol=RTOL)
    # the second aircraft flew the same elongations x 1.5: VI x 2.25 (an independent reference)
    assert math.isclose(vi["heli2"], SCALE ** 2 * vi["heli1"], rel_tol=1e-6), vi

    # the probe's ROS clock followed /heli1/clock: heli1's block data times, never heli2's
    seen = [int(line.split()[1]) for line in probe.lines if line.startswith("clock ")]
    final = int(probe.wait_for(r"^final (\d+)").group(1))
    data = [t for t in seen if t != 0]  # 0: before the first clock message
    assert data and set(data) <= stamps["heli1"] and not set(data) & stamps["heli2"], (data[:5], len(data))
    # forward in data time (the time source keeps only the latest message: best effort, depth 1)
    assert data == sorted(data) and final in stamps["heli1"] and final >= data[-1], (data, final)


def test_namespace_and_sim_time_options_are_checked() -> None:
    res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--namespace", "/heli 1", "--duration", "1"],
                         capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "--namespace '/heli 1' is not a ROS namespace" in res.stderr, res.stderr
    # no clock to follow: refused, not a graph whose clocks stand at 0
    res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--source", "model", "--duration", "1",
                          "--use-sim-time"], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and "--use-sim-time: the model source publishes no clock" in res.stderr, res.stderr


def test_every_parameter_is_read_only_and_set_parameters_is_refused(tmp_path: Path) -> None:
    import rclpy
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.parameter import Parameter
    from rclpy.parameter_client import AsyncParameterClient

    from hems_vibration.nodes import params as node_params
    from hems_vibration.nodes.layout_advisor import LayoutAdvisorNode
    from hems_vibration.nodes.rater import RaterNode
    from hems_vibration.nodes.subject import SubjectNode
    from hems_vibration.nodes.vehicle import VehicleNode

    ctx = rclpy.context.Context()
    rclpy.init(args=["--ros-args", "-r", "__ns:=/heli9"], context=ctx)
    small = [Parameter("models", value=f"{HERE / 'graph_models.py'}:small_models")]
    nodes = []
    try:
        nodes = [VehicleNode(parameter_overrides=small, context=ctx), RaterNode(parameter_overrides=small, context=ctx),
                 SubjectNode(subject_id="pilot1", parameter_overrides=small, context=ctx),
                 LayoutAdvisorNode(parameter_overrides=small, context=ctx)]
        client_node = rclpy.create_node("param_client", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        for n in (*nodes, client_node):
            ex.add_node(n)
        for n in nodes:
            assert n.get_fully_qualified_name().startswith("/heli9/")
            names = set(n._parameters) - node_params.ROS_BUILTIN_PARAMS
            assert names >= {p.name for p in node_params.GRAPH_PARAMS}
            assert all(n.describe_parameter(name).read_only for name in names), n.get_name()
            client = AsyncParameterClient(client_node, n.get_fully_qualified_name())
            assert client.wait_for_services(30.0)
            fut = client.set_parameters([Parameter("block_s", value=0.25), Parameter("use_sim_time", value=True)])
            ex.spin_until_future_complete(fut, timeout_sec=30.0)
            refused, accepted = fut.result().results
            assert not refused.successful and "read-only" in refused.reason, (n.get_name(), refused.reason)
            assert accepted.successful and n.get_parameter("use_sim_time").value is True
            assert n.get_parameter("block_s").value == pl.GraphConfig().block_s  # unchanged
    finally:
        for n in nodes:
            close = getattr(n, "close", None)
            if close is not None:
                close()
            n.destroy_node()
        rclpy.try_shutdown(context=ctx)
