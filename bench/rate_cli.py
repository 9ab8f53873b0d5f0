"""End-to-end time of ``hems-vibration rate`` on a long CSV against just parsing the file.

Writes a 30-minute, 3-axis, 2 kHz CSV (``time,x,y,z``; 3.6 M rows, 10.8 M samples,
~140 MB; into a temporary directory), then times

- ``parse``: the fastest reader of the whole file available in this environment
  (``numpy.loadtxt``; ``pyarrow.csv``, ``polars`` or ``pandas`` if installed);
- ``run()``: the ``rate`` command in this process (``cli.main(["rate", FILE, "--json", OUT])``);
- ``CLI``: ``hems-vibration rate FILE --json OUT`` as a child process (interpreter start-up
  and imports included), and, for a like-for-like ratio, the parse in a child process too.

and prints the ratios end-to-end / parse. The target (issue 13): <= 1.5. The
measurements are interleaved and each is the best of ``--repeat`` runs, so a busy
machine distorts the ratio less than the absolute times.

    .venv/bin/python bench/rate_cli.py [--minutes 30] [--repeat 1]
"""

from __future__ import annotations

import argparse
import contextlib
import importlib.util
import io
import os
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

EXE = Path(sys.executable).with_name("hems-vibration")
FS = 2000.0


def write_csv(path: Path, rows: int, chunk: int = 200_000) -> None:
    """A seat recording in m/s^2: three axes of tones and noise, 6 decimals (as loggers export)."""
    rng = np.random.default_rng(1)
    with path.open("w") as fh:
        fh.write("time,x,y,z\n")
        for a in range(0, rows, chunk):
            t = np.arange(a, min(rows, a + chunk)) / FS
            cols = [t] + [0.3 * np.sin(2 * np.pi * f * t) + 0.1 * rng.standard_normal(len(t)) for f in (4.0, 6.3, 17.0)]
            block = np.column_stack(cols)
            fh.write(("%.6f,%.6f,%.6f,%.6f\n" * len(block)) % tuple(block.ravel()))


def parsers() -> dict[str, str]:
    """Name -> Python source that parses the file at ``P`` (one statement each) for what is installed."""
    out = {"numpy.loadtxt": "numpy.loadtxt(P, delimiter=',', skiprows=1)"}
    if importlib.util.find_spec("pyarrow") is not None:
        out["pyarrow.csv"] = "__import__('pyarrow.csv').csv.read_csv(P)"
    if importlib.util.find_spec("polars") is not None:
        out["polars"] = "__import__('polars').read_csv(P)"
    if importlib.util.find_spec("pandas") is not None:
        out["pandas"] = "__import__('pandas').read_csv(P, engine='c')"
    return out


def cpu_s() -> float:
    """CPU time of this process (all threads) and of its waited-for children (the parse workers)."""
    ch = resource.getrusage(resource.RUSAGE_CHILDREN)
    return time.process_time() + ch.ru_utime + ch.ru_stime


def timed(fn) -> float:
    t = time.perf_counter()
    fn()
    return time.perf_counter() - t


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=30.0)
    ap.add_argument("--repeat", type=int, default=1, help="best of this many runs of each measurement")
    args = ap.parse_args()
    rows = int(round(args.minutes * 60 * FS))
    from hems_vibration.cli import main as cli_main

    with tempfile.TemporaryDirectory(prefix="rate_cli_") as tmp:
        d = Path(tmp)
        csv = d / "seat.csv"
        t0 = time.perf_counter()
        write_csv(csv, rows)
        print(f"file: {rows} rows x 3 axes = {3 * rows / 1e6:.1f} M samples at {FS:g} Hz, "
              f"{csv.stat().st_size / 2**20:.0f} MiB (written in {time.perf_counter() - t0:.1f} s)")
        srcs = parsers()
        best: dict[str, float] = {}

        def keep(name: str, s: float) -> None:
            best[name] = min(best.get(name, float("inf")), s)

        for _ in range(max(1, args.repeat)):
            for name, src in srcs.items():
                c = cpu_s()
                keep(f"parse {name}", timed(lambda: eval(src, {"numpy": np, "P": str(csv)})))
                keep(f"parse {name} CPU", cpu_s() - c)
            out = io.StringIO()
            c = cpu_s()
            with contextlib.redirect_stdout(out):
                s = timed(lambda: cli_main(["rate", str(csv), "--json", str(d / "a.json")]))
            keep("rate run() CPU (threads, workers)", cpu_s() - c)
            if "samples at" not in out.getvalue():
                print(f"rate run() failed: {out.getvalue()[-500:]}")
                return 1
            keep("rate run()", s)
            name, src = next(iter(srcs.items()))
            code = f"import numpy; P = {str(csv)!r}; {src}"
            keep(f"parse {name} (child process)", timed(lambda: subprocess.run([sys.executable, "-c", code],
                                                                            check=True)))
            res = []
            keep("rate CLI (child process)", timed(lambda: res.append(subprocess.run(
                [str(EXE), "rate", str(csv), "--json", str(d / "b.json")], capture_output=True, text=True))))
            if res[0].returncode != 0:
                print(f"rate CLI failed: {res[0].stderr[-500:]}")
                return 1
        fastest = min((k for k in best if k.startswith("parse") and "child" not in k and "CPU" not in k),
                      key=best.get)
        child = next(k for k in best if "child" in k and k.startswith("parse"))
        for k, v in best.items():
            print(f"{k:<40} {v:7.2f} s")
        r_in = best["rate run()"] / best[fastest]
        r_cli = best["rate CLI (child process)"] / best[child]
        r_cli_in = best["rate CLI (child process)"] / best[fastest]
        print(f"ratio rate run() / {fastest}: {r_in:.2f}  (target <= 1.5: {'met' if r_in <= 1.5 else 'NOT met'})")
        print(f"ratio rate CLI / parse, both child processes: {r_cli:.2f}  "
              f"(target <= 1.5: {'met' if r_cli <= 1.5 else 'NOT met'})")
        print(f"ratio rate CLI / in-process {fastest}: {r_cli_in:.2f}")
        print(f"CPU ratio rate run() (threads and parse workers) / {fastest}: "
              f"{best['rate run() CPU (threads, workers)'] / best[fastest + ' CPU']:.2f}  (the total work; on a "
              f"busy machine the wall times above are mostly waiting)")
        print(f"(load average at the end: {open('/proc/loadavg').read().split()[0]}; {os.cpu_count()} CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
