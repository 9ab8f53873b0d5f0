"""The node graph end to end, each node its own OS process, against the offline twin.

Small models (test/graph_models.py: a modal floor, three subjects, two layouts)
and short bags keep it quick; the numbers must equal ``hems-vibration replay``.
"""

from __future__ import annotations

import json
import math
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))
import graph_models as gm  # noqa: E402

from hems_vibration import bagio, pipeline as pl  # noqa: E402
from hems_vibration.signal_block import split_record  # noqa: E402

HERE = Path(__file__).parent
BIN = Path(sys.executable).parent
SUBJECTS = ("pilot1", "crew1", "patient")
FS = 1000.0
FINAL = r"hems_vibration rater final (\{.*\})"


def write_params(tmp: Path, **graph) -> Path:
    graph = {"block_s": 0.5, **graph}
    lines = ["/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
             "    advisor_window_s: 1.0"]
    lines += [f"    {k}: {json.dumps(v)}" for k, v in graph.items()]
    # subjects + the probe (+ the advisor, which listens to the floor in floor_bag mode)
    n_floor = len(SUBJECTS) + 1 + (graph.get("source") == "floor_bag")
    lines += ["vehicle:", "  ros__parameters:", f"    min_floor_subscribers: {n_floor}"]
    p = tmp / "params.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


def strut_bag(tmp: Path, seconds: float = 3.0) -> Path:
    models = gm.small_models()
    chans = tuple(f"strut{i}:elongation" for i in range(1, 5))
    H = pl.strut_response(models, gm.SMALL[0], chans, 25.0)
    E = H @ (np.asarray(pl.table5_loads().amplitudes_n) * np.exp(1j * np.array([0.0, 0.4, -0.3])))
    t = np.arange(int(seconds * FS)) / FS
    x = np.real(E[None, :] * np.exp(2j * np.pi * 25.0 * t)[:, None])
    x += 0.02 * np.abs(E).max() * np.random.default_rng(3).standard_normal(x.shape)
    path = tmp / "struts"
    bagio.write_blocks(path, "/hems/strut_elongation",
                       split_record(x, chans, ("m",) * 4, FS, 200, stream_start_ns=1_700_000_000_000_000_000))
    return path


def run_graph(ros_procs, params: Path, out: Path, tag: str, probe_args: tuple[str, ...] = ()) -> tuple[dict, dict, list[str]]:
    """Every node its own process; returns (rater final, probe record, vehicle output lines).

    All processes start at once (start-up is the slow part) and handshake on their
    readiness lines; the vehicle waits for the rest of the graph by itself.
    """
    ros_args = ["--ros-args", "--params-file", str(params)]
    procs = {"probe": ros_procs.python(f"probe{tag}", HERE / "procs" / "graph_probe.py", str(out),
                                       ",".join(SUBJECTS), *probe_args)}
    for s in SUBJECTS:
        procs[s] = ros_procs.start(f"{s}{tag}", [str(BIN / "subject_node"), *ros_args, "-p", f"subject_id:={s}",
                                                 "-r", f"__node:=subject_{s}"])
    procs["rater"] = ros_procs.start(f"rater{tag}", [str(BIN / "rater_node"), *ros_args])
    procs["advisor"] = ros_procs.start(f"advisor{tag}", [str(BIN / "layout_advisor_node"), *ros_args])
    procs["vehicle"] = ros_procs.start(f"vehicle{tag}", [str(BIN / "vehicle_node"), *ros_args])
    for name, p in procs.items():
        p.wait_for("READY" if name == "probe" else f"{name if name in ('rater', 'vehicle') else ''}.*ready"
                   if name != "advisor" else "layout_advisor ready", 60)
    vehicle, rater = procs["vehicle"], procs["rater"]
    assert vehicle.wait(60) == 0, vehicle.output()
    final = json.loads(rater.wait_for(FINAL, 30).group(1))
    assert rater.wait(30) == 0
    procs["probe"].wait_for("DONE", 30)
    for p in procs.values():  # the next run must not meet this run's nodes
        p.stop()
    return final, json.loads(out.read_text()), list(vehicle.lines)


