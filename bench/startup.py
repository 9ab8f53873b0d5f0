"""Where the start-up of ``hems-vibration replay`` and of the composed graph goes (CPU seconds, shares).

Replay (no DDS): a child process runs the steps of ``hems-vibration replay``
on the shipped strut bag and stamps its own CPU time (``time.process_time``,
all threads, from process start) at each milestone:

- interpreter: Python itself, up to the first line of the child;
- imports: the replay command's modules (``python -X importtime`` of the
  same imports in another child lists the top offenders, self time);
- model building: ``load_models`` (demo helicopter + cabin + candidate layouts);
- first rated block: everything of the first block, which includes the
  set-up of the vehicle simulator (``simulate.StreamingSimulator``: modal
  form of the coupled model and its discrete hold, timed apart as
  "discretisation") and the strut-to-hub conversion's frequency responses;
- the rest of the run (the 30 s of data), for comparison.

Composed graph: ``hems-vibration graph`` on the same bag (DDS on loopback, its
own ROS_DOMAIN_ID) as a child; its CPU (``wait4`` rusage) and wall time to
exit, against the replay's, and the CPU of the graph's imports alone
(rclpy + nodes) in another child. Times under load are CPU seconds, so the
shares mean something on a busy machine; wall seconds are printed for
reference only.

Usage: python bench/startup.py [--bag PATH] [--no-graph] [--top N] [--blas-threads N]
Last line: key=value pairs.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PY = sys.executable
BAG = ROOT / "bags" / "synthetic_flight_struts.mcap"
CACHE_ENV = "HEMS_VIBRATION_CACHE_DIR"  # disk_cache.CACHE_ENV (not imported: the bench stays light)
REPLAY_IMPORTS = "import hems_vibration.pipeline, hems_vibration.commands.replay"
GRAPH_IMPORTS = ("import hems_vibration.pipeline, hems_vibration.commands.graph, rclpy, "
                 "hems_vibration.nodes.layout_advisor, hems_vibration.nodes.common")

# The child: the steps of commands.replay.run, with CPU stamps between them.
CHILD = r"""
import json, sys, time
cpu = time.process_time
t = {"interpreter": cpu()}
w0 = time.perf_counter()
from hems_vibration.threads import limit_blas_threads
limit_blas_threads()  # what hems-vibration's main() does first
import hems_vibration.pipeline as pl
from hems_vibration.commands import replay as rc
from hems_vibration import simulate
t["imports"] = cpu()
disc = [0.0]
_orig = simulate.StreamingSimulator.__init__
def timed(*a, **k):  # the simulator's set-up: modal form of the coupled model and its discrete hold
    c = cpu()
    try:
        return _orig(*a, **k)
    finally:
        disc[0] += cpu() - c
simulate.StreamingSimulator.__init__ = timed
import argparse
ns = argparse.Namespace(config=None, models=None, layout_id=None, source=None, topic=None, block_s=None,
                        cost_id=None, json=None)
bag = sys.argv[1]
cfg = rc.config_from_args(ns, __import__("pathlib").Path(bag))
from dataclasses import replace
cfg = replace(cfg, bag_path=bag)
models = pl.load_models(cfg.models)
t["models"] = cpu()
pipe = pl.Pipeline(cfg, models)
blocks, state = pl.hub_blocks(cfg, models, pipe.layout)
first = {}
def progress(b):
    if not first:
        first["cpu"] = cpu()
        first["wall"] = time.perf_counter() - w0
res = pipe.run(blocks, progress=progress, converter=state)
t["first_block"] = first["cpu"]
t["end"] = cpu()
print(json.dumps({"t": t, "discretisation": disc[0], "first_wall": first["wall"],
                  "end_wall": time.perf_counter() - w0, "vi": res.final_vi.vi}))
"""


def run_child(code: str, *args: str, env: dict | None = None) -> tuple[str, str, float, float]:
    """Run ``python -c code``; (stdout, stderr, CPU s of the child from rusage, wall s)."""
    w = time.perf_counter()
    p = subprocess.Popen([PY, "-c", code, *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         cwd=ROOT, env=env)
    out, err = p.communicate()
    wall = time.perf_counter() - w
    # communicate() reaped it: the children's rusage is the cumulative one
    return out, err, wall, p.returncode


def children_cpu() -> float:
    import resource
    r = resource.getrusage(resource.RUSAGE_CHILDREN)
    return r.ru_utime + r.ru_stime


def import_offenders(code: str, top: int) -> list[tuple[float, str]]:
    """Top modules by self import time (s) from ``python -X importtime``."""
    p = subprocess.run([PY, "-X", "importtime", "-c", code], capture_output=True, text=True, cwd=ROOT, check=True)
    rows = []
    for line in p.stderr.splitlines():
        m = re.match(r"import time:\s+(\d+) \|\s+(\d+) \|(\s*)(\S+)", line)
        if m:
            rows.append((int(m.group(1)) / 1e6, int(m.group(2)) / 1e6, len(m.group(3)), m.group(4)))
    # group by top-level package: a package of many small modules is one offender
    by_pkg: dict[str, float] = {}
    for self_s, _cum, _ind, name in rows:
        pkg = ".".join(name.split(".")[:2])
        by_pkg[pkg] = by_pkg.get(pkg, 0.0) + self_s
    return sorted(((s, n) for n, s in by_pkg.items()), reverse=True)[:top]


def replay_split(bag: str, env: dict) -> dict:
    """The replay child's CPU stamps, plus its whole CPU from rusage."""
    c0 = children_cpu()
    out, err, _wall, rc = run_child(CHILD, bag, env=env)
    if rc:
        sys.exit(f"replay child failed ({rc}):\n{err}")
    d = json.loads(out.strip().splitlines()[-1])
    d["cpu_total"] = children_cpu() - c0
    return d


