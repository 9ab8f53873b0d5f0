"""Benchmark of the ROS 2 node graph (issue 7): real-time load and latency, and fast replay.

Part 1 — real time: the demo graph (vehicle, one subject node per subject,
rater, layout_advisor; each its own OS process, or ``--composed`` for
``hems-vibration graph`` in one process) with the ``model`` source paced in
real time, 1 kHz, 50 ms blocks, for ``--duration`` s (60). Measured:

* CPU of all graph processes over the wall time of the run, in cores
  (``utime + stime`` from ``/proc/<pid>/stat``, sampled at the first floor
  block and at the end; psutil is not needed);
* latency from a floor block's publication to the publication of each
  SubjectRating computed from it: DDS source timestamps (the publisher's
  system clock at ``write``) of both messages, matched by data time (the
  rating's stamp = end of its floor block), p50 / p99 over blocks x subjects;
* dropped blocks: floor blocks missing (gap in ``first_sample_index``) or
  without a rating of every subject;
* where each process's CPU went over the same window: its spinning thread
  outside the nodes' callbacks (the executor: waiting, taking and
  deserialising messages, dispatching), inside them (the nodes' own work,
  thread CPU timed around every callback), and its other threads (the
  middleware's, a worker's) -- from the ``hems_vibration cpu`` line each
  process prints on SIGUSR1 with ``HEMS_VIBRATION_CPU_REPORT=1``;
* the floor, right after: the same messages through nodes that do no work
  (``bench/dds_floor.py``, same mode, same domain), and the graph's CPU as a
  multiple of it (``--no-floor`` skips it).

Part 2 — fast replay: the graph replays the shipped strut bag as fast as the
graph consumes (1 s blocks, flow control), timed from start-up to the final VI,
and from then (SIGINT) until every process has exited, the MCAP log closed;
against ``hems-vibration replay`` (no DDS) on the same bag, in the same run.

A probe node in this process (not counted in the CPU figure) subscribes to the
topics. Every process runs in the environment of ``tools/ros_env.sh`` (every DDS socket on
127.0.0.1) and a
ROS domain of its own. Last line: ``cpu_fraction=… latency_p99_ms=…
dropped_blocks=… replay_realtime_factor=…`` (+ further keys).
"""

from __future__ import annotations

import argparse
import fcntl
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

REPO = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
NODE_SCRIPTS = ("vehicle_node", "subject_node", "rater_node", "layout_advisor_node")
CLK_TCK = os.sysconf("SC_CLK_TCK")
RATING_TOPIC = re.compile(r"^/hems/subjects/([^/]+)/rating$")
#: what a graph process prints on SIGUSR1 with HEMS_VIBRATION_CPU_REPORT=1 (hems_vibration.nodes.common)
CPU_LINE = re.compile(r"^hems_vibration cpu nodes=\S+ spin_s=(?P<spin>\S+) callbacks_s=(?P<callbacks>\S+) "
                      r"executor_s=(?P<executor>\S+) other_threads_s=(?P<other>\S+) callbacks=(?P<calls>\d+)$", re.M)
WORKDIR = Path(tempfile.gettempdir())  # set to the run's work directory in main()


# --- isolation -------------------------------------------------------------------------------

