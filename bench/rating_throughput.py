"""Throughput of the streaming ISO 2631-1 rater (Wk + every running metric).

12 channels x 10 min at 1 kHz, fed once in 1 s blocks and once in 50 ms blocks,
against a baseline in the same run: scipy.signal.sosfilt of the same Wk
sections on the whole record plus a plain numpy rms (the least work that
still weights and rates). The baseline is timed in both memory layouts,
[samples x channels] along axis 0 (what the rater receives) and channel-major
along the last axis (sosfilt's fast path), and the faster one is the
reference. Targets: within 2.5x of the baseline with 1 s blocks; >= 5e6
channel-samples/s with 50 ms blocks. Times are CPU seconds of this process
(time.process_time, best of --repeat), so other load on the machine changes
them little; the ratio to the baseline is the figure to compare across machines.

Usage: python bench/rating_throughput.py [--minutes M] [--channels C] [--repeat R]
Last line: key=value pairs.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy import signal

from hems_vibration.rating_stream import LEAD_IN_S, StreamingRater
from hems_vibration.weighting import digital_sos


def best_of(repeat: int, fn) -> float:
    times = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        times.append(time.process_time() - t0)
    return min(times)


def stream(x: np.ndarray, fs: float, block: int) -> StreamingRater:
    rater = StreamingRater([f"ch{i}" for i in range(x.shape[1])], fs, "Wk")
    for i in range(0, len(x), block):
        rater.update(x[i:i + block])
    return rater


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--minutes", type=float, default=10.0)
    ap.add_argument("--channels", type=int, default=12)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    fs = 1000.0
    n = int(args.minutes * 60 * fs)
    x = np.random.default_rng(0).standard_normal((n, args.channels))
    xt = np.ascontiguousarray(x.T)
    cs = n * args.channels
    sos = digital_sos("Wk", fs)

    def baseline_rows() -> None:
        y = signal.sosfilt(sos, x, axis=0)
        np.sqrt(np.mean(y * y, axis=0))

    def baseline_channel_major() -> None:
        y = signal.sosfilt(sos, xt, axis=-1)
        np.sqrt(np.mean(y * y, axis=-1))

    t_rows = best_of(args.repeat, baseline_rows)
    t_cm = best_of(args.repeat, baseline_channel_major)
    t_base = min(t_rows, t_cm)
    t_1s = best_of(args.repeat, lambda: stream(x, fs, int(fs)))
    t_50 = best_of(args.repeat, lambda: stream(x, fs, int(0.05 * fs)))

    # the rater's a_w is the baseline's rms (same filter, same samples)
    aw = np.array([r.aw for r in stream(x, fs, int(fs)).results()])
    x0 = x[:round(LEAD_IN_S * fs)].mean(axis=0)  # the rater starts its filters from the lead-in mean
    y, _ = signal.sosfilt(sos, x, axis=0, zi=signal.sosfilt_zi(sos)[:, :, None] * x0[None, None, :])
    assert np.allclose(aw, np.sqrt(np.mean(y * y, axis=0)), rtol=1e-12)

    print("CPU seconds of this process, best of", args.repeat)
    print(f"record: {args.channels} channels x {args.minutes:g} min at {fs:g} Hz = {cs:.3g} channel-samples")
    print(f"baseline sosfilt+rms [samples x channels] axis 0: {cs / t_rows:.3g} ch-samples/s ({t_rows:.3f} s)")
    print(f"baseline sosfilt+rms channel-major axis -1:       {cs / t_cm:.3g} ch-samples/s ({t_cm:.3f} s)")
    print(f"StreamingRater, 1 s blocks:   {cs / t_1s:.3g} ch-samples/s ({t_1s:.3f} s), "
          f"{t_1s / t_base:.2f}x the faster baseline (target <= 2.5x)")
    print(f"StreamingRater, 50 ms blocks: {cs / t_50:.3g} ch-samples/s ({t_50:.3f} s), {t_50 / t_base:.2f}x the baseline "
          f"(target >= 5e6)")
    print(f"channel_samples_per_s={cs / t_1s:.4g} channel_samples_per_s_50ms={cs / t_50:.4g} "
          f"slowdown_vs_baseline={t_1s / t_base:.3f} baseline_channel_samples_per_s={cs / t_base:.4g} "
          f"slowdown_vs_rows_baseline={t_1s / t_rows:.3f}")


if __name__ == "__main__":
    main()
