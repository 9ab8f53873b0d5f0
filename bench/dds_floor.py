"""The floor under the graph's CPU and start-up: the same messages, no work (issue 17, items 1 and 2).

``bench/graph_realtime.py`` measures the demo graph at 1 kHz in 50 ms blocks. Most of
what it measures is not the graph's arithmetic but the cost of moving its messages
through rclpy and Fast DDS. This bench builds a graph of the same shape whose nodes
compute nothing:

* ``source`` (the vehicle): a wall timer at the block period publishes a floor block,
  a hub-load block and a plot batch, of the demo graph's sizes; it subscribes to the
  acknowledgements and to its own floor topic (as the vehicle does, to notice a foreign
  end of stream);
* six ``subject`` nodes: each takes the floor block and publishes its own block;
* ``rater``: when every subject has delivered a block, it publishes six SubjectRatings,
  a plot batch and an acknowledgement, and once per second of data a VibrationIndex and
  a DiagnosticArray;
* ``logger`` (the layout advisor): subscribes to every topic, raw, as the MCAP log does,
  and to the hub loads and the VI deserialised, as the advisor does; it keeps nothing.

Message types, sizes, QoS (RELIABLE, KEEP_ALL), executor (rclpy's EventsExecutor) and
the DDS set-up (every socket on loopback, ``tools/ros_env.sh``, a ROS domain of its own)
are the graph's. Measured, one process per node and all nodes in one process:

* CPU of every process over ``--duration`` s of wall time (``/proc/<pid>/stat``), in
  cores: what the graph's topology costs before it does anything;
* start-up: from launching the processes to the rater's first acknowledgement (the
  first "rated" block), i.e. Python, numpy and rclpy imports, the DDS participants,
  discovery and matching, with nothing of the project imported.

``bench/graph_realtime.py`` runs it right after its real-time part and prints the graph's CPU as a
multiple of this floor (a shared machine drifts: compare within one run).
Usage: python bench/dds_floor.py [--duration 20] [--block-ms 50] [--rate 1000] [--mode both|processes|composed]
Last line: ``floor_cores=… floor_composed_cores=… floor_first_block_s=… floor_composed_first_block_s=…``.
"""

from __future__ import annotations

import argparse
import os
import re
import sys
import tempfile
import time
from pathlib import Path

BENCH = Path(__file__).resolve().parent
sys.path.insert(0, str(BENCH))
from graph_realtime import Graph, claim_domain, loopback_env  # noqa: E402  (the same isolation and processes)

#: the demo graph's subjects and the channels each publishes (the patient: two rating points)
SUBJECTS = {"pilot1": 1, "pilot2": 1, "crew1": 1, "crew2": 1, "patient": 2, "equipment": 1}
FLOOR_CHANNELS = 8     # the floor block of the demo layout: 8 attachment DOFs (3.5 kB at 50 ms)
HUB_CHANNELS = 4       # hub.fx/fy/fz and the rotor phase channel (1.8 kB at 50 ms)
FLOOR_PLOT_SERIES = 8  # one plot series per attachment point
PLOT_RATE_HZ = 100.0   # the demo params' plot_rate_hz (waveforms)
METRICS_RATE_HZ = 10.0  # the demo params' plot_metrics_rate_hz (running rms, a_w)
FIRST = re.compile(r"^FLOOR_FIRST_RATED ([0-9.]+)$", re.M)


# --- the nodes (in the child processes) -------------------------------------------------------

def _qos():
    from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

    # hems_vibration.nodes.common.block_qos(), written out: this bench imports nothing of the project
    return QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE)


def _block(cls, seq: int, channels: int, samples: int, rate_hz: float):
    import array

    m = cls()
    m.sequence = seq
    m.first_sample_index = seq * samples
    m.sample_rate = rate_hz
    m.channels = [f"c{i}:acc" for i in range(channels)]
    m.units = ["m/s^2"] * channels
    m.samples = samples
    m.data = array.array("d", bytes(8 * channels * samples))
    return m


def _plot_batch(cls, series: int, points: int):
    import array

    m = cls()
    m.topics = [f"/hems/plot/series_{i}" for i in range(series)]
    m.frame_ids = ["cabin"] * series
    m.counts = [points] * series
    m.stamps_ns = array.array("q", bytes(8 * series * points))
    m.xyz = array.array("d", bytes(24 * series * points))
    return m


