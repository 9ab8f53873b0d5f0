"""StreamingRater: block-boundary invariance, agreement with the whole-record functions, NaN, gaps, rates."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from scipy import signal

from hems_vibration import iso2631 as iso
from hems_vibration.errors import InputError
from hems_vibration.rating_stream import LEAD_IN_S, ChannelRating, StreamingRater, rate_record
from hems_vibration.weighting import digital_sos, min_sample_rate

NUMERIC = ("exposure_s", "aw", "running_rms", "running_rms_exp", "mtvv", "mtvv_exp", "vdv", "peak",
           "crest_factor", "msdv", "a8", "gap_s", "startup_s")
CHANNELS = ("1L.z", "3L.z", "3L.x", "eq.z")
WEIGHTINGS = ("Wk", "Wk", "Wd", "band")
K = (1.0, 1.0, 1.4, 1.0)


def make_rater(fs: float = 400.0, **kw) -> StreamingRater:
    return StreamingRater(CHANNELS, fs, WEIGHTINGS, K, msdv=True, **kw)


def weighted(x: np.ndarray, fs: float, weighting: str, lead_in_s: float = LEAD_IN_S) -> np.ndarray:
    """Reference weighting of a whole 1-D record with scipy: the filter starts in the steady state
    of the mean of the first ``lead_in_s`` seconds (the rater's documented start)."""
    sos = digital_sos(weighting, fs)
    x0 = np.mean(x[:max(1, round(lead_in_s * fs))])
    return signal.sosfilt(sos, x, zi=signal.sosfilt_zi(sos) * x0)[0]


def signals(n: int, fs: float, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    x = 0.3 * rng.standard_normal((n, len(CHANNELS)))
    x[:, 0] += 9.80665 + 0.8 * np.sin(2 * np.pi * 25 * t)  # 1 g offset and Nb/rev
    x[:, 3] *= 1 + 2 * (t > t[-1] / 2)  # louder second half
    return x


def feed(rater: StreamingRater, x: np.ndarray, sizes: list[int]) -> None:
    i = 0
    for s in sizes:
        rater.update(x[i:i + s])
        i += s
    assert i == len(x)


def random_sizes(n: int, rng: np.random.Generator) -> list[int]:
    sizes, total = [], 0
    while total < n:
        s = int(rng.choice([1, 1, 2, 7, rng.integers(1, 3000)]))
        s = min(s, n - total)
        sizes.append(s)
        total += s
    return sizes


def assert_same(a: tuple[ChannelRating, ...], b: tuple[ChannelRating, ...], rtol: float = 1e-12) -> None:
    for ra, rb in zip(a, b, strict=True):
        for name in NUMERIC:
            va, vb = getattr(ra, name), getattr(rb, name)
            if va is None or vb is None:
                assert va is vb, (ra.channel, name)
            else:
                assert va == pytest.approx(vb, rel=rtol, abs=0.0), (ra.channel, name, va, vb)
        assert (ra.comfort, ra.flags, ra.gaps, ra.settled) == (rb.comfort, rb.flags, rb.gaps, rb.settled)


def test_block_boundaries_do_not_matter():
    fs = 400.0
    x = signals(60_000, fs)  # 150 s: crosses epoch restarts of the running sums (64 windows)
    whole = make_rater(fs)
    whole.update(x)
    rng = np.random.default_rng(1)
    for trial in range(2):
        chunked = make_rater(fs)
        feed(chunked, x, random_sizes(len(x), rng))
        assert_same(whole.results(), chunked.results())
    ones = make_rater(fs)
    feed(ones, x[:3000], [1] * 3000)
    first = make_rater(fs)
    first.update(x[:3000])
    assert_same(first.results(), ones.results())


def test_aw_accessor_equals_the_rating_at_every_stage():
    # aw(channel) is the rater bank's per-second a_w: the same float as result(channel).aw before any
    # sample, during the lead-in (provisional), after the start, across a gap and epoch restarts
    fs = 400.0
    x = signals(30_000, fs, seed=3)
    r = make_rater(fs)
    stages = [0, 5, 60, 400, 4000, 30_000]
    for a, b in zip(stages, stages[1:]):
        for ch in CHANNELS:
            assert r.aw(ch) == r.result(ch).aw, (a, ch)
        r.update(x[a:b])
        if a == 400:
            r.gap(123)
    for ch in CHANNELS:
        assert r.aw(ch) == r.result(ch).aw > 0
    with pytest.raises(InputError, match="unknown channel 'nope'"):
        r.aw("nope")


@pytest.mark.parametrize("settle_s", [0.0, 0.5])
def test_update_probed_gives_the_values_of_result_at_each_sample_bit_for_bit(settle_s):
    # the rater bank's plot points: one update with probes instead of an update cut at every
    # instant; short tau so that the blocks cross many epoch restarts (window 20, epoch 1280)
    fs = 400.0
    x = signals(12_000, fs, seed=8)
    probed = StreamingRater(CHANNELS, fs, WEIGHTINGS, K, tau_s=0.05, settle_s=settle_s)
    cut = StreamingRater(CHANNELS, fs, WEIGHTINGS, K, tau_s=0.05, settle_s=settle_s)
    with pytest.raises(RuntimeError, match="lead-in and settling"):
        probed.update_probed(x[:10], "3L.x", np.array([0]))
    n0 = 1000  # past the lead-in and the settling
    probed.update(x[:n0])
    cut.update(x[:n0])
    assert probed.rates_every_sample
    rng = np.random.default_rng(9)
    pos = n0
    while pos < len(x):
        m = int(rng.integers(1, 3000))
        blk = x[pos:pos + m]
        at = np.sort(rng.choice(len(blk), size=min(len(blk), int(rng.integers(0, 6))), replace=False))
        run, aw = probed.update_probed(blk, "3L.x", at)
        want_run, want_aw, done = [], [], 0
        for o in at:
            cut.update(blk[done:o + 1])
            done = o + 1
            r = cut.result("3L.x")
            want_run.append(r.running_rms_exp)
            want_aw.append(r.aw)
        cut.update(blk[done:])
        assert run.tolist() == want_run and aw.tolist() == want_aw, pos
        pos += m
    for p, c in zip(probed.results(), cut.results()):  # and the rest of the state alike
        assert p.aw == c.aw and p.running_rms == c.running_rms and p.mtvv == c.mtvv and p.exposure_s == c.exposure_s
        assert p.vdv == pytest.approx(c.vdv, rel=1e-14)  # a sum of the block's fourth powers: rounding
    with pytest.raises(ValueError, match="outside the block of 5 samples"):
        probed.update_probed(x[:5], "3L.x", np.array([5]))


def test_block_invariance_with_short_tau_many_epochs():
    fs = 400.0
    x = signals(20_000, fs, seed=4)
    a = StreamingRater(CHANNELS, fs, WEIGHTINGS, K, tau_s=0.05)  # window 20, epoch 1280 samples
    a.update(x)
    b = StreamingRater(CHANNELS, fs, WEIGHTINGS, K, tau_s=0.05)
    feed(b, x, random_sizes(len(x), np.random.default_rng(7)))
    assert_same(a.results(), b.results())
    # epoch restarts keep the linear running rms equal to the direct whole-record computation
    y = np.column_stack([weighted(x[:, j], fs, w) * k for j, (w, k) in enumerate(zip(WEIGHTINGS, K))])
    rr = iso.running_rms(y, fs, tau_s=0.05)
    for j, r in enumerate(a.results()):
        assert r.running_rms == pytest.approx(rr[-1, j], rel=1e-10)
        assert r.mtvv == pytest.approx(rr[:, j].max(), rel=1e-10)


def test_streaming_equals_whole_record_functions():
    fs = 500.0
    x = signals(30_000, fs, seed=2)
    r = make_rater(fs)
    r.update(x)
    for j, res in enumerate(r.results()):
        y = weighted(x[:, j], fs, WEIGHTINGS[j]) * K[j]
        wf = weighted(x[:, j], fs, "Wf")
        assert res.channel == CHANNELS[j] and res.weighting == WEIGHTINGS[j] and res.k == K[j]
        assert res.aw == pytest.approx(iso.rms(y), rel=1e-12)
        assert res.vdv == pytest.approx(iso.vdv(y, fs), rel=1e-12)
        assert res.crest_factor == pytest.approx(iso.crest_factor(y), rel=1e-12)
        assert res.mtvv == pytest.approx(iso.mtvv(y, fs), rel=1e-12)
        assert res.mtvv_exp == pytest.approx(iso.mtvv(y, fs, method="exponential"), rel=1e-12)
        assert res.running_rms == pytest.approx(iso.running_rms(y, fs)[-1], rel=1e-12)
        assert res.running_rms_exp == pytest.approx(iso.running_rms(y, fs, method="exponential")[-1], rel=1e-12)
        assert res.msdv == pytest.approx(iso.msdv(wf, fs), rel=1e-12)
        assert res.a8 == pytest.approx(iso.a8(iso.rms(y), len(x) / fs), rel=1e-12)
        assert res.comfort == iso.comfort_labels(res.aw)
        assert res.flags == iso.validity_flags(res.aw, res.crest_factor, res.mtvv, res.vdv, res.exposure_s)


def test_steady_start_removes_the_1g_offset():
    fs = 1000.0
    t = np.arange(10_000) / fs
    ac = 0.5 * np.sin(2 * np.pi * 25 * t)
    (with_g,) = rate_record(ac + 9.80665, fs, ["z"], "Wk")
    (without,) = rate_record(ac, fs, ["z"], "Wk")
    assert with_g.aw == pytest.approx(without.aw, rel=1e-9)
    assert with_g.mtvv == pytest.approx(without.mtvv, rel=1e-9)
    (from_rest,) = rate_record(ac + 9.80665, fs, ["z"], "Wk", initial="zero")
    assert from_rest.mtvv > 2 * without.mtvv  # what the steady start avoids


def test_nan_block_rejected_and_state_unchanged():
    fs = 400.0
    x = signals(4000, fs)
    r = make_rater(fs)
    r.update(x[:1000])
    before = r.results()
    bad = x[1000:1500].copy()
    bad[123, 2] = np.nan
    with pytest.raises(InputError, match=r"channel '3L\.x' sample 123 of the block \(stream sample 1123\)"):
        r.update(bad)
    bad[123, 2] = 0.0
    bad[7, 0] = -np.inf
    with pytest.raises(InputError, match=r"channel '1L\.z' sample 7 .* -inf"):
        r.update(bad)
    assert r.results() == before
    assert r.received_samples == 1000
    r.update(x[1000:])
    clean = make_rater(fs)
    clean.update(x[:1000])
    clean.update(x[1000:])
    assert r.results() == clean.results()  # bit for bit: the rejected blocks left no trace


def test_first_block_nan_leaves_filters_uninitialised():
    fs = 400.0
    x = signals(2000, fs)
    r = make_rater(fs)
    bad = x.copy()
    bad[0, 1] = np.nan
    with pytest.raises(InputError):
        r.update(bad)
    r.update(x)
    clean = make_rater(fs)
    clean.update(x)
    assert r.results() == clean.results()


def test_declared_gap_reduces_exposure_by_its_length():
    fs = 400.0
    x = signals(8000, fs)
    full = make_rater(fs)
    full.update(x)
    lost = 1234
    r = make_rater(fs)
    r.update(x[:3000])
    r.gap(lost)
    r.update(x[3000 + lost:])
    res = r.result("3L.z")
    assert full.result("3L.z").exposure_s - res.exposure_s == pytest.approx(lost / fs, rel=1e-15)
    assert res.exposure_s == (len(x) - lost) / fs
    assert res.gaps == (r.gaps[0],) and r.gaps[0].at_sample == 3000 and r.gaps[0].n_samples == lost
    assert res.gap_s == lost / fs
    assert res.a8 == pytest.approx(iso.a8(res.aw, res.exposure_s), rel=1e-14)
    # nothing was filled: the result is that of the received samples joined end to end
    joined = make_rater(fs)
    joined.update(np.vstack([x[:3000], x[3000 + lost:]]))
    assert_same((dataclasses.replace(res, gaps=(), gap_s=0.0),), (joined.result("3L.z"),))
    with pytest.raises(InputError):
        r.gap(-1)
    with pytest.raises(InputError):
        r.gap(2.5)


def test_settle_excluded_from_metrics_and_exposure():
    fs = 400.0
    x = signals(4000, fs)
    r = make_rater(fs, settle_s=2.5)
    feed(r, x, [300, 700, 3000])
    assert r.exposure_s == pytest.approx((4000 - 1000) / fs)
    y = weighted(x[:, 1], fs, "Wk")[1000:]
    assert r.result("3L.z").aw == pytest.approx(iso.rms(y), rel=1e-12)


def test_refuses_low_sample_rate_naming_minimum():
    fmin = math.ceil(min_sample_rate("Wk"))
    with pytest.raises(InputError, match=f"too low for weighting Wk.*minimum sample rate {fmin} Hz"):
        StreamingRater(["z"], 200.0, "Wk")
    StreamingRater(["z"], float(fmin), "Wk")  # the minimum itself is accepted
    with pytest.raises(InputError, match="Wd"):
        StreamingRater(["x", "z"], 250.0, ["Wd", "Wj"])


def test_results_are_frozen_and_start_empty():
    r = make_rater()
    res = r.result("eq.z")
    assert res.exposure_s == 0.0 and res.aw == 0.0 and res.comfort == () and math.isnan(res.crest_factor)
    with pytest.raises(dataclasses.FrozenInstanceError):
        res.aw = 1.0  # type: ignore[misc]
    r.update(np.zeros((0, 4)))
    assert r.received_samples == 0


def test_bad_arguments():
    with pytest.raises(InputError, match="shape"):
        make_rater().update(np.zeros((10, 3)))
    with pytest.raises(InputError, match="unique"):
        StreamingRater(["a", "a"], 1000.0)
    with pytest.raises(InputError, match="one weighting and one k"):
        StreamingRater(["a", "b"], 1000.0, ["Wk"])
    with pytest.raises(InputError, match="positive"):
        StreamingRater(["a"], 1000.0, "Wk", -1.0)
    with pytest.raises(InputError, match="unknown weighting"):
        StreamingRater(["a"], 1000.0, "W?")
    with pytest.raises(InputError, match="unknown channel"):
        make_rater().result("nope")
