"""Benchmark: what a Foxglove client of the live view costs the graph (issue 15).

One run of the demo graph (each node its own process, model source paced in
real time, 1 kHz, 200 ms blocks, endless) with ``live_view_node`` in a process of
its own, measured in three consecutive phases of ``--phase`` s each:

1. ``none``: the live view serves, no client is connected;
2. ``reading``: a WebSocket client (test/foxglove_client.py, the Foxglove
   protocol) subscribes to every channel and reads all the time;
3. ``stalled``: that client is gone; another one subscribes to every channel
   with a 4 KiB receive buffer and 536-byte segments, and then never reads again.

Per phase: the latency from a floor block's publication to each SubjectRating
computed from it (DDS source timestamps, p50/p99 over blocks x subjects, as
bench/graph_realtime.py measures it, whose probe this reuses), blocks dropped
or not rated by every subject, and the live view's own counters from its
``live view`` status on /diagnostics (messages dropped from its queue, SDK
outbox-full reports, slow clients). The graph must not notice the stalled
client: its latency and drops stay those of the other phases (within the noise
of a shared machine); the live view reports the client as slow.

Every process in the environment of ``tools/ros_env.sh`` (DDS on 127.0.0.1), a
ROS domain of its own, the WebSocket server on 127.0.0.1. Last line:
``none_p99_ms=… reading_p99_ms=… stalled_p99_ms=… …_dropped_blocks=… stalled_outbox_full=…``.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import sys
import tempfile
import threading
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(REPO / "test"))
import graph_realtime as gr  # noqa: E402 - the probe, latency statistics and command lines of the graph bench

LISTENING = re.compile(r"hems_vibration live_view listening ws://127\.0\.0\.1:(\d+)")


class Reader:
    """A Foxglove client that reads everything, in a thread of its own."""

    def __init__(self, port: int) -> None:
        from foxglove_client import FoxgloveClient

        self.client = FoxgloveClient(port)
        self._stop = threading.Event()
        self.thread = threading.Thread(target=lambda: self.client.pump(lambda c: self._stop.is_set(), 1e9),
                                       daemon=True)
        self.thread.start()

    def received(self) -> int:
        return sum(len(v) for v in self.client.messages.values())

    def close(self) -> None:
        self._stop.set()
        self.thread.join(5)
        self.client.close()


def live_view_status() -> dict[str, str]:
    with _diag_lock:
        return dict(_diag_latest)


_diag_lock = threading.Lock()
_diag_latest: dict[str, str] = {}


def _on_diagnostics(msg) -> None:
    for s in msg.status:
        if s.name.endswith("live view"):
            with _diag_lock:
                _diag_latest.clear()
                _diag_latest.update({kv.key: kv.value for kv in s.values})
                _diag_latest["level"] = str(s.level[0] if isinstance(s.level, bytes) else s.level)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--phase", type=float, default=20.0, help="wall s per phase (20)")
    ap.add_argument("--block-ms", type=float, default=200.0, help="block length, ms (200)")
    ap.add_argument("--client-backlog", type=int, default=1024, help="the live view's outbox per client (1024)")
    ap.add_argument("--keep", action="store_true", help="keep the work directory (logs)")
    args = ap.parse_args()

    domain, _lock = gr.claim_domain()
    os.environ.update(gr.loopback_env(domain, "live_view_stall"))
    env = dict(os.environ)
    print(f"live_view_stall: ROS_DOMAIN_ID={domain}, DDS on loopback, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f} (a shared machine makes every number here noisy)", flush=True)
    subjects = gr.demo_subjects("demo")
    workdir = Path(tempfile.mkdtemp(prefix="hems_bench_live_view_"))
    gr.WORKDIR = workdir
    graph_p = {"models": "demo", "source": "model", "sample_rate_hz": 1000.0, "block_s": args.block_ms / 1000.0,
               "duration_s": 0.0}
    vehicle_p = {"pacing": "realtime", "rate_factor": 1.0, "min_floor_subscribers": len(subjects) + 1}
    probe = gr.Probe()
    from diagnostic_msgs.msg import DiagnosticArray

    probe.node.create_subscription(DiagnosticArray, "/diagnostics", _on_diagnostics, 50)
    graph = gr.Graph(env, workdir)
    results: dict[str, object] = {}
    status = "ok"
    reader: Reader | None = None
    stalled = None
    try:
        lv = graph.start("live_view", [str(gr.BIN / "live_view_node"), "--ros-args", "-p", "port:=0",
                                       "-p", f"client_backlog:={args.client_backlog}"])
        for name, argv in gr.graph_commands(graph_p, vehicle_p, None, gr.default_params_file(), subjects, False):
            graph.start(name, argv)
        gr._wait(lambda: LISTENING.search(lv.log.read_text()) is not None, 90, graph, "the live view")
        port = int(LISTENING.search(lv.log.read_text()).group(1))
        gr._wait(lambda: len(probe.snapshot().ratings) >= len(subjects) and all(probe.snapshot().ratings.values()),
                 120, graph, "ratings of every subject")
        print(f"live_view_stall: live view on ws://127.0.0.1:{port}; {len(subjects)} subjects; "
              f"{args.phase:g} s per phase", flush=True)
        for phase in ("none", "reading", "stalled"):
            if phase == "reading":
                reader = Reader(port)
            elif phase == "stalled":
                if reader is not None:
                    results["reading_client_received"] = reader.received()
                    reader.close()
                from foxglove_client import FoxgloveClient

                stalled = FoxgloveClient(port, rcvbuf=4096, maxseg=536)
                stalled.pump(lambda c: len(c.topics) > 0 and c._sub_topic, 30)  # subscribed; never read again
            time.sleep(1.0)
            before = live_view_status()
            probe.reset()
            t0 = time.monotonic()
            while time.monotonic() - t0 < args.phase:
                if graph.failed():
                    raise RuntimeError(f"a graph process failed:\n{graph.tail()}")
                time.sleep(0.2)
            d = probe.snapshot()
            time.sleep(1.2)  # the live view's next status (once a second)
            after = live_view_status()
            lat = gr.latency_stats(d, len(subjects))
            dropped_blocks = d.floor_gap_blocks + lat["unrated_blocks"]
            lv_dropped = int(after.get("dropped", 0)) - int(before.get("dropped", 0))
            outbox = int(after.get("outbox_full_reports", 0))
            print(f"  {phase:8s} latency floor block -> rating p50 {lat['latency_p50_ms']:.2f} ms, "
                  f"p99 {lat['latency_p99_ms']:.2f} ms over {lat['blocks_checked']} blocks x "
                  f"{lat['subjects_seen']} subjects; graph blocks dropped/unrated {dropped_blocks}; live view: "
                  f"{lv_dropped} dropped from its queue, outbox-full reports {outbox} (slow clients: "
                  f"{after.get('slow_clients') or '-'}), {after.get('clients', '?')} client(s)", flush=True)
            results.update({f"{phase}_p50_ms": lat["latency_p50_ms"], f"{phase}_p99_ms": lat["latency_p99_ms"],
                            f"{phase}_dropped_blocks": dropped_blocks, f"{phase}_queue_drops": lv_dropped,
                            f"{phase}_outbox_full": outbox})
        if stalled is not None:
            results["stalled_client_reported"] = stalled.address in str(live_view_status().get("slow_clients"))
    except RuntimeError as exc:
        print(f"live_view_stall: FAILED: {exc}", flush=True)
        status = "failed"
    finally:
        if reader is not None:
            reader.close()
        if stalled is not None:
            stalled.close()
        graph.stop()
        probe.close()
        if args.keep:
            print(f"live_view_stall: work directory kept: {workdir}")
        else:
            shutil.rmtree(workdir, ignore_errors=True)
    results["loadavg_1min"] = os.getloadavg()[0]
    print(" ".join(f"{k}={gr._fmt(v)}" for k, v in results.items()) + f" status={status}")
    return 0 if status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