def make_nodes(role: str, block_samples: int, rate_hz: float) -> list:
    """The rclpy nodes of ``role`` (source | subject:<id> | rater | logger | all)."""
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
    from hems_vibration_msgs.msg import PlotPoints, SignalBlock, SubjectRating, VibrationIndex
    from rclpy.node import Node
    from std_msgs.msg import String

    qos = _qos()
    period_s = block_samples / rate_hz
    blocks_per_s = max(1, round(1.0 / period_s))
    nodes = []
    roles = ["source", *(f"subject:{s}" for s in SUBJECTS), "rater", "logger"] if role == "all" else [role]
    for r in roles:
        if r == "source":
            n = Node("vehicle")
            pubs = (n.create_publisher(SignalBlock, "hems/floor_accel", qos),
                    n.create_publisher(SignalBlock, "hems/hub_loads", qos),
                    n.create_publisher(PlotPoints, "hems/plot_points", qos))
            plot_points = max(1, round(PLOT_RATE_HZ * period_s))
            state = {"seq": 0}

            def tick(pubs=pubs, state=state, plot_points=plot_points) -> None:
                seq = state["seq"]
                state["seq"] += 1
                pubs[0].publish(_block(SignalBlock, seq, FLOOR_CHANNELS, block_samples, rate_hz))
                pubs[1].publish(_block(SignalBlock, seq, HUB_CHANNELS, block_samples, rate_hz))
                pubs[2].publish(_plot_batch(PlotPoints, FLOOR_PLOT_SERIES, plot_points))

            n.create_subscription(String, "hems/ack", lambda m: None, qos)
            n.create_subscription(SignalBlock, "hems/floor_accel", lambda m: None, qos)
            n.create_timer(period_s, tick)
        elif r.startswith("subject:"):
            sid = r.split(":", 1)[1]
            n = Node(f"subject_{sid}")
            pub = n.create_publisher(SignalBlock, f"hems/subjects/{sid}/accel", qos)
            n.create_subscription(SignalBlock, "hems/floor_accel", lambda m, pub=pub, c=SUBJECTS[sid]: pub.publish(
                _block(SignalBlock, m.sequence, c, block_samples, rate_hz)), qos)
        elif r == "rater":
            n = Node("rater")
            rating = {s: n.create_publisher(SubjectRating, f"hems/subjects/{s}/rating", qos) for s in SUBJECTS}
            plot = n.create_publisher(PlotPoints, "hems/plot_points", qos)
            ack = n.create_publisher(String, "hems/ack", qos)
            vi = n.create_publisher(VibrationIndex, "hems/vi", qos)
            diag = n.create_publisher(DiagnosticArray, "diagnostics", 10)
            # per block and subject: the waveform's points, and the running rms and a_w at their rate
            pts = max(1, round(PLOT_RATE_HZ * period_s)) + max(1, round(2 * METRICS_RATE_HZ * period_s))
            got: dict[int, int] = {}
            first = []

            def on_accel(m, got=got, first=first, rating=rating, plot=plot, ack=ack, vi=vi, diag=diag,
                         pts=pts) -> None:
                seq = m.sequence
                got[seq] = got.get(seq, 0) + 1
                if got[seq] < len(SUBJECTS):
                    return
                del got[seq]
                for s, p in rating.items():
                    r_ = SubjectRating()
                    r_.subject_id, r_.role, r_.location, r_.weighting = s, "pilot", "1L", "Wk"
                    p.publish(r_)
                plot.publish(_plot_batch(PlotPoints, len(SUBJECTS), pts))
                if seq % blocks_per_s == blocks_per_s - 1:
                    v = VibrationIndex()
                    v.layout_id, v.subject_ids, v.aw = "baseline", list(SUBJECTS), [0.0] * len(SUBJECTS)
                    vi.publish(v)
                    d = DiagnosticArray()
                    d.status = [DiagnosticStatus(name=s, message="ok") for s in SUBJECTS]
                    diag.publish(d)
                ack.publish(String(data=f"block {seq}"))
                if not first:
                    first.append(time.monotonic())
                    print(f"FLOOR_FIRST_RATED {first[0]:.6f}", flush=True)

            for s in SUBJECTS:
                n.create_subscription(SignalBlock, f"hems/subjects/{s}/accel", on_accel, qos)
        elif r == "logger":
            n = Node("layout_advisor")
            topics = [("hems/floor_accel", SignalBlock), ("hems/hub_loads", SignalBlock), ("hems/ack", String),
                      ("hems/vi", VibrationIndex), ("hems/plot_points", PlotPoints), ("diagnostics", DiagnosticArray)]
            topics += [(f"hems/subjects/{s}/{k}", c) for s in SUBJECTS
                       for k, c in (("accel", SignalBlock), ("rating", SubjectRating))]
            for t, c in topics:
                n.create_subscription(c, t, lambda raw: None, qos, raw=True)
            n.create_subscription(SignalBlock, "hems/hub_loads", lambda m: None, qos)
            n.create_subscription(VibrationIndex, "hems/vi", lambda m: None, qos)
        else:
            raise SystemExit(f"dds_floor: unknown role {r!r}")
        nodes.append(n)
    return nodes