def report(bag_name: str, label: str, d: dict) -> dict:
    t = d["t"]
    steps = {"interpreter": t["interpreter"], "imports": t["imports"] - t["interpreter"],
             "model building": t["models"] - t["imports"],
             "first block: discretisation": d["discretisation"],
             "first block: the rest": t["first_block"] - t["models"] - d["discretisation"]}
    to_first = t["first_block"]
    print(f"replay of {bag_name}, {label}: CPU s from launch to the first rated block {to_first:.2f} "
          f"(wall {d['first_wall']:.2f}); whole run CPU {t['end']:.2f} (wall {d['end_wall']:.2f}), "
          f"process incl. exit {d['cpu_total']:.2f}")
    for k, v in steps.items():
        print(f"  {k:<30} {v:7.3f} s CPU  {100 * v / to_first:5.1f} %")
    print(f"  {'(rest of the run)':<30} {t['end'] - t['first_block']:7.3f} s CPU")
    tag = "warm" if "warm" in label else "off"
    return {f"replay_first_block_cpu_s_{tag}": round(to_first, 3),
            **{f"share_{k.replace(' ', '_').replace(':', '')}_{tag}": round(v / to_first, 3)
               for k, v in steps.items()}}


def ros_env() -> dict:
    """The environment of tools/ros_env.sh (DDS on loopback) with a random domain of our own."""
    out = subprocess.run(["bash", "-c", "source tools/ros_env.sh >/dev/null && env -0"], capture_output=True,
                         cwd=ROOT, check=True).stdout
    env = dict(kv.split("=", 1) for kv in out.decode().split("\0") if "=" in kv)
    env["ROS_DOMAIN_ID"] = str(random.randint(100, 200))
    return env


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--bag", type=Path, default=BAG)
    ap.add_argument("--no-graph", action="store_true", help="replay only")
    ap.add_argument("--top", type=int, default=8)
    ap.add_argument("--blas-threads", type=int, default=None,
                    help="OPENBLAS/OMP threads of the children (default: what the project's entry points set, "
                         "one, unless the environment says otherwise: hems_vibration.threads)")
    args = ap.parse_args()
    if args.blas_threads is not None:
        for v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):  # threads.BLAS_THREAD_VARS
            os.environ[v] = str(args.blas_threads)
    bag = str(args.bag.resolve())

    with tempfile.TemporaryDirectory() as cache:
        off = replay_split(bag, {**os.environ, CACHE_ENV: "off"})
        # fill the model cache in a child of its own, then the run that reads it
        _o, e, _w, rc = run_child("from hems_vibration.threads import limit_blas_threads; limit_blas_threads(); "
                                  "from hems_vibration.graph_core.models import cached_demo_helicopter as c; c()",
                                  env={**os.environ, CACHE_ENV: cache})
        if rc:
            sys.exit(f"cache child failed:\n{e}")
        warm = replay_split(bag, {**os.environ, CACHE_ENV: cache})
    if off["vi"] != warm["vi"]:
        sys.exit(f"final VI differs with the model cache: {off['vi']!r} vs {warm['vi']!r}")
    kv = {}
    for label, d in (("model cache off", off), ("model cache warm", warm)):
        kv.update(report(args.bag.name, label, d))
    print(f"launch to first rated block, cache warm / off: {warm['t']['first_block'] / off['t']['first_block']:.2f} (CPU)")
    cpu_total = warm["cpu_total"]
    print(f"top imports (self time, grouped by package) of: {REPLAY_IMPORTS}")
    for s, name in import_offenders(REPLAY_IMPORTS, args.top):
        print(f"  {name:<40} {s:6.3f} s")
    if not args.no_graph:
        env = ros_env()
        imp0 = children_cpu()
        _o, e, _w, rc = run_child(GRAPH_IMPORTS, env=env)
        if rc:
            sys.exit(f"graph import child failed:\n{e}")
        g_imp = children_cpu() - imp0
        with tempfile.TemporaryDirectory() as tmp:
            g0 = children_cpu()
            w = time.perf_counter()
            p = subprocess.run([PY, "-m", "hems_vibration.cli", "graph", "--json", str(Path(tmp) / "g.json")],
                               capture_output=True, text=True, cwd=ROOT, env=env, timeout=600)
            g_wall = time.perf_counter() - w
            g_cpu = children_cpu() - g0
            if p.returncode:
                sys.exit(f"graph failed ({p.returncode}):\n{p.stderr[-2000:]}")
        print(f"composed graph (hems-vibration graph, shipped demo config = the same bag): CPU {g_cpu:.2f} s, "
              f"wall {g_wall:.2f} s to exit; its imports alone (rclpy + nodes) CPU {g_imp:.2f} s "
              f"= {100 * g_imp / g_cpu:.0f} %; graph / replay CPU {g_cpu / cpu_total:.2f}x")
        kv.update(graph_cpu_s=round(g_cpu, 3), graph_import_cpu_s=round(g_imp, 3),
                  graph_over_replay_cpu=round(g_cpu / cpu_total, 3))
    print(" ".join(f"{k}={v}" for k, v in kv.items()))


if __name__ == "__main__":
    main()
