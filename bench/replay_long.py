"""``replay`` of a long strut bag at 1 s blocks against just reading the bag (issue 17, item 3).

Writes a synthetic flight of ``--minutes`` (default 10) with ``synth-flight``: the shipped
profile (config/vehicle/synthetic_flight.yaml) with every segment stretched to that total,
1 kHz, 0.1 s blocks, into a temporary directory. Then, in this process and interleaved,
each the best of ``--repeat`` runs:

- ``read``: every SignalBlock of the bag decoded (``bagio.read_blocks``), nothing else: the
  floor of a replay ("at disk speed");
- ``replay``: :func:`hems_vibration.graph_core.replay.replay` with the shipped demo params at
  ``--block-s`` (1 s), warm (models built and cached by a first, untimed run), with the bag
  read in a second process and the advisor in a third (``processes=3``, what the ``replay``
  command does);
- ``replay_2p``: the same with only the bag read aside (``processes=2``);
- ``replay_1p``: the same in one process (``processes=1``): the baseline of the same code.

Prints the data seconds per wall second of each, the ratios replay / read,
replay_1p / replay and replay_2p / replay, and the target (replay >= 200x real time,
start-up apart).

    .venv/bin/python bench/replay_long.py [--minutes 10] [--block-s 1] [--repeat 2]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import yaml

from hems_vibration.threads import limit_blas_threads

limit_blas_threads()  # as hems-vibration does

ROOT = Path(__file__).resolve().parents[1]
EXE = Path(sys.executable).with_name("hems-vibration")


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--block-s", type=float, default=1.0)
    ap.add_argument("--repeat", type=int, default=2)
    args = ap.parse_args()

    from hems_vibration import bagio
    from hems_vibration.graph_core.config import config_from_params_file, default_params_file
    from hems_vibration.graph_core.replay import replay

    with tempfile.TemporaryDirectory(prefix="replay_long_") as tmp:
        d = Path(tmp)
        prof = yaml.safe_load((ROOT / "config/vehicle/synthetic_flight.yaml").read_text())
        total = sum(float(s["duration_s"]) for s in prof["segments"])
        for s in prof["segments"]:
            s["duration_s"] = float(s["duration_s"]) * args.minutes * 60.0 / total
        (d / "profile.yaml").write_text(yaml.safe_dump(prof))
        bag = d / "flight"
        t0 = time.perf_counter()
        subprocess.run([str(EXE), "synth-flight", "-o", str(bag), "--profile", str(d / "profile.yaml")],
                       check=True, capture_output=True, text=True)
        print(f"bag: {args.minutes:g} min synthetic flight, 1 kHz, written in {time.perf_counter() - t0:.1f} s")
        cfg = replace(config_from_params_file(default_params_file()), block_s=args.block_s)
        replay(bag, cfg, progress=False)  # models built (and cached), code paths warm
        best = {"read": float("inf"), "replay": float("inf"), "replay_2p": float("inf"), "replay_1p": float("inf")}
        for _ in range(max(1, args.repeat)):
            t = time.perf_counter()
            n = sum(b.samples for b in bagio.read_blocks(bag, "/hems/strut_elongation"))
            best["read"] = min(best["read"], time.perf_counter() - t)
            for key, n_proc in (("replay", 3), ("replay_2p", 2), ("replay_1p", 1)):
                t = time.perf_counter()
                res = replay(bag, cfg, progress=False, processes=n_proc)
                best[key] = min(best[key], time.perf_counter() - t)
        data_s = n / 1000.0
        for k, v in best.items():
            print(f"{k:<10} {v:7.2f} s  {data_s / v:7.1f}x real time")
        ratio = best["replay"] / best["read"]
        rf = data_s / best["replay"]
        print(f"replay / read: {ratio:.2f}; one process / three: {best['replay_1p'] / best['replay']:.2f}; "
              f"two / three: {best['replay_2p'] / best['replay']:.2f}; "
              f"replay {rf:.0f}x real time at {args.block_s:g} s blocks "
              f"(target >= 200x: {'met' if rf >= 200 else 'NOT met'}); final VI {res.final_vi.vi:.6g}")
        print(f"replay_realtime_factor={rf:.4g} read_realtime_factor={data_s / best['read']:.4g} "
              f"replay_over_read={ratio:.4g} one_over_three_processes={best['replay_1p'] / best['replay']:.4g} "
              f"two_over_three_processes={best['replay_2p'] / best['replay']:.4g} "
              f"data_s={data_s:g}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
