"""Clean shutdown of the node executables: exit 0 on SIGINT and SIGTERM, MCAP log complete.

Each cycle starts a layout_advisor_node hosting the graph logger (``record_dir``,
small split size so a part is often being finished when the signal lands), a
rater_node and a vehicle_node (real-time pacing, waiting for its graph) as real processes, while a publisher streams floor blocks into the
log; both are stopped by a signal at a varying moment after their readiness
line. Before the fix about a third of the stops exited 1 (rclpy's handler shut
the context down while the executor rebuilt its wait set) and a SIGINT could
leave the log ``.partial``.
"""

from __future__ import annotations

import json
import signal
import sys
import time
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

sys.path.insert(0, str(Path(__file__).parent))

from hems_vibration import bagio  # noqa: E402
from hems_vibration.signal_block import from_msg  # noqa: E402

HERE = Path(__file__).parent
BIN = Path(sys.executable).parent
CYCLES = 10
READY = r"hems_vibration \w+ ready"


def params_file(tmp: Path) -> Path:
    p = tmp / "params.yaml"
    p.write_text("\n".join(["/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
                            "    block_s: 0.5", "    advisor_window_s: 1.0", "    source: \"model\"",
                            "    duration_s: 2.0"]) + "\n")
    return p


def floor_sequences(bag: Path) -> list[int]:
    from rosbags.highlevel import AnyReader

    with AnyReader([bag], default_typestore=bagio.typestore()) as r:
        conns = [c for c in r.connections if c.topic == "/hems/floor_accel"]
        if not conns:  # the logger had not discovered the topic yet; messages([]) would mean "all"
            return []
        return [from_msg(r.deserialize(raw, c.msgtype)).sequence for c, _t, raw in r.messages(connections=conns)]


def test_nodes_exit_0_on_repeated_sigint_and_sigterm_with_complete_log(ros_procs, tmp_path: Path) -> None:
    params = params_file(tmp_path)
    ros_procs.python("pub", HERE / "procs" / "rec_pub.py", "stream", "0", "0", "0", ready="READY")
    codes: list[tuple[int, str, int, int, int]] = []
    for cycle in range(CYCLES):
        sig = signal.SIGTERM if cycle % 4 == 3 else signal.SIGINT
        rec = tmp_path / f"rec{cycle}"
        ros_args = ["--ros-args", "--params-file", str(params)]
        adv = ros_procs.start(f"advisor{cycle}", [str(BIN / "layout_advisor_node"), *ros_args,
                                                  "-p", f"record_dir:={rec}", "-p", "split_bytes:=20000"])
        rater = ros_procs.start(f"rater{cycle}", [str(BIN / "rater_node"), *ros_args])
        veh = ros_procs.start(f"vehicle{cycle}", [str(BIN / "vehicle_node"), *ros_args, "-p", "pacing:=realtime"])
        for p in (adv, rater, veh):
            p.wait_for(READY, 60)
        time.sleep(0.02 + 0.04 * cycle)  # the signal lands at a different moment each cycle
        with ThreadPoolExecutor(3) as pool:  # all three at once (and quicker)
            rcs = list(pool.map(lambda p: p.stop(20, sig=sig), (rater, adv, veh)))
        codes.append((cycle, sig.name, *rcs))
        assert not list(rec.glob("*.partial")), (cycle, sorted(p.name for p in rec.iterdir()))
        bags = sorted(p for p in rec.iterdir() if (p / "metadata.yaml").exists())
        assert bags, (cycle, adv.output())
        assert {f"hems_vibration layout_advisor recorded {b}" for b in bags} <= set(adv.lines), adv.output()
        seqs = [s for b in bags for s in floor_sequences(b)]
        # every block the logger wrote is in a readable part, none missing in between
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs))) if seqs else True
    assert all(c[2:] == (0, 0, 0) for c in codes), json.dumps(codes)
    # Whether the logger has discovered the stream before the signal lands is a race
    # (seen: no cycle recorded it on a fresh CI machine), so data completeness to the
    # last block under SIGINT/SIGTERM is asserted deterministically in test_recorder.py
    # (test_graph_log_stopped_midstream_is_complete_to_last_block); here it is checked
    # whenever a cycle did record floor blocks.
