"""The start of a rating stream: a stationary record rated from its first sample equals the settled rating.

The reference is the same samples rated by a rater that has already run 60 s of the same
stationary process through its filters (``settle_s=60`` on a record 60 s longer), so both
rate exactly the same samples and differ only in how the filters started.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import signal

from hems_vibration import iso2631 as iso
from hems_vibration.errors import InputError
from hems_vibration.rating_stream import LEAD_IN_S, StreamingRater, rate_record
from hems_vibration.weighting import digital_sos
from test_rating_stream import assert_same  # one definition of "the same rating"

FS = 1000.0
G = 9.80665
OFFSETS = (0.0, 0.03 * G, G)  # per axis: none, the 0.03 g of a tilted sensor, the 1 g of a vertical one
SIGMA = 0.1  # m/s^2 white sensor/airframe noise
METRICS = ("aw", "mtvv", "crest_factor", "vdv", "msdv")


def stationary(seconds: float, lead_s: float = 60.0, seed: int = 0) -> tuple[np.ndarray, int]:
    """``lead_s`` + ``seconds`` of offset plus white noise on 3 axes; index of the record's first sample.

    The record's first sample carries a 3-sigma noise value on every axis: what made
    the old first-sample start (filters in the steady state of sample 0) see a false step.
    """
    rng = np.random.default_rng(seed)
    p = int(lead_s * FS)
    x = SIGMA * rng.standard_normal((p + int(seconds * FS), 3)) + np.array(OFFSETS)
    x[p] = np.array(OFFSETS) + 3 * SIGMA
    return x, p


@pytest.mark.parametrize("weighting", ["Wk", "Wd"])
def test_stationary_record_from_first_sample_equals_settled(weighting):
    x, p = stationary(300.0)
    names = ["x", "y", "z"]
    settled = rate_record(x, FS, names, weighting, msdv=True, settle_s=p / FS)
    fresh = rate_record(x[p:], FS, names, weighting, msdv=True)  # no settle_s
    for r, ref in zip(fresh, settled, strict=True):
        assert r.exposure_s == ref.exposure_s == 300.0
        assert r.settled and r.startup_s == LEAD_IN_S
        for m in METRICS:
            # a_w, MTVV, CF, VDV agree to ~0.01 %. MSDV keeps ~0.5 % (0.7 % rms over seeds on
            # 5 min of white noise): the reference's Wf (0.1-0.6 Hz, seconds of memory) still
            # rings with the 60 s before the record, which no start can know.
            assert getattr(r, m) == pytest.approx(getattr(ref, m), rel=0.02), (r.channel, m)
        assert r.flags == ref.flags  # the start raises no flag of its own
    if weighting == "Wk":  # broadband: the settled rating itself is valid by the basic method
        assert all(r.flags.basic_method_valid for r in settled)
    # the old start (steady state of the first sample alone) fails this very comparison
    first = rate_record(x[p:], FS, names, weighting, msdv=True, lead_in_s=0.0)
    for r, ref in zip(first, settled):
        assert r.crest_factor > 2 * ref.crest_factor and r.mtvv > 1.5 * ref.mtvv and r.msdv > 2 * ref.msdv
        assert r.flags.crest_factor_above_9 and r.flags.mtvv_ratio_above_1_5


def test_step_in_mid_record_is_caught():
    x, p = stationary(300.0, lead_s=0.0)
    step = 1.0  # m/s^2, on y at 150 s: a real event, not a start-up artefact
    x[150_000:, 1] += step
    (rx, ry, rz) = rate_record(x, FS, ["x", "y", "z"], "Wk", msdv=True)
    assert ry.flags.crest_factor_above_9 and not ry.flags.basic_method_valid
    assert rx.flags.basic_method_valid and rz.flags.basic_method_valid
    # the peak is the step through Wk (plus at most a few sigma of the weighted noise)
    sos = digital_sos("Wk", FS)
    step_peak = step * np.max(np.abs(signal.sosfilt(sos, np.ones(20_000))))
    assert ry.peak == pytest.approx(step_peak, abs=4 * rx.aw)
    assert ry.crest_factor > 9 and rx.crest_factor < 6


def partition(n: int, rng: np.random.Generator, small: bool) -> list[int]:
    sizes, total = [], 0
    while total < n:
        s = int(rng.choice([1, 3, 17, 250, 999])) if small else int(rng.integers(1, 5000))
        sizes.append(min(s, n - total))
        total += sizes[-1]
    return sizes


def feed_with_gaps(rater: StreamingRater, x: np.ndarray, gaps: dict[int, int], sizes: list[int],
                   query: bool = False) -> None:
    """Blocks of ``sizes``, cut further at every gap position (sample index -> lost samples)."""
    i = 0
    for s in sizes:
        cuts = sorted({i, i + s} | {g for g in gaps if i < g < i + s})
        for a, b in zip(cuts, cuts[1:]):
            if a in gaps:
                rater.gap(gaps[a])
            rater.update(x[a:b])
            if query:
                rater.results()
        i += s
    assert i == len(x)


def test_start_does_not_depend_on_blocks_or_gaps():
    x, _ = stationary(20.0, lead_s=0.0, seed=3)
    gaps = {400: 50, 999: 1, 9000: 1000}  # two inside the 1 s lead-in, one after
    make = lambda: StreamingRater(["x", "y", "z"], FS, ["Wd", "Wd", "Wk"], [1.4, 1.4, 1.0], msdv=True)
    whole = make()
    feed_with_gaps(whole, x, gaps, [len(x)])
    ref = whole.results()
    assert [g.at_sample for g in ref[0].gaps] == [400, 999, 9000] and ref[0].gap_s == pytest.approx(1.051)
    rng = np.random.default_rng(5)
    partitions = [[1] * 1500 + [len(x) - 1500], [999, 1, len(x) - 1000], [1000, len(x) - 1000],
                  partition(len(x), rng, True), partition(len(x), rng, False)]
    for k, sizes in enumerate(partitions):
        r = make()
        feed_with_gaps(r, x, gaps, sizes, query=(k == 3))  # results asked after every block leave no trace
        assert_same(r.results(), ref)
    # the gaps were not filled: the rating is that of the received samples joined end to end
    joined = make()
    joined.update(x)
    assert joined.results()[2].aw == pytest.approx(ref[2].aw, rel=1e-12)


def test_provisional_results_before_the_lead_in_is_complete():
    x, _ = stationary(3.0, lead_s=0.0, seed=8)
    r = StreamingRater(["x", "y", "z"], FS, "Wk", msdv=True)
    assert not r.settled and r.startup_s == LEAD_IN_S
    sizes = [1, 120, 379, 250, 249, 1, 2000]
    i = 0
    for s in sizes:
        r.update(x[i:i + s])
        i += s
        now = r.results()
        # the rating so far is that of the samples so far as a whole record (mean of them all
        # while fewer than the lead-in), whatever the blocks, and says whether it is final
        assert_same(now, rate_record(x[:i], FS, ["x", "y", "z"], "Wk", msdv=True))
        assert all(c.settled == (i >= 1000) for c in now) and r.settled == (i >= 1000)
        assert now[0].exposure_s == r.exposure_s == i / FS
    # an independent computation of the provisional value at 500 samples: scipy from the mean
    (z500,) = rate_record(x[:500, 2], FS, ["z"], "Wk")
    sos = digital_sos("Wk", FS)
    y = signal.sosfilt(sos, x[:500, 2], zi=signal.sosfilt_zi(sos) * x[:500, 2].mean())[0]
    assert not z500.settled and z500.aw == pytest.approx(iso.rms(y), rel=1e-12)
    assert z500.mtvv == pytest.approx(iso.mtvv(y, FS), rel=1e-12)


def test_startup_window_with_settle_and_from_rest():
    x, _ = stationary(4.0, lead_s=0.0, seed=2)
    r = StreamingRater(["x", "y", "z"], FS, "Wk", settle_s=2.5)
    assert r.startup_s == 2.5
    r.update(x[:2499])
    assert not r.settled and r.result("z").exposure_s == 0.0 and not r.result("z").settled
    r.update(x[2499:])
    assert r.settled and r.result("z").settled and r.result("z").exposure_s == pytest.approx(1.5)
    rest = StreamingRater(["z"], FS, "Wk", initial="zero")  # from rest: nothing held back
    rest.update(x[:10, 2])
    assert rest.settled and rest.startup_s == 0.0 and rest.result("z").exposure_s == 10 / FS
    for bad in (-1.0, math.nan):
        with pytest.raises(InputError, match="lead_in_s"):
            StreamingRater(["z"], FS, "Wk", lead_in_s=bad)
        with pytest.raises(InputError, match="settle_s"):
            StreamingRater(["z"], FS, "Wk", settle_s=bad)
