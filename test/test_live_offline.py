"""Live = offline: the graph's numbers equal ``replay``'s, its log holds every block; peer faults end cleanly.

Real processes (the ``ros_procs`` fixture): the first 10 s of the shipped strut bag
(its first 100 messages, copied unchanged; the whole bag at 0.05 s blocks costs a
few minutes on a loaded machine) through the small test models
(test/graph_models.py), one process per node or all nodes in one
(``hems-vibration graph``), fast and real-time pacing, 0.05 s and 1 s blocks. The
reference is the offline twin (:func:`hems_vibration.pipeline.replay`, in this
process): nothing is lost at the start (the vehicle waits until every writer is
matched with its readers, hems_vibration.nodes.flow), so the final ratings, VI and
ranking are equal to 1e-9 relative, and the MCAP log holds as many messages per
stream topic as were published. Then the faults: the rater killed and restarted in
fast pacing (the vehicle times out, goes on, counts what was never acknowledged,
resynchronises), and a spurious ``end_of_stream`` from a second publisher (the
graph ends, no hang, results marked incomplete).
"""

from __future__ import annotations

import json
import math
import signal
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
import graph_models as gm  # noqa: E402

from hems_vibration import bagio, pipeline as pl  # noqa: E402

HERE = Path(__file__).parent
BIN = Path(sys.executable).parent
SHIPPED = HERE.parent / "bags" / "synthetic_flight_struts.mcap"
SECONDS = 10.0  # of the shipped bag
SUBJECTS = ("pilot1", "crew1", "patient")
RTOL = 1e-9
READY = r"hems_vibration [\w ]+ ready"
pytestmark = pytest.mark.skipif(not SHIPPED.exists(), reason="shipped strut bag not in this checkout")


