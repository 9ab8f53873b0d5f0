"""Peak memory of ``hems-vibration rate`` on a long CSV (default 10 M rows), against the file size.

Writes ``time,z`` rows (1 kHz, a 25 Hz tone plus noise, 6 and 9 decimals) into a
temporary directory, runs ``hems-vibration rate FILE --json OUT`` as a child
process and reads its peak resident set size from ``getrusage(RUSAGE_CHILDREN)``.
The target (issue 16): peak RSS <= max(3 x file size, 500 MB).

``--baseline REV`` also runs the ``rate`` command of git revision REV (its
``hems_vibration/commands/rate.py``, against today's library) for comparison;
before the chunked reader it peaked at ~20x the file size.

    .venv/bin/python bench/rate_memory.py [--rows 10000000] [--baseline HEAD~1]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).with_name("hems-vibration")
MB = 1024 * 1024


def write_csv(path: Path, rows: int, fs: float = 1000.0, chunk: int = 1_000_000) -> None:
    rng = np.random.default_rng(1)
    with path.open("w") as fh:
        fh.write("time,z\n")
        for a in range(0, rows, chunk):
            t = np.arange(a, min(rows, a + chunk)) / fs
            z = 0.5 * np.sin(2 * np.pi * 25.0 * t) + 0.1 * rng.standard_normal(len(t))
            np.savetxt(fh, np.column_stack([t, z]), fmt=("%.6f", "%.9f"), delimiter=",")


def peak_rss_of(cmd: list[str]) -> tuple[int, float, subprocess.CompletedProcess]:
    """Run ``cmd`` in a fresh child process (forked from a small helper) and return its peak RSS (bytes)."""
    # a helper process per measurement: RUSAGE_CHILDREN is the max over all children ever waited for
    probe = ("import resource, subprocess, sys, json, time;"
             "t = time.perf_counter(); r = subprocess.run(sys.argv[1:], capture_output=True, text=True);"
             "print(json.dumps({'rc': r.returncode, 'out': r.stdout[-2000:], 'err': r.stderr[-2000:],"
             "'s': time.perf_counter() - t,"
             "'rss_kb': resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss}))")
    res = subprocess.run([sys.executable, "-c", probe, *cmd], capture_output=True, text=True, check=True)
    d = json.loads(res.stdout)
    return d["rss_kb"] * 1024, d["s"], subprocess.CompletedProcess(cmd, d["rc"], d["out"], d["err"])


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=10_000_000)
    ap.add_argument("--baseline", metavar="REV", help="also measure the rate command of this git revision")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="rate_memory_") as tmp:
        d = Path(tmp)
        csv = d / "long.csv"
        t0 = time.perf_counter()
        write_csv(csv, args.rows)
        size = csv.stat().st_size
        print(f"file: {args.rows} rows, {size / MB:.1f} MiB (written in {time.perf_counter() - t0:.1f} s)")
        limit = max(3 * size, 500 * MB)
        runs = [("current", [str(EXE), "rate", str(csv), "--json", str(d / "out.json")])]
        if args.baseline:
            old = subprocess.run(["git", "-C", str(ROOT), "show", f"{args.baseline}:hems_vibration/commands/rate.py"],
                                 capture_output=True, text=True, check=True).stdout
            (d / "old_rate.py").write_text(old)
            runner = (f"import importlib.util, sys; spec = importlib.util.spec_from_file_location('old_rate', "
                      f"{str(d / 'old_rate.py')!r}); m = importlib.util.module_from_spec(spec); "
                      f"sys.modules['old_rate'] = m; spec.loader.exec_module(m); import argparse; p = argparse.ArgumentParser(); "
                      f"m.add_arguments(p); sys.exit(m.run(p.parse_args(sys.argv[1:])))")
            runs.append((f"baseline {args.baseline}", [sys.executable, "-c", runner, str(csv),
                                                       "--json", str(d / "old.json")]))
        for name, cmd in runs:
            rss, secs, res = peak_rss_of(cmd)
            if res.returncode != 0:
                print(f"{name}: exit {res.returncode}: {res.stderr.strip().splitlines()[-1:]}")
                continue
            verdict = "within" if rss <= limit else "ABOVE"
            print(f"{name}: peak RSS {rss / MB:.0f} MiB = {rss / size:.2f} x the file ({verdict} the limit "
                  f"max(3 x file, 500 MiB) = {limit / MB:.0f} MiB), {secs:.1f} s")
        print(f"(python {sys.version.split()[0]}, numpy {np.__version__}, pid {os.getpid()})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