def replay_cli(bag: Path, params: Path, out: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([str(BIN / "hems-vibration"), "replay", str(bag), "--config", str(params),
                           "--json", str(out), *extra], capture_output=True, text=True, timeout=120)


def assert_same(final: dict, ref: dict, rtol: float = 1e-6) -> None:
    assert math.isclose(final["vi"], ref["final_vi"]["vi"], rel_tol=rtol)
    for a, b in zip(final["ratings"], ref["ratings"], strict=True):
        assert a["subject_id"] == b["subject_id"]
        assert (a["a8"] is None) == (b["a8"] is None)  # None: not a person, no A(8)
        for k in ("aw", "vdv", "mtvv", "exposure_s", "a8"):
            assert b[k] is None or math.isclose(a[k], b[k], rel_tol=rtol, abs_tol=1e-15), (a["subject_id"], k, a[k], b[k])


SHIPPED = HERE.parent / "bags" / "synthetic_flight_struts.mcap"


@pytest.mark.skipif(not SHIPPED.exists(), reason="shipped strut bag not in this checkout")
def test_graph_on_shipped_bag_equals_replay_twice(ros_procs, tmp_path: Path) -> None:
    # the shipped bag (30 s of struts + rotor speed, 0.1 s blocks) through the small models, 1 s blocks
    bag = SHIPPED
    params = write_params(tmp_path, source="strut_bag", bag_path=str(bag), block_s=1.0)
    res = replay_cli(bag, params, tmp_path / "replay.json")
    assert res.returncode == 0, res.stderr
    assert "replay [" in res.stderr and "VI (equal) of layout S1" in res.stdout
    ref = json.loads((tmp_path / "replay.json").read_text())
    # the strut -> hub estimate settles after one hub window (1 s of data) and says so
    assert math.isclose(ref["hub_settled_s"], 1.0, rel_tol=0.01) and ref["hub_unsettled_s"][0][0] == 0.0
    for run in (1, 2):
        final, rec, _ = run_graph(ros_procs, params, tmp_path / f"probe{run}.json", str(run))
        assert_same(final, ref)
        # what came out on /hems/vi and the rating topics, not only what the rater printed
        last_vi = max(rec["vi"], key=lambda v: v["stamp"])
        assert math.isclose(last_vi["vi"], ref["final_vi"]["vi"], rel_tol=1e-6)
        # VI once per second of data, stamped with data time (the bag starts at the 2020 epoch)
        assert [v["stamp"] for v in rec["vi"]][:3] == [bagio.DEFAULT_EPOCH_NS + k * 10 ** 9 for k in (1, 2, 3)]
        assert len(rec["vi"]) >= 30
        for s, r in zip(SUBJECTS, ref["ratings"]):
            assert math.isclose(rec["ratings"][s][-1]["aw"], r["aw"], rel_tol=1e-6)
        assert len(rec["floor"]) == 30 and [f["seq"] for f in rec["floor"]] == list(range(30))


def test_bad_bags_fail_clearly_without_valid_looking_output(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bag = strut_bag(tmp_path, seconds=1.0)
    trunc = tmp_path / "trunc"
    shutil.copytree(bag, trunc)
    f = next(trunc.glob("*.mcap"))
    f.write_bytes(f.read_bytes()[: f.stat().st_size // 2])
    wrong = tmp_path / "wrong"
    from rosbags.typesys.stores.ros2_jazzy import std_msgs__msg__Float64 as F64

    with bagio.open_writer(wrong) as w:
        c = w.add_connection("/hems/strut_elongation", "std_msgs/msg/Float64", typestore=bagio.typestore())
        w.write(c, 1, bagio.typestore().serialize_cdr(F64(data=1.0), "std_msgs/msg/Float64"))
    cases = {trunc: "truncated or corrupt|cannot read bag", wrong: "message type std_msgs/msg/Float64",
             tmp_path / "missing": "no such bag"}
    from hems_vibration.cli import main

    for b, msg in cases.items():
        params = write_params(tmp_path, source="strut_bag", bag_path=str(b))
        out = tmp_path / f"{b.name}.json"
        assert main(["replay", str(b), "--config", str(params), "--json", str(out), "--no-progress"]) == 2
        err = capsys.readouterr().err
        assert any(m in err for m in msg.split("|")), err
        assert not out.exists() and not out.with_name(out.name + ".partial").exists()
        # the graph (a real process): clear error, exit 2, no result and no log that looks complete
        rec = tmp_path / f"rec_{b.name}"
        res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--config", str(params), "--bag", str(b),
                              "--record-dir", str(rec), "--json", str(out)],
                             capture_output=True, text=True, timeout=120)
        assert res.returncode == 2, res.stdout + res.stderr
        assert any(m in res.stderr for m in msg.split("|")), res.stderr
        assert not out.exists()
        assert not [p for p in rec.glob("*") if (p / "metadata.yaml").exists() and not p.name.endswith(".incomplete")]


def test_dropped_blocks_reported_and_excluded(ros_procs, tmp_path: Path) -> None:
    # floor accelerations recorded with a dropped block (samples 1000..1199 lost)
    models = gm.small_models()
    cfg = pl.GraphConfig(models="x", duration_s=3.0, block_s=0.2)
    rm = pl.replay(None, cfg, models=models, progress=False, keep_floor=True)
    blocks = [b for b in rm.floor if b.first_sample_index != 1000]
    bag = tmp_path / "floor"
    bagio.write_blocks(bag, "/hems/floor_accel", [replace(b, stream_start_ns=1_600_000_000 * 10 ** 9) for b in blocks])
    params = write_params(tmp_path, source="floor_bag", bag_path=str(bag))
    res = replay_cli(bag, params, tmp_path / "replay.json")
    assert res.returncode == 0, res.stderr
    ref = json.loads((tmp_path / "replay.json").read_text())
    for r in ref["ratings"]:
        assert math.isclose(r["exposure_s"], 2.8) and math.isclose(r["lost_s"], 0.2)
    final, rec, _ = run_graph(ros_procs, params, tmp_path / "probe.json", "g")
    assert_same(final, ref)
    assert [r["exposure_s"] for r in final["ratings"]] == pytest.approx([2.8] * 3)
    outs = "\n".join(p.output() for p in ros_procs.procs)
    for s in SUBJECTS:
        assert f"subject {s} gap samples=200 at=1000" in outs
        assert f"rater gap subject={s} samples=200" in outs
    assert math.isclose(rec["ratings"]["pilot1"][-1]["exposure_s"], 2.8)


def test_runtime_layout_change_follows_new_layout(ros_procs, tmp_path: Path) -> None:
    params = write_params(tmp_path, source="model", duration_s=4.0)
    req = tmp_path / "req.json"
    s2 = gm.SMALL[1]
    req.write_text(json.dumps({"layout_id": s2.layout_id, "subject_ids": list(s2.subject_ids),
                               "roles": list(s2.roles), "locations": list(s2.locations)}))
    final, rec, vlines = run_graph(ros_procs, params, tmp_path / "probe.json", "l", (str(req), "2"))
    line = next(ln for ln in vlines if "hems_vibration vehicle layout S2" in ln)
    at_block = int(line.split()[-1])
    assert at_block >= 3
    models = gm.small_models()
    cfg = pl.config_from_params_file(params)
    off = pl.replay(None, cfg, models=models, progress=False, keep_floor=True,
                    layout_changes={at_block: s2})
    assert len(off.floor) == len(rec["floor"]) == 8
    for live, ref in zip(rec["floor"], off.floor):
        assert tuple(live["channels"]) == ref.channels
        np.testing.assert_allclose(np.array(live["data"]), ref.data, rtol=1e-9, atol=1e-12)
    assert tuple(rec["floor"][-1]["channels"]) == tuple(f"{d}:acc" for d in pl.used_dofs(models, s2))
    assert final["layout_id"] == "S2" and math.isclose(final["vi"], off.final_vi.vi, rel_tol=1e-9)
    assert rec["ratings"]["crew1"][-1]["location"] == "2L"


def test_out_of_range_parameter_is_rejected(tmp_path: Path) -> None:
    params = write_params(tmp_path, source="model", duration_s=1.0)
    res = subprocess.run([str(BIN / "vehicle_node"), "--ros-args", "--params-file", str(params),
                          "-p", "block_s:=100.0"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2
    assert "parameter block_s (range 0.001 .. 60.0)" in res.stderr, res.stderr
    res = subprocess.run([str(BIN / "vehicle_node"), "--ros-args", "--params-file", str(params),
                          "-p", "source:=tape"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 2 and "source = 'tape' is not one of model, strut_bag, floor_bag" in res.stderr


def test_composed_graph_command_equals_replay_and_logs(tmp_path: Path) -> None:
    # `hems-vibration graph` (all nodes in one process) as a real subprocess, MCAP log on
    params = write_params(tmp_path, source="model", duration_s=2.0)
    out, rec = tmp_path / "graph.json", tmp_path / "rec"
    res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--config", str(params), "--record-dir", str(rec),
                          "--json", str(out)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 0, res.stdout + res.stderr
    assert "VI (equal) of layout S1" in res.stdout and "Foxglove" in res.stdout
    got = json.loads(out.read_text())
    ref = pl.replay(None, pl.config_from_params_file(params), models=gm.small_models(), progress=False)
    assert math.isclose(got["final_vi"]["vi"], ref.final_vi.vi, rel_tol=1e-9)
    assert [s["layout_id"] for s in got["ranking"]] == [s.layout_id for s in ref.ranking.layouts]
    from rosbags.highlevel import AnyReader

    (bag,) = [p for p in rec.iterdir() if (p / "metadata.yaml").exists()]
    with AnyReader([bag], default_typestore=bagio.typestore()) as r:
        counts: dict[str, int] = {}
        for c, _t, _raw in r.messages():
            counts[c.topic] = counts.get(c.topic, 0) + 1
    assert counts["/hems/floor_accel"] == counts["/hems/hub_loads"] == 4
    for s in SUBJECTS:
        assert counts[f"/hems/subjects/{s}/accel"] == 4 and counts[f"/hems/subjects/{s}/rating"] >= 4
    assert counts["/hems/vi"] >= 2 and counts["/hems/layout_ranking"] >= 1 and counts["/hems/active_layout"] >= 1