def child(role: str, block_samples: int, rate_hz: float) -> int:
    import signal

    import numpy  # noqa: F401  (every node of the graph has it: the message modules load it anyway)
    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.experimental.events_executor import EventsExecutor

    rclpy.init()
    stop = []
    signal.signal(signal.SIGINT, lambda *_: stop.append(1))
    signal.signal(signal.SIGTERM, lambda *_: stop.append(1))
    nodes = make_nodes(role, block_samples, rate_hz)
    ex = EventsExecutor()
    for n in nodes:
        ex.add_node(n)
    print(f"FLOOR_READY {role} {time.monotonic():.6f}", flush=True)
    try:
        check_at = 0.0
        while not stop:
            now = time.monotonic()
            if now >= check_at:  # as the graph's processes spin (hems_vibration.nodes.common._spin)
                if not rclpy.ok():
                    break
                check_at = now + 0.01
            ex.spin_once(timeout_sec=0.1)
    except ExternalShutdownException:
        pass
    for n in nodes:
        n.destroy_node()
    rclpy.try_shutdown()
    return 0


# --- the parent -----------------------------------------------------------------------------

def run(mode: str, args: argparse.Namespace, env: dict[str, str], workdir: Path) -> dict[str, float]:
    block_samples = round(args.rate * args.block_ms / 1000.0)
    roles = ["all"] if mode == "composed" else ["source", *(f"subject:{s}" for s in SUBJECTS), "rater", "logger"]
    graph = Graph(env, workdir / mode)
    (workdir / mode).mkdir(exist_ok=True)
    t0 = time.monotonic()
    try:
        for r in roles:
            graph.start(r.replace(":", "_"), [sys.executable, str(Path(__file__).resolve()), "--role", r,
                                              "--block-samples", str(block_samples), "--rate", str(args.rate)])
        rater_log = graph.procs[0 if mode == "composed" else -2].log
        deadline = t0 + 120
        while not FIRST.search(rater_log.read_text(errors="replace")):
            if graph.failed() or time.monotonic() > deadline:
                raise RuntimeError(f"no block through the {mode} graph:\n{graph.tail()}")
            time.sleep(0.02)
        first_s = float(FIRST.search(rater_log.read_text(errors="replace")).group(1)) - t0
        time.sleep(2.0)  # past start-up (discovery, the first blocks) before the window
        graph.mark_start()
        w0 = time.monotonic()
        time.sleep(args.duration)
        graph.mark_end()
        wall = time.monotonic() - w0
        if graph.failed():
            raise RuntimeError(f"a process of the {mode} graph failed:\n{graph.tail()}")
    finally:
        graph.stop()
    per = {p.name: ((p.cpu_at_end or 0.0) - p.cpu_at_start) / wall for p in graph.procs}
    total = sum(per.values())
    label = "one process per node" if mode == "processes" else "composed (one process)"
    print(f"  {label}: {total:.3f} cores ({', '.join(f'{k} {v:.3f}' for k, v in per.items())}); "
          f"launch to the first rated block {first_s:.2f} s", flush=True)
    return {"cores": total, "first_block_s": first_s}


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="measuring window, s of wall time (20)")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz (1000)")
    ap.add_argument("--block-ms", type=float, default=50.0, help="block length, ms (50)")
    ap.add_argument("--mode", choices=("both", "processes", "composed"), default="both")
    ap.add_argument("--role", help=argparse.SUPPRESS)
    ap.add_argument("--block-samples", type=int, help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.role:
        return child(args.role, args.block_samples, args.rate)

    domain, _lock = claim_domain()
    env = {**loopback_env(domain, "dds_floor"), "OPENBLAS_NUM_THREADS": "1"}
    print(f"dds_floor: ROS_DOMAIN_ID={domain}, DDS on loopback, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f}; {args.rate:g} Hz in {args.block_ms:g} ms blocks, {len(SUBJECTS)} subjects, "
          f"nodes that only pass the graph's messages on", flush=True)
    nan = float("nan")
    out = {"floor_cores": nan, "floor_first_block_s": nan, "floor_composed_cores": nan,
           "floor_composed_first_block_s": nan}
    status = "ok"
    with tempfile.TemporaryDirectory(prefix="hems_bench_floor_") as tmp:
        try:
            for mode in (("processes", "composed") if args.mode == "both" else (args.mode,)):
                r = run(mode, args, env, Path(tmp))
                key = "floor" if mode == "processes" else "floor_composed"
                out[f"{key}_cores"], out[f"{key}_first_block_s"] = r["cores"], r["first_block_s"]
        except RuntimeError as exc:
            print(f"dds_floor: FAILED: {exc}", flush=True)
            status = "failed"
    out["loadavg_1min"] = os.getloadavg()[0]
    print(" ".join(f"{k}={v:.4g}" for k, v in out.items()) + f" status={status}")
    return 0 if status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