@pytest.fixture(scope="module")
def bag(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The first SECONDS of the shipped bag, blocks unchanged, the last one ending the stream."""
    topic = "/hems/strut_elongation"
    blocks = []
    for b in bagio.read_blocks(SHIPPED, topic):
        blocks.append(b)
        if b.next_sample_index >= SECONDS * b.sample_rate_hz:
            break
    assert blocks[-1].next_sample_index == SECONDS * 1000
    path = tmp_path_factory.mktemp("bag") / "struts10"
    bagio.write_blocks(path, topic, [*blocks[:-1], replace(blocks[-1], end_of_stream=True)])
    return path


def write_params(tmp: Path, bag: Path, block_s: float, **vehicle) -> Path:
    lines = ["/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
             "    advisor_window_s: 1.0", '    source: "strut_bag"', f"    bag_path: {json.dumps(str(bag))}",
             f"    block_s: {block_s}"]
    if vehicle:
        lines += ["vehicle:", "  ros__parameters:"] + [f"    {k}: {json.dumps(v)}" for k, v in vehicle.items()]
    p = tmp / f"params_{block_s:g}.yaml"
    p.write_text("\n".join(lines) + "\n")
    return p


_REPLAYS: dict[float, pl.ReplayResult] = {}


def reference(params: Path, block_s: float) -> pl.ReplayResult:
    """The offline twin of the same bag and settings (computed once per block length)."""
    if block_s not in _REPLAYS:
        _REPLAYS[block_s] = pl.replay(None, pl.config_from_params_file(params), models=gm.small_models(),
                                      progress=False)
    return _REPLAYS[block_s]


def close(a: float, b: float) -> bool:
    return math.isclose(a, b, rel_tol=RTOL, abs_tol=1e-300)


def assert_equal_to_replay(ratings: list[dict], vi: float, ranking: list[dict] | None, ref: pl.ReplayResult) -> None:
    assert close(vi, ref.final_vi.vi), (vi, ref.final_vi.vi)
    for live, off in zip(ratings, (r.as_dict() for r in ref.ratings), strict=True):
        assert live["subject_id"] == off["subject_id"]
        assert (live["a8"] is None) == (off["a8"] is None)  # None: not a person, no A(8)
        for k in ("aw", "vdv", "mtvv", "a8", "exposure_s", "crest_factor"):
            assert off[k] is None or close(live[k], off[k]), (live["subject_id"], k, live[k], off[k])
        assert live["lost_s"] == off["lost_s"] == 0.0
    assert ranking is not None and ref.ranking is not None
    assert [s["layout_id"] for s in ranking] == [s.layout_id for s in ref.ranking.layouts]
    for live, off in zip(ranking, ref.ranking.layouts, strict=True):
        assert close(live["vi"], off.vi), (live, off)


def log_counts(rec: Path) -> dict[str, int]:
    """Messages per topic over every part of the MCAP log under ``rec`` (complete parts only)."""
    from rosbags.highlevel import AnyReader

    bags = sorted(p for p in rec.iterdir() if (p / "metadata.yaml").exists())
    assert bags and not list(rec.glob("*.partial")) and not list(rec.glob("*.incomplete")), list(rec.iterdir())
    counts: dict[str, int] = {}
    for bag in bags:
        with AnyReader([bag], default_typestore=bagio.typestore()) as r:
            for c, _t, _raw in r.messages():
                counts[c.topic] = counts.get(c.topic, 0) + 1
    return counts


def assert_log_complete(counts: dict[str, int], ref: pl.ReplayResult, n_blocks: int) -> None:
    """Per stream topic, the log holds what was published: one per block (ratings: + the final one,
    VI: one per second of data + the final one, one stream end)."""
    for t in ("/hems/floor_accel", "/hems/hub_loads", "/clock"):
        assert counts.get(t) == n_blocks, (t, counts.get(t), n_blocks)
    for s in SUBJECTS:
        assert counts.get(f"/hems/subjects/{s}/accel") == n_blocks, (s, counts)
        assert counts.get(f"/hems/subjects/{s}/rating") == n_blocks + 1, (s, counts)
    assert counts.get("/hems/vi") == len(ref.vi) + 1, (counts.get("/hems/vi"), len(ref.vi))
    assert counts.get("/hems/stream_end") == 1 and counts.get("/hems/active_layout") == 1
    assert counts.get("/hems/layout_ranking", 0) >= 1


def final_json(proc, who: str, timeout: float = 120) -> dict:
    return json.loads(proc.wait_for(rf"hems_vibration {who} final (\{{.*\}})", timeout).group(1))


def start_nodes(ros_procs, params: Path, tag: str, rec: Path | None, *vehicle_args: str) -> dict:
    """Every node its own process, all started at once; the vehicle waits for the graph by itself."""
    ros_args = ["--ros-args", "--params-file", str(params)]
    procs = {}
    for s in SUBJECTS:
        procs[s] = ros_procs.start(f"{s}{tag}", [str(BIN / "subject_node"), *ros_args, "-p", f"subject_id:={s}"])
    procs["rater"] = ros_procs.start(f"rater{tag}", [str(BIN / "rater_node"), *ros_args])
    procs["advisor"] = ros_procs.start(f"advisor{tag}", [str(BIN / "layout_advisor_node"), *ros_args]
                                       + (["-p", f"record_dir:={rec}"] if rec is not None else []))
    # no wait_for_recorder: the advisor says it records, and the vehicle waits for the log too
    procs["vehicle"] = ros_procs.start(f"vehicle{tag}", [str(BIN / "vehicle_node"), *ros_args, *vehicle_args])
    for p in procs.values():
        p.wait_for(READY, 90)
    return procs


# ----------------------------------------------------------------------------- live = offline
@pytest.mark.parametrize("pacing,block_s", [("realtime", 0.05), ("fast", 1.0)])
def test_nodes_one_per_process_equal_replay_and_log_every_block(ros_procs, tmp_path: Path, bag: Path, pacing: str,
                                                                block_s: float) -> None:
    # realtime at 4x: 2.5 s of wall time for 200 blocks of 50 ms
    params = write_params(tmp_path, bag, block_s, pacing=pacing, rate_factor=4.0)
    rec = tmp_path / "rec"
    procs = start_nodes(ros_procs, params, pacing, rec)
    veh = final_json(procs["vehicle"], "vehicle", 180)
    assert procs["vehicle"].wait(30) == 0
    fin = final_json(procs["rater"], "rater")
    adv = final_json(procs["advisor"], "layout_advisor")
    assert procs["rater"].wait(30) == 0 and procs["advisor"].wait(60) == 0
    ref = reference(params, block_s)
    n_blocks = math.ceil(SECONDS / block_s - 1e-9)
    assert veh == {"blocks": n_blocks, "complete": True, "unacknowledged_blocks": [], "ack_timeouts": 0,
                   "foreign_end": None}
    assert fin["complete"] is True and adv["complete"] is True and fin["missing"] == []
    assert_equal_to_replay(fin["ratings"], fin["vi"], adv["ranking"], ref)
    assert_log_complete(log_counts(rec), ref, n_blocks)


@pytest.mark.parametrize("pacing,block_s", [("fast", 0.05), ("realtime", 1.0)])
def test_composed_graph_equals_replay_and_logs_every_block(tmp_path: Path, bag: Path, pacing: str,
                                                           block_s: float) -> None:
    params = write_params(tmp_path, bag, block_s)
    out, rec = tmp_path / "graph.json", tmp_path / "rec"
    res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--config", str(params), "--pacing", pacing,
                          "--rate-factor", "10", "--record-dir", str(rec), "--json", str(out),
                          "--log-level", "warn"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    # a clean shutdown prints no traceback (the advisor's worker once woke a destroyed node)
    assert "Traceback" not in res.stderr and "InvalidHandle" not in res.stderr, res.stderr
    assert "INCOMPLETE" not in res.stdout
    got = json.loads(out.read_text())
    ref = reference(params, block_s)
    n_blocks = math.ceil(SECONDS / block_s - 1e-9)
    assert got["complete"] is True and got["vehicle"]["blocks"] == n_blocks
    assert_equal_to_replay(got["ratings"], got["final_vi"]["vi"], got["ranking"], ref)
    assert_log_complete(log_counts(rec), ref, n_blocks)


# ----------------------------------------------------------------------------- peer faults
def test_rater_killed_and_restarted_fast_pacing_vehicle_times_out_and_resyncs(ros_procs, tmp_path: Path,
                                                                              bag: Path) -> None:
    # without a rater the vehicle goes on 2 blocks per second: the 200 blocks outlast its restart
    params = write_params(tmp_path, bag, 0.05, pacing="fast", ack_timeout_s=1.0, max_in_flight=2)
    procs = start_nodes(ros_procs, params, "k", None)
    procs["vehicle"].wait_for("streaming: source", 60)
    assert procs["rater"].stop(10, sig=signal.SIGKILL) != 0
    # the vehicle gives up waiting, goes on, and counts what was never acknowledged
    timeout = procs["vehicle"].wait_for(r"hems_vibration vehicle ack_timeout blocks=(\d+)\.\.(\d+)", 60)
    assert int(timeout.group(1)) <= int(timeout.group(2))
    rater = ros_procs.start("rater_k2", [str(BIN / "rater_node"), "--ros-args", "--params-file", str(params)],
                            ready=READY, timeout=90)
    resync = procs["vehicle"].wait_for(r"hems_vibration vehicle resync block=(\d+) unacked=(\d+)", 120)
    veh = final_json(procs["vehicle"], "vehicle", 180)
    assert procs["vehicle"].wait(30) == 0
    fin = final_json(rater, "rater")
    assert rater.wait(30) == 0
    assert veh["complete"] is True and veh["blocks"] == 200 and veh["ack_timeouts"] >= 1
    lost_blocks = veh["unacknowledged_blocks"]
    assert lost_blocks and max(lost_blocks) < int(resync.group(1)) <= 199
    # the restarted rater rated from where it joined: everything before is lost time, counted from sample 0
    assert fin["complete"] is True
    for r in fin["ratings"]:
        assert r["lost_s"] > 0 and math.isclose(r["exposure_s"] + r["lost_s"], SECONDS, rel_tol=1e-9), r
        assert r["lost_s"] >= len(lost_blocks) * 0.05 - 1e-9  # at least what the vehicle never heard back of


def test_rater_killed_and_restarted_realtime_pacing_rating_resumes(ros_procs, tmp_path: Path, bag: Path) -> None:
    # real time at half speed: the 10 s of data last 20 s of wall time, several times a rater's
    # restart (1-3 s to ready on a loaded 2-core machine; a quarter speed, 40 s, was the suite's slowest test)
    params = write_params(tmp_path, bag, 0.05, pacing="realtime", rate_factor=0.5)
    procs = start_nodes(ros_procs, params, "r", None)
    procs["vehicle"].wait_for("streaming: source", 60)
    assert procs["rater"].stop(10, sig=signal.SIGKILL) != 0
    rater = ros_procs.start("rater_r2", [str(BIN / "rater_node"), "--ros-args", "--params-file", str(params)],
                            ready=READY, timeout=90)
    # the pace of the source never depended on the rater: it reaches the end, complete
    veh = final_json(procs["vehicle"], "vehicle", 180)
    assert procs["vehicle"].wait(30) == 0 and veh["complete"] is True and veh["blocks"] == 200
    fin = final_json(rater, "rater", 60)
    assert rater.wait(30) == 0 and fin["complete"] is True
    # the restarted rater rated from where it joined; what it missed is lost time, counted from sample 0
    for r in fin["ratings"]:
        assert 0 < r["lost_s"] < SECONDS and r["exposure_s"] > 0.5, r
        assert math.isclose(r["exposure_s"] + r["lost_s"], SECONDS, rel_tol=1e-9), r
    # the subject processes kept running through the outage
    for s in SUBJECTS:
        assert procs[s].popen.poll() in (None, 0)


def test_spurious_end_of_stream_ends_the_graph_marked_incomplete(ros_procs, tmp_path: Path, bag: Path) -> None:
    # readers of /hems/floor_accel besides the vehicle's own watch: 3 subjects + the rogue; the vehicle waits
    # for all of them, so the rogue's reader is matched before block 60 goes out (with the default count,
    # subjects only, it was not always: once on CI it never saw block 60). The rogue's writer is matched
    # with 3 subjects + the watch + its own reader before it arms.
    params = write_params(tmp_path, bag, 0.05, min_floor_subscribers=len(SUBJECTS) + 1)
    rogue = ros_procs.python("rogue", HERE / "procs" / "eos_pub.py", "60", "1", str(len(SUBJECTS) + 2),
                             ready="READY")
    out = tmp_path / "graph.json"
    graph = ros_procs.start("graph", [str(BIN / "hems-vibration"), "graph", "--config", str(params),
                                      "--pacing", "fast", "--json", str(out)])
    sent = int(rogue.wait_for(r"SENT (\d+)", 180).group(1))
    assert graph.wait(180) == 1, graph.output()  # ended by itself: no hang
    text = "\n".join(graph.lines)
    assert "INCOMPLETE: the stream ended before the end of the source" in text
    assert f"an end_of_stream not from the source at block {sent}" in text or "hems_vibration vehicle foreign_end" \
        in text
    got = json.loads(out.read_text())
    assert got["complete"] is False and got["vehicle"]["complete"] is False
    assert got["vehicle"]["foreign_end"]["sequence"] == sent
    # the source stopped right after the spurious end (a few blocks in flight), not at its own end
    assert sent <= got["vehicle"]["blocks"] - 1 < sent + 10
    assert got["advisor"]["complete"] is False
    for r in got["ratings"]:
        assert r["exposure_s"] + r["lost_s"] < 5.0  # about 3 s of the 10 s were rated, not all