def claim_domain() -> tuple[int, object]:
    """A free ROS domain in 20..99 (same lock files as the test suite, so they never collide)."""
    lock_dir = Path("/tmp/hems_vibration_ros_domains")
    lock_dir.mkdir(exist_ok=True)
    for domain in range(99, 19, -1):
        fh = open(lock_dir / f"{domain}.lock", "w")
        try:
            fcntl.flock(fh, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            fh.close()
            continue
        return domain, fh
    raise RuntimeError("no free ROS_DOMAIN_ID in 20..99")


# --- CPU from /proc ---------------------------------------------------------------------------

def loopback_env(domain: int, who: str) -> dict[str, str]:
    """``os.environ`` plus the project's one ROS environment (``tools/ros_env.sh``: every DDS socket on
    127.0.0.1), ROS domain ``domain`` and unbuffered output, ROS logs in a temporary directory;
    exits naming ``who`` when the script refuses."""
    res = subprocess.run(["bash", str(REPO / "tools" / "ros_env.sh"), "--print"], capture_output=True, text=True,
                         env=dict(os.environ, ROS_LOG_DIR=str(Path(tempfile.gettempdir()) / "hems_bench_ros_log")))
    if res.returncode != 0:
        sys.exit(f"{who}: {res.stderr.strip()}")
    return {**os.environ, **dict(line.split("=", 1) for line in res.stdout.splitlines()),
            "ROS_DOMAIN_ID": str(domain), "PYTHONUNBUFFERED": "1"}


def cpu_seconds(pid: int) -> float:
    """utime + stime (+ reaped children) of ``pid`` in s; 0 if the process is gone."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except (FileNotFoundError, ProcessLookupError):
        return 0.0
    fields = stat[stat.rindex(")") + 2:].split()
    # fields[0] is field 3 (state): utime=14, stime=15, cutime=16, cstime=17
    return sum(int(fields[i]) for i in (11, 12, 13, 14)) / CLK_TCK


@dataclass
class Proc:
    name: str
    popen: subprocess.Popen
    log: Path
    cpu_at_start: float = 0.0
    cpu_at_end: float | None = None
    cpu_seen: float = 0.0   # the latest CPU read while it ran (or as a zombie, before it was reaped)

    def cpu_now(self) -> float:
        return cpu_seconds(self.popen.pid)


class Graph:
    """The graph's processes; output of each goes to a log file (printed if it fails)."""

    def __init__(self, env: dict[str, str], workdir: Path) -> None:
        self.env = env
        self.workdir = workdir
        self.procs: list[Proc] = []

    def start(self, name: str, argv: list[str]) -> Proc:
        log = self.workdir / f"{name}.log"
        fh = open(log, "w")
        popen = subprocess.Popen(argv, stdout=fh, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
                                 env=self.env, cwd=REPO, start_new_session=True)
        p = Proc(name, popen, log)
        self.procs.append(p)
        return p

    def mark_start(self) -> None:
        for p in self.procs:
            p.cpu_at_start = p.cpu_now()

    def mark_end(self) -> None:
        for p in self.procs:
            p.cpu_at_end = p.cpu_now()

    def sample_cpu(self) -> None:
        """Keep each process's latest CPU: one that exits is read as a zombie, before poll() reaps it."""
        for p in self.procs:
            if p.popen.returncode is None:
                p.cpu_seen = max(p.cpu_seen, p.cpu_now())

    def cpu_used_s(self) -> float:
        return sum((p.cpu_at_end or 0.0) - p.cpu_at_start for p in self.procs)

    def ask_cpu_reports(self) -> None:
        """SIGUSR1 to every live process: each prints its ``hems_vibration cpu`` line (CPU_REPORT_ENV on)."""
        for p in self.procs:
            if p.popen.poll() is None:
                os.kill(p.popen.pid, signal.SIGUSR1)

    def cpu_reports(self, n: int, timeout: float = 5.0) -> dict[str, list[dict[str, float]]]:
        """The first ``n`` cpu lines of every process (fewer if it has not printed them within ``timeout``)."""
        deadline = time.monotonic() + timeout
        while True:
            got = {p.name: [{k: float(v) for k, v in m.groupdict().items()}
                            for m in CPU_LINE.finditer(p.log.read_text(errors="replace"))][:n] for p in self.procs}
            if all(len(v) >= n for v in got.values()) or time.monotonic() > deadline:
                return got
            time.sleep(0.1)

    def failed(self) -> list[Proc]:
        return [p for p in self.procs if p.popen.poll() not in (None, 0)]

    def stop(self, timeout: float = 15.0) -> None:
        for p in self.procs:
            if p.popen.poll() is None:
                try:
                    os.killpg(p.popen.pid, signal.SIGINT)
                except ProcessLookupError:
                    pass
        deadline = time.monotonic() + timeout
        for p in self.procs:
            try:
                p.popen.wait(max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                os.killpg(p.popen.pid, signal.SIGKILL)
                p.popen.wait(5)

    def tail(self, n: int = 15) -> str:
        out = []
        for p in self.procs:
            lines = p.log.read_text(errors="replace").splitlines()[-n:]
            out.append(f"---- {p.name} (rc={p.popen.poll()}) ----\n" + "\n".join(lines))
        return "\n".join(out)


# --- probe --------------------------------------------------------------------------------------

@dataclass
class ProbeData:
    floor: dict[int, int] = field(default_factory=dict)   # block end stamp ns -> source timestamp ns
    floor_first_wall: float | None = None
    floor_last_index: int | None = None
    floor_lost_samples: int = 0
    floor_samples: int = 0
    floor_gap_blocks: int = 0
    ratings: dict[str, dict[int, int]] = field(default_factory=dict)  # subject -> stamp ns -> source ts
    vi: list = field(default_factory=list)
    vi_last_wall: float | None = None
    end_of_stream_wall: float | None = None
    rating_first_wall: float | None = None  # the first SubjectRating of any subject


class Probe:
    """Subscriber node in this process: source timestamps of floor blocks and ratings, VIs."""

    def __init__(self) -> None:
        import rclpy
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

        from hems_vibration_msgs.msg import SignalBlock, VibrationIndex

        self.rclpy = rclpy
        rclpy.init()
        self.node = rclpy.create_node("bench_probe")
        self.qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        self.data = ProbeData()
        self.lock = threading.Lock()
        self._rating_subs: dict[str, object] = {}
        self.node.create_subscription(SignalBlock, "/hems/floor_accel", self._on_floor, self.qos)
        self.node.create_subscription(VibrationIndex, "/hems/vi", self._on_vi, self.qos)
        self.node.create_timer(0.2, self._discover)
        # single-threaded: rclpy's MultiThreadedExecutor busy-polls and would take CPU (and the GIL)
        # from the graph and from the in-process replay timed below
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self._stop = threading.Event()
        self.errors = 0
        self.thread = threading.Thread(target=self._spin, daemon=True)
        self.thread.start()

    def _spin(self) -> None:
        import traceback

        while not self._stop.is_set():
            try:
                self.executor.spin_once(timeout_sec=0.1)
            except Exception:
                if not self.rclpy.ok():
                    return  # context shut down
                # a failing callback must not silently end the probe (the numbers would be wrong)
                self.errors += 1
                if self.errors <= 3:
                    traceback.print_exc()

    def _discover(self) -> None:
        from hems_vibration_msgs.msg import SubjectRating

        for topic, _t in self.node.get_topic_names_and_types():
            m = RATING_TOPIC.match(topic)
            if m and topic not in self._rating_subs:
                sid = m.group(1)
                with self.lock:
                    self.data.ratings.setdefault(sid, {})
                self._rating_subs[topic] = self.node.create_subscription(
                    SubjectRating, topic, lambda msg, info, s=sid: self._on_rating(s, msg, info), self.qos)

    def _on_floor(self, msg, info) -> None:
        from hems_vibration.signal_block import sample_time_ns

        first, n, fs = int(msg.first_sample_index), int(msg.samples), float(msg.sample_rate)
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        # end of block = stamp + n / fs exactly as the rater stamps its rating (data time)
        end = stamp + (sample_time_ns(0, first + n, fs) - sample_time_ns(0, first, fs))
        with self.lock:
            d = self.data
            if d.floor_first_wall is None:
                d.floor_first_wall = time.monotonic()
            if d.floor_last_index is not None and first != d.floor_last_index:
                d.floor_lost_samples += first - d.floor_last_index
                d.floor_gap_blocks += max(1, round((first - d.floor_last_index) / max(n, 1)))
            d.floor_last_index = first + n
            d.floor_samples += n
            d.floor[end] = info["source_timestamp"]
            if msg.end_of_stream:
                d.end_of_stream_wall = time.monotonic()

    def _on_rating(self, sid: str, msg, info) -> None:
        stamp = msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec
        with self.lock:
            self.data.ratings.setdefault(sid, {})[stamp] = info["source_timestamp"]
            if self.data.rating_first_wall is None:
                self.data.rating_first_wall = time.monotonic()

    def _on_vi(self, msg, info) -> None:
        with self.lock:
            self.data.vi.append((msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9, msg.vi))
            self.data.vi_last_wall = time.monotonic()

    def reset(self) -> None:
        with self.lock:
            self.data = ProbeData()

    def snapshot(self) -> ProbeData:
        with self.lock:
            d = self.data
            return ProbeData(dict(d.floor), d.floor_first_wall, d.floor_last_index, d.floor_lost_samples,
                             d.floor_samples, d.floor_gap_blocks, {k: dict(v) for k, v in d.ratings.items()},
                             list(d.vi), d.vi_last_wall, d.end_of_stream_wall, d.rating_first_wall)

    def close(self) -> None:
        self._stop.set()
        self.thread.join(5)
        self.executor.shutdown(timeout_sec=2)
        self.node.destroy_node()
        self.rclpy.try_shutdown()


def latency_stats(d: ProbeData, n_subjects: int, settle_blocks: int = 2) -> dict[str, float]:
    """Latency (ms) floor block -> rating per subject, and the blocks that were not rated by all."""
    stamps = sorted(d.floor)
    # the last block may still be in flight when the run is cut off: leave it out
    stamps = stamps[settle_blocks:-1] if len(stamps) > settle_blocks + 1 else []
    lat: list[float] = []
    unrated = 0
    subjects = sorted(d.ratings)
    for s in stamps:
        got = [d.ratings[sid].get(s) for sid in subjects]
        if len(subjects) < n_subjects or any(g is None for g in got):
            unrated += 1
        lat += [(g - d.floor[s]) * 1e-6 for g in got if g is not None]
    arr = np.asarray(lat)
    return {
        "latency_p50_ms": float(np.percentile(arr, 50)) if arr.size else float("nan"),
        "latency_p99_ms": float(np.percentile(arr, 99)) if arr.size else float("nan"),
        "latency_max_ms": float(arr.max()) if arr.size else float("nan"),
        "blocks_checked": len(stamps),
        "unrated_blocks": unrated,
        "subjects_seen": len(subjects),
    }


# --- the graph's command lines --------------------------------------------------------------

def missing_nodes() -> list[str]:
    """Node executables whose script or module is not there yet."""
    import importlib.util

    out = []
    for script in NODE_SCRIPTS:
        module = f"hems_vibration.nodes.{script.removesuffix('_node')}"
        if (not (BIN / script).exists() and shutil.which(script) is None) or importlib.util.find_spec(module) is None:
            out.append(script)
    return out


def ros_params(params: dict[str, object]) -> list[str]:
    out: list[str] = []
    for k, v in params.items():
        if isinstance(v, bool):
            v = "true" if v else "false"
        elif isinstance(v, float):
            # a float parameter must look like one (`0` would be an integer and be rejected)
            t = f"{v:.10f}".rstrip("0")
            v = t + "0" if t.endswith(".") else t
        elif isinstance(v, (list, tuple)):
            v = "[" + ",".join(f"'{x}'" if isinstance(x, str) else str(x) for x in v) + "]"
        out += ["-p", f"{k}:={v}"]
    return out


def node_argv(script: str, node_params: dict[str, object], params_file: Path | None) -> list[str]:
    exe = str(BIN / script) if (BIN / script).exists() else script
    argv = [exe, "--ros-args"]
    if params_file is not None:
        argv += ["--params-file", str(params_file)]
    return argv + ros_params(node_params)


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=60.0, help="real-time run, s of data (60)")
    ap.add_argument("--rate", type=float, default=1000.0, help="sample rate, Hz (1000)")
    ap.add_argument("--block-ms", type=float, default=50.0, help="real-time block length, ms (50)")
    ap.add_argument("--replay-block-s", type=float, default=1.0, help="fast-replay block length, s (1)")
    ap.add_argument("--bag", type=Path, default=None, help="strut bag for the replay part (default: shipped bag)")
    ap.add_argument("--composed", action="store_true", help="run `hems-vibration graph` (one process)")
    ap.add_argument("--params-file", type=Path, default=None, help="ROS params file for all nodes (default with --models demo: config/nodes/demo.yaml)")
    ap.add_argument("--models", default="demo", help="models spec of the graph (default demo: six subjects)")
    ap.add_argument("--skip-replay", action="store_true")
    ap.add_argument("--skip-realtime", action="store_true")
    ap.add_argument("--no-record", action="store_true", help="without the MCAP log of the layout advisor")
    ap.add_argument("--keep", action="store_true", help="keep the work directory (logs, MCAP)")
    ap.add_argument("--no-floor", action="store_true",
                    help="real time without the no-work floor run after it (bench/dds_floor.py, up to 20 s more)")
    ap.add_argument("--executor", choices=("events", "single"), default="events",
                    help="the nodes' rclpy executor (HEMS_VIBRATION_EXECUTOR): events (default) or single-threaded")
    args = ap.parse_args()

    domain, _lock = claim_domain()
    os.environ.update(loopback_env(domain, "graph_realtime"))  # the probe node in this process too
    os.environ["HEMS_VIBRATION_EXECUTOR"] = args.executor
    # every graph process reports where its CPU went, on SIGUSR1 (hems_vibration.nodes.common.CPU_REPORT_ENV)
    env = {**os.environ, "HEMS_VIBRATION_CPU_REPORT": "1"}
    print(f"graph_realtime: ROS_DOMAIN_ID={domain}, DDS on loopback ({os.environ['FASTRTPS_DEFAULT_PROFILES_FILE']}), "
          f"{args.executor} executor, {os.cpu_count()} CPUs, load average "
          f"{os.getloadavg()[0]:.2f} (a shared machine makes every number here noisy)", flush=True)

    nan = float("nan")
    results = {"cpu_fraction": nan, "latency_p50_ms": nan, "latency_p99_ms": nan, "dropped_blocks": -1,
               "replay_realtime_factor": nan, "offline_replay_realtime_factor": nan,
               "graph_vs_offline": nan}
    missing = missing_nodes()
    if missing and not args.composed:
        print(f"graph_realtime: cannot run: node executables not installed yet: {', '.join(missing)}", flush=True)
        print(" ".join(f"{k}={v}" for k, v in results.items()) + " status=nodes_missing")
        return 1

    if args.params_file is None and args.models == "demo":
        args.params_file = default_params_file()  # the demo graph's params (layout ids of the demo cabin)
    from hems_vibration.errors import InputError

    try:
        args.subjects = demo_subjects(args.models)
    except InputError as exc:
        print(f"graph_realtime: cannot run: {exc}", flush=True)
        print(" ".join(f"{k}={_fmt(v)}" for k, v in results.items()) + " status=models_missing")
        return 1
    print(f"graph_realtime: subjects {', '.join(args.subjects)}; params file {args.params_file}", flush=True)
    workdir = Path(tempfile.mkdtemp(prefix="hems_bench_graph_"))
    global WORKDIR
    WORKDIR = workdir
    if args.params_file is None:
        # no params file for these models: a minimal one, so no node or `replay` falls back
        # to config/nodes/demo.yaml (whose layout ids belong to the demo cabin)
        args.params_file = workdir / "params.yaml"
        args.params_file.write_text(f"/**:\n  ros__parameters:\n    models: {args.models}\n    layout_id: ''\n")
    probe = Probe()
    status = "ok"
    try:
        if not args.skip_realtime:
            results.update(run_realtime(args, env, workdir, probe))
        if not args.skip_replay:
            results.update(run_replay(args, env, workdir, probe))
    except RuntimeError as exc:
        print(f"graph_realtime: FAILED: {exc}", flush=True)
        status = "failed"
    finally:
        probe.close()
        if not args.keep:
            shutil.rmtree(workdir, ignore_errors=True)
        else:
            print(f"graph_realtime: work directory kept: {workdir}")
    results["loadavg_1min"] = os.getloadavg()[0]
    print(" ".join(f"{k}={_fmt(v)}" for k, v in results.items()) + f" status={status}")
    return 0 if status == "ok" else 1


def _fmt(v: object) -> str:
    return f"{v:.4g}" if isinstance(v, float) else str(v)


# Node parameters as declared by the graph nodes (hems_vibration/nodes/params.py).

def demo_subjects(models: str = "demo") -> list[str]:
    """Subject ids of the candidate layouts (one subject node each), as `hems-vibration graph` does."""
    from hems_vibration import pipeline as pl

    m = pl.load_models(models)
    out: list[str] = []
    for lay in m.candidates or (pl.GraphConfig().initial_layout(m),):
        out += [s for s in lay.subject_ids if s not in out]
    return out


def default_params_file() -> Path | None:
    p = REPO / "config" / "nodes" / "demo.yaml"
    return p if p.is_file() else None


def write_params(base: Path | None, out: Path, graph: dict[str, object],
                 sections: dict[str, dict[str, object]]) -> Path:
    """``base`` params file with ``graph`` merged into ``/**`` and ``sections`` into the node sections.

    Written to a file rather than given as ``-p``: a ``-p`` override is a wildcard, and
    the node sections of the params file (e.g. ``vehicle: pacing: fast``) take precedence
    over wildcards.
    """
    import yaml

    doc = yaml.safe_load(base.read_text()) if base is not None else {}
    doc = doc or {}
    doc.setdefault("/**", {}).setdefault("ros__parameters", {}).update(graph)
    for node, values in sections.items():
        doc.setdefault(node, {}).setdefault("ros__parameters", {}).update(values)
    out.write_text(yaml.safe_dump(doc, sort_keys=False))
    return out


def graph_commands(graph: dict[str, object], vehicle: dict[str, object], record_dir: Path | None,
                   params_file: Path | None, subjects: list[str], composed: bool) -> list[tuple[str, list[str]]]:
    """(name, argv) of every graph process; ``graph`` parameters go to every node."""
    sections = {"vehicle": vehicle}
    if record_dir is not None:
        sections["layout_advisor"] = {"record_dir": str(record_dir)}
    tag = "rt" if vehicle.get("pacing") == "realtime" else "replay"
    params_file = write_params(params_file, WORKDIR / f"params_{tag}.yaml", graph, sections)
    if composed:
        argv = [str(BIN / "hems-vibration"), "graph", "--models", str(graph["models"]),
                "--pacing", str(vehicle["pacing"]), "--block-s", str(graph["block_s"])]
        if record_dir is not None:
            argv += ["--record-dir", str(record_dir)]
        if params_file is not None:
            argv += ["--config", str(params_file)]
        if graph.get("source") == "model":
            argv += ["--duration", str(graph["duration_s"]), "--source", "model"]
        else:
            argv += ["--bag", str(graph["bag_path"])]
        return [("graph", argv)]
    cmds = [("vehicle", node_argv("vehicle_node", {}, params_file))]
    cmds += [(f"subject_{s}", node_argv("subject_node", {"subject_id": s}, params_file)
              + ["-r", f"__node:=subject_{s}"]) for s in subjects]
    cmds.append(("rater", node_argv("rater_node", {}, params_file)))
    cmds.append(("layout_advisor", node_argv("layout_advisor_node", {}, params_file)))
    return cmds


def _wait(pred, timeout: float, graph: Graph, what: str) -> None:
    deadline = time.monotonic() + timeout
    exited_at = None
    while not pred():
        graph.sample_cpu()
        if graph.failed():
            raise RuntimeError(f"a graph process failed while waiting for {what}:\n{graph.tail()}")
        if exited_at is None and graph.procs and graph.procs[0].popen.poll() is not None:
            exited_at = time.monotonic()  # the vehicle (or the composed graph) has finished
        if exited_at is not None and time.monotonic() - exited_at > 10.0:
            raise RuntimeError(f"the graph ended without {what}:\n{graph.tail()}")
        if time.monotonic() > deadline:
            raise RuntimeError(f"timeout waiting for {what}:\n{graph.tail()}")
        time.sleep(0.1)


#: the floor of a node's CPU: an rclpy process with one node and nothing to do, spinning
IDLE_NODE = ("import rclpy\nfrom rclpy.executors import ExternalShutdownException\nrclpy.init()\n"
             "node = rclpy.create_node('bench_idle')\ntry:\n    rclpy.spin(node)\n"
             "except (KeyboardInterrupt, ExternalShutdownException):\n    pass\nfinally:\n    rclpy.try_shutdown()\n")


def run_realtime(args: argparse.Namespace, env: dict[str, str], workdir: Path, probe: Probe) -> dict:
    graph_p = {"models": args.models, "source": "model", "sample_rate_hz": args.rate, "block_s": args.block_ms / 1000.0,
               "duration_s": 0.0}  # endless: the bench stops the graph after the measurement
    # the vehicle waits for one floor subscriber per subject + this probe + the MCAP logger
    vehicle_p = {"pacing": "realtime", "rate_factor": 1.0, "min_floor_subscribers": len(args.subjects) + 1 + (not args.no_record)}
    graph = Graph(env, workdir)
    idle = Graph(env, workdir)
    probe.reset()
    try:
        idle.start("idle_rclpy", [sys.executable, "-c", IDLE_NODE])
        for name, argv in graph_commands(graph_p, vehicle_p, None if args.no_record else workdir / "log_rt", args.params_file,
                                         args.subjects, args.composed):
            graph.start(name, argv)
        # warm-up: every subject's ratings flowing
        _wait(lambda: len(probe.snapshot().ratings) >= len(args.subjects)
              and all(probe.snapshot().ratings.values()), 90, graph, "ratings of every subject")
        time.sleep(1.0)
        probe.reset()
        graph.mark_start()
        graph.ask_cpu_reports()
        idle.mark_start()
        t0 = time.monotonic()
        print(f"graph_realtime: real time, {len(graph.procs)} processes, measuring {args.duration:g} s",
              flush=True)
        while time.monotonic() - t0 < args.duration:
            if graph.failed():
                raise RuntimeError(f"a graph process failed:\n{graph.tail()}")
            time.sleep(0.2)
        graph.mark_end()
        graph.ask_cpu_reports()
        idle.mark_end()
        wall = time.monotonic() - t0
        d = probe.snapshot()
        reports = graph.cpu_reports(2)
    finally:
        graph.stop()
        idle.stop()
    lat = latency_stats(d, len(args.subjects))
    data_s = d.floor_samples / args.rate
    dropped = d.floor_gap_blocks + lat["unrated_blocks"]
    cpu = graph.cpu_used_s() / wall
    print(f"  CPU {graph.cpu_used_s():.2f} s over {wall:.2f} s wall = {cpu:.3f} cores "
          f"(per process: " + ", ".join(f"{p.name} {((p.cpu_at_end or 0) - p.cpu_at_start) / wall:.3f}"
                                       for p in graph.procs) + ")")
    floor = idle.cpu_used_s() / wall
    print(f"  floor: an idle rclpy process (one node, spinning) {floor:.4f} cores; x {len(graph.procs)} processes "
          f"= {floor * len(graph.procs):.3f} of the {cpu:.3f}")
    out = {}
    if not args.no_floor:
        # the same messages through nodes that do no work, right after, in the same domain: the
        # part of the graph's CPU its shape costs before it computes anything (issue 17, item 1)
        import dds_floor

        fl = dds_floor.run("composed" if args.composed else "processes",
                           argparse.Namespace(rate=args.rate, block_ms=args.block_ms,
                                              duration=min(args.duration, 20.0)), env, workdir)
        print(f"  floor: the graph's messages through nodes that do no work (bench/dds_floor.py) "
              f"{fl['cores']:.3f} cores; the graph {cpu:.3f} = {cpu / fl['cores']:.2f} x the floor, "
              f"{cpu - fl['cores']:.3f} cores above it")
        out = {"floor_cores": fl["cores"], "graph_over_floor": cpu / fl["cores"]}
    split = cpu_split(reports, wall)
    print(f"  data published {data_s:.2f} s in {wall:.2f} s wall (real time ratio {data_s / wall:.3f}); "
          f"floor blocks {len(d.floor)}, lost samples {d.floor_lost_samples}")
    if data_s / wall < 0.95:
        print("  WARNING: real time NOT held (the vehicle published less data than wall time passed)")
    print(f"  latency floor block -> SubjectRating: p50 {lat['latency_p50_ms']:.2f} ms, "
          f"p99 {lat['latency_p99_ms']:.2f} ms, max {lat['latency_max_ms']:.2f} ms over "
          f"{lat['blocks_checked']} blocks x {lat['subjects_seen']} subjects; unrated blocks {lat['unrated_blocks']}")
    return {"cpu_fraction": cpu, "idle_rclpy_cores": floor, "latency_p50_ms": lat["latency_p50_ms"],
            "latency_p99_ms": lat["latency_p99_ms"], "dropped_blocks": dropped,
            "realtime_ratio": data_s / wall, **out, **split}


def cpu_split(reports: dict[str, list[dict[str, float]]], wall: float) -> dict[str, float]:
    """Print where each process's CPU went over the window (two cpu lines each); the totals in cores."""
    keys = ("executor", "callbacks", "other")
    total = dict.fromkeys(keys, 0.0)
    rows = []
    for name, lines in reports.items():
        if len(lines) < 2:
            rows.append(f"{name} (no report)")
            continue
        d = {k: (lines[1][k] - lines[0][k]) / wall for k in keys}
        calls = (lines[1]["calls"] - lines[0]["calls"]) / wall
        for k in keys:
            total[k] += d[k]
        us = 1e6 * d["callbacks"] / calls if calls else float("nan")
        rows.append(f"{name} {d['executor']:.3f}/{d['callbacks']:.3f}/{d['other']:.3f} "
                    f"({calls:.0f} callbacks/s, {us:.0f} us each)")
    print("  where it went, cores as executor/callbacks/other threads (the spinning thread outside and inside "
          "the nodes' callbacks; the middleware's and workers' threads): " + ", ".join(rows))
    print(f"  all processes: executor {total['executor']:.3f}, callbacks {total['callbacks']:.3f}, "
          f"other threads {total['other']:.3f} cores")
    return {"executor_cores": total["executor"], "callback_cores": total["callbacks"],
            "other_thread_cores": total["other"]}


def shipped_bag() -> Path | None:
    """The shipped strut-elongation bag (``bags/*struts*``: an MCAP file or a bag directory)."""
    cands = sorted((REPO / "bags").glob("*struts*")) if (REPO / "bags").is_dir() else []
    return cands[0] if cands else None


def run_replay(args: argparse.Namespace, env: dict[str, str], workdir: Path, probe: Probe) -> dict:
    bag = args.bag or shipped_bag()
    if bag is None:
        print("graph_realtime: no strut bag (bags/ is empty and no --bag): replay part skipped")
        return {}
    graph_p = {"models": args.models, "source": "strut_bag", "bag_path": str(bag.resolve()), "block_s": args.replay_block_s}
    vehicle_p = {"pacing": "fast", "wait_for_recorder": not args.no_record, "exit_on_end": True,
                 "min_floor_subscribers": len(args.subjects) + 1 + (not args.no_record)}
    graph = Graph(env, workdir)
    probe.reset()
    t_start = time.monotonic()
    try:
        for name, argv in graph_commands(graph_p, vehicle_p, None if args.no_record else workdir / "log_replay", args.params_file,
                                         args.subjects, args.composed):
            graph.start(name, argv)
        timing = "probe"
        try:
            _wait(lambda: probe.snapshot().end_of_stream_wall is not None, 300, graph, "end of stream")

            def settled() -> bool:  # final VI in: no new VI for 2 s after the end of stream
                d = probe.snapshot()
                return d.vi_last_wall is not None and time.monotonic() - max(d.vi_last_wall,
                                                                               d.end_of_stream_wall) > 2.0
            _wait(settled, 120, graph, "the final VI")
        except RuntimeError as exc:
            # the probe can miss a sub-second replay (discovery of the new vehicle not finished);
            # then time it from the vehicle's own log: first block published -> end of stream acked
            span = vehicle_log_span(graph.procs[0].log)
            if "ended without" not in str(exc) or graph.procs[0].popen.returncode != 0 or span is None:
                raise
            timing = "vehicle_log"
        d = probe.snapshot()
        # where the replay's time went: CPU of each process from its launch to the final VI
        graph.sample_cpu()
        cpu = {p.name: p.cpu_seen for p in graph.procs}
        run_wall = time.monotonic() - t_start
        # Ctrl-C after the final VI until every process has exited: the MCAP log taken to its end
        # and closed (a logger behind the stream finishes its backlog here, not before the final VI)
        t_stop = time.monotonic()
        graph.stop()
        stop_wall = time.monotonic() - t_stop
    finally:
        graph.stop()
    startup_wall = rated_wall = float("nan")
    if timing == "probe":
        data_s = d.floor_samples / float(probe_rate(d, args.rate))
        graph_wall = d.vi_last_wall - d.floor_first_wall
        total_wall = d.vi_last_wall - t_start
        # launch of the graph's processes -> the first floor block, and the first rating of a block
        # (issue 17 item 2: launch -> first rated block)
        startup_wall = d.floor_first_wall - t_start
        if d.rating_first_wall is not None:
            rated_wall = d.rating_first_wall - t_start
    else:
        from hems_vibration import pipeline as pl

        data_s = pl.bag_duration_s(str(bag), "")
        graph_wall = span[1] - span[0]
        total_wall = time.monotonic() - t_start
        print("  (graph replay timed from the vehicle's log: the probe missed the short stream)")
    t0 = time.monotonic()
    cmd = [str(BIN / "hems-vibration"), "replay", str(bag), "--models", args.models,
           "--block-s", str(args.replay_block_s), "--no-progress"]
    if args.params_file is not None:
        cmd += ["--config", str(args.params_file)]
    rc = subprocess.run(cmd, env=env, cwd=REPO,
                        capture_output=True, text=True)
    offline_wall = time.monotonic() - t0
    rf = data_s / graph_wall
    off_cold = data_s / offline_wall
    off = float("nan")
    if rc.returncode != 0:
        print(f"graph_realtime: hems-vibration replay failed ({rc.returncode}):\n{rc.stderr[-2000:]}")
        off_cold = float("nan")
    else:
        # the same command run twice in one fresh process (no DDS, no probe), the second run
        # timed: its compute, comparable with the graph's first-block -> final-VI time (which
        # excludes the nodes' start-up). A fresh process: timed inside this one it was erratic.
        script = ("import contextlib, io, sys, time\n"
                  "from hems_vibration.cli import main\n"
                  "for i in range(2):\n"
                  "    t = time.monotonic()\n"
                  "    with contextlib.redirect_stdout(io.StringIO()):\n"
                  "        code = main(sys.argv[1:])\n"
                  "    dt = time.monotonic() - t\n"
                  "print(f'WARM {code} {dt}')\n")
        warm = subprocess.run([sys.executable, "-c", script, *cmd[1:]], env=env, cwd=REPO,
                              capture_output=True, text=True)
        m = re.search(r"^WARM (\d+) ([0-9.]+)$", warm.stdout, re.M)
        code, dt = (int(m.group(1)), float(m.group(2))) if m else (1, float("nan"))
        off = data_s / dt if code == 0 else float("nan")
        times = [dt]
        print(f"  hems-vibration replay, warm (2nd run in one process): {times[-1]:.2f} s ({off:.1f}x real time)")
    print(f"  graph replay: {data_s:.1f} s of data, first floor block -> final VI {graph_wall:.2f} s "
          f"({rf:.1f}x real time); incl. start-up {total_wall:.2f} s ({data_s / total_wall:.1f}x); "
          f"{len(d.vi)} VI messages")
    print(f"  hems-vibration replay subprocess (no DDS, incl. start-up): {offline_wall:.2f} s "
          f"({off_cold:.1f}x real time)")
    print(f"  CPU from launch to the final VI: {sum(cpu.values()):.2f} s over {run_wall:.2f} s wall "
          f"(per process: {', '.join(f'{k} {v:.2f}' for k, v in cpu.items())}; a process that ended "
          "early: as last read, within 0.1 s of its end)")
    print(f"  SIGINT after the final VI -> every process exited{'' if args.no_record else ', the MCAP log closed'}: "
          f"{stop_wall:.2f} s")
    print(f"  start-up of the graph ({'composed' if args.composed else 'one process per node'}): launch to the "
          f"first floor block {startup_wall:.2f} s, to the first rated block {rated_wall:.2f} s wall "
          "(target: first rated block <= 3 s)")
    return {"graph_startup_s": startup_wall, "graph_first_rating_s": rated_wall, "replay_realtime_factor": rf, "offline_replay_realtime_factor": off, "graph_vs_offline": rf / off,
            "offline_replay_cold_realtime_factor": off_cold, "graph_replay_with_startup_realtime_factor":
            data_s / total_wall, "replay_data_s": data_s, "graph_stop_s": stop_wall}


def vehicle_log_span(log: Path) -> tuple[float, float] | None:
    """Wall times (s since the epoch) of the vehicle's "streaming" and "end of stream" log lines."""
    text = log.read_text(errors="replace")
    start = re.search(r"\[INFO\] \[([0-9.]+)\] \[vehicle\]: streaming", text)
    end = re.search(r"\[INFO\] \[([0-9.]+)\] \[vehicle\]: end of stream", text)
    return (float(start.group(1)), float(end.group(1))) if start and end else None


def probe_rate(d: ProbeData, default: float) -> float:
    return default

if __name__ == "__main__":
    sys.exit(main())
