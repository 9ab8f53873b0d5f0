"""Memory soak of the node graph: a long fast-paced run, every node process's RSS sampled.

The demo graph (vehicle, one subject node per subject, rater, layout_advisor;
one OS process each, or ``--composed`` for ``hems-vibration graph``) runs the
``model`` source for ``--hours`` of data (2 h; ``--hours 0.1`` for a quick
check) with fast pacing (flow-controlled, as fast as the graph consumes),
``--block-s`` blocks (1 s). Every ``--sample-s`` seconds (5) the bench reads
``VmRSS`` from ``/proc/<pid>/status`` of each process. It prints, per node,
the RSS at the end of the first minute of the run, at the end and the growth
in between; the target of the project is a flat RSS, growth <= 5 MB.
The vehicle exits at the end of its data; the others are then stopped (SIGINT).

Every process runs in the environment of ``tools/ros_env.sh`` (DDS on
127.0.0.1) in a ROS domain of its own (same lock files as the test suite and
bench/graph_realtime.py, whose process handling this reuses).

Usage: python bench/memory_soak.py [--hours H] [--block-s S] [--sample-s S] [--composed] [--csv F]
Last line: key=value pairs (max_growth_mb, worst_node, ...).
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
import graph_realtime as gr  # noqa: E402  (the bench's process handling: Graph, commands, domains)

FIRST_MINUTE_S = 60.0
TARGET_MB = 5.0


def rss_mb(pid: int) -> float | None:
    """Resident set size of ``pid`` in MB (None once it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except (FileNotFoundError, ProcessLookupError):
        return None
    return None


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=2.0, help="hours of data (2)")
    ap.add_argument("--block-s", type=float, default=1.0, help="block length, s of data (1)")
    ap.add_argument("--sample-s", type=float, default=5.0, help="RSS sampling period, s (5)")
    ap.add_argument("--composed", action="store_true", help="run `hems-vibration graph` (one process)")
    ap.add_argument("--models", default="demo")
    ap.add_argument("--csv", type=Path, default=None, help="write every sample (wall s, node, RSS MB) here")
    ap.add_argument("--timeout-s", type=float, default=4 * 3600.0, help="give up after this wall time")
    args = ap.parse_args()

    domain, _lock = gr.claim_domain()
    env = gr.loopback_env(domain, "memory_soak")
    data_s = args.hours * 3600.0
    params_file = gr.default_params_file() if args.models == "demo" else None
    subjects = gr.demo_subjects(args.models)
    workdir = Path(tempfile.mkdtemp(prefix="hems_bench_soak_"))
    gr.WORKDIR = workdir
    graph_p = {"models": args.models, "source": "model", "block_s": args.block_s, "duration_s": data_s}
    vehicle_p = {"pacing": "fast", "exit_on_end": True, "wait_for_recorder": False,
                 "min_floor_subscribers": len(subjects)}
    print(f"memory_soak: {data_s:g} s of data, {args.block_s:g} s blocks, fast pacing, "
          f"{'composed' if args.composed else 'one process per node'}; ROS_DOMAIN_ID={domain}; "
          f"load average {os.getloadavg()[0]:.1f}", flush=True)
    graph = gr.Graph(env, workdir)
    samples: list[tuple[float, str, float]] = []
    status = "ok"
    t0 = time.monotonic()
    try:
        for name, argv in gr.graph_commands(graph_p, vehicle_p, None, params_file, subjects, args.composed):
            graph.start(name, argv)
        vehicle = graph.procs[0]  # the vehicle, or the composed graph
        while vehicle.popen.poll() is None:
            if graph.failed():
                raise RuntimeError(f"a graph process failed:\n{graph.tail()}")
            t = time.monotonic() - t0
            if t > args.timeout_s:
                raise RuntimeError(f"not finished after {args.timeout_s:g} s:\n{graph.tail()}")
            for p in graph.procs:
                r = rss_mb(p.popen.pid)
                if r is not None:
                    samples.append((t, p.name, r))
            time.sleep(args.sample_s)
        if vehicle.popen.returncode != 0:
            raise RuntimeError(f"{vehicle.name} exited with {vehicle.popen.returncode}:\n{graph.tail()}")
        time.sleep(2.0)  # the last blocks through the rater and the advisor
        t_end = time.monotonic() - t0
        for p in graph.procs[1:]:
            r = rss_mb(p.popen.pid)
            if r is not None:
                samples.append((t_end, p.name, r))
    except RuntimeError as exc:
        print(f"memory_soak: FAILED: {exc}", flush=True)
        status = "failed"
    finally:
        graph.stop()
        shutil.rmtree(workdir, ignore_errors=True)
    wall = time.monotonic() - t0
    if args.csv is not None:
        args.csv.write_text("wall_s,node,rss_mb\n" + "".join(f"{t:.1f},{n},{r:.2f}\n" for t, n, r in samples))

    print(f"{'node':<22} {'RSS @1 min MB':>13} {'RSS end MB':>11} {'max MB':>8} {'growth MB':>10}")
    worst, worst_name = -float("inf"), ""
    for p in graph.procs:
        s = [(t, r) for t, n, r in samples if n == p.name]
        if not s:
            continue
        after = [r for t, r in s if t >= FIRST_MINUTE_S]
        base = after[0] if after else s[-1][1]
        growth = s[-1][1] - base
        if growth > worst:
            worst, worst_name = growth, p.name
        print(f"{p.name:<22} {base:13.1f} {s[-1][1]:11.1f} {max(r for _t, r in s):8.1f} {growth:10.2f}"
              + ("" if after else "  (run shorter than a minute)"))
    print(f"wall {wall:.0f} s for {data_s:g} s of data ({data_s / wall:.1f}x real time incl. start-up); "
          f"target growth <= {TARGET_MB:g} MB after the first minute")
    print(f"max_growth_mb={worst:.2f} worst_node={worst_name} data_s={data_s:g} wall_s={wall:.0f} "
          f"samples={len(samples)} status={status}")
    return 0 if status == "ok" else 1


if __name__ == "__main__":
    sys.exit(main())
