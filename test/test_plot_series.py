"""Plottable series: the streaming decimator and the rating series points (hems_vibration.plot_series).

References: scipy.signal.decimate (an independent implementation of the same low-pass),
one sosfilt over the whole record, the filter's own frequency response for alias
rejection, and a rater fed the record up to each point's sample in one block.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import signal

from hems_vibration import pipeline as pl
from hems_vibration.errors import InputError
from hems_vibration.graph_core.rater_bank import RaterBank
from hems_vibration.plot_series import (ALIAS_REJECTION_DB, Decimator, antialias_sos, decimation_factor,
                                        group_delay_s, instants)
from hems_vibration.rating_stream import StreamingRater
from hems_vibration.signal_block import Block, sample_time_ns

FS = 1000.0


def _feed(dec: Decimator, x: np.ndarray, first: int, lengths: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Feed ``x`` (starting at absolute index ``first``) in blocks of ``lengths`` (cycled)."""
    idx, ys, pos, k = [], [], 0, 0
    while pos < len(x):
        m = lengths[k % len(lengths)]
        i, y = dec.feed(first + pos, x[pos:pos + m])
        idx.append(i)
        ys.append(y)
        pos += m
        k += 1
    return np.concatenate(idx), np.concatenate(ys)


@pytest.mark.parametrize("q", [2, 5, 10, 20])
def test_equals_scipy_decimate(q: int) -> None:
    # scipy.signal.decimate(zero_phase=False) filters from rest: equal for a record starting at 0
    rng = np.random.default_rng(q)
    x = rng.standard_normal(4003)
    x[0] = 0.0
    ref = signal.decimate(x, q, zero_phase=False)
    idx, y = _feed(Decimator(q, 1), x, 0, [37, 50, 1, 999])
    np.testing.assert_array_equal(idx, np.arange(0, len(x), q))
    assert len(y) == len(ref)
    np.testing.assert_allclose(y[:, 0], ref, rtol=0, atol=1e-12)


def test_offset_start_is_one_sosfilt_of_the_whole_record_at_fixed_indices() -> None:
    # an accelerometer offset (1 g) and a stream joined at sample 1234: steady start, phase on the absolute index
    rng = np.random.default_rng(7)
    x = 9.81 + rng.standard_normal((3000, 3)) * [0.1, 0.2, 0.3]
    first, q = 1234, 10
    sos = antialias_sos(q)
    zi = signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :]
    whole, _ = signal.sosfilt(sos, x, axis=0, zi=zi)
    keep = np.arange(first, first + len(x))
    keep = keep[keep % q == 0]
    idx, y = _feed(Decimator(q, 3), x, first, [50])
    np.testing.assert_array_equal(idx, keep)
    np.testing.assert_array_equal(y, whole[keep - first])
    # a steady start: a constant gives its DC-gain multiple from the first point on, no ringing
    # (the DC gain of the even-order Chebyshev is its ripple floor, -0.05 dB)
    _i, yc = Decimator(q, 1).feed(first, np.full(500, 9.81))
    np.testing.assert_allclose(yc[:, 0], 9.81 * 10 ** (-0.05 / 20), rtol=1e-12)


def test_partition_invariant() -> None:
    rng = np.random.default_rng(3)
    x = rng.standard_normal((5000, 2))
    runs = [_feed(Decimator(10, 2), x, 500, lengths) for lengths in ([5000], [50], [1], [7, 333, 13], [999, 2])]
    for idx, y in runs[1:]:
        np.testing.assert_array_equal(idx, runs[0][0])
        np.testing.assert_array_equal(y, runs[0][1])  # bit for bit: the same sosfilt sample by sample


@pytest.mark.parametrize("q", [5, 10, 20])
def test_alias_rejection(q: int) -> None:
    """A tone folding into the pass band is attenuated by the stated dB; a pass-band tone is not."""
    f_nyq = FS / 2 / q
    t = np.arange(int(20 * FS)) / FS
    settle = int(2 * FS) // q  # points after the start-up
    for f, lo_db, hi_db in ((1.2 * f_nyq, -np.inf, -ALIAS_REJECTION_DB),   # folds to 0.8 f_N: edge of the band
                            (1.7 * f_nyq, -np.inf, -ALIAS_REJECTION_DB),
                            (3.3 * f_nyq, -np.inf, -ALIAS_REJECTION_DB),
                            (0.3 * f_nyq, -0.06, 0.06)):                  # pass band: within the ripple
        x = np.sin(2 * np.pi * f * t)
        _idx, y = Decimator(q, 1).feed(0, x)
        gain_db = 20 * np.log10(np.sqrt(2) * np.sqrt(np.mean(y[settle:, 0] ** 2)))
        assert lo_db <= gain_db <= hi_db, (q, f, gain_db)


def test_gap_restarts_the_filter_and_makes_no_points_inside() -> None:
    rng = np.random.default_rng(5)
    x = rng.standard_normal(2000)
    dec = Decimator(10, 1)
    i1, y1 = dec.feed(0, x[:1000])
    i2, y2 = dec.feed(1205, x[1000:])  # samples 1000..1204 lost
    assert i1[-1] == 990 and i2[0] == 1210 and dec.restarts == 2
    fresh_i, fresh_y = Decimator(10, 1).feed(1205, x[1000:])
    np.testing.assert_array_equal(i2, fresh_i)
    np.testing.assert_array_equal(y2, fresh_y)


def test_decimation_factor_and_instants() -> None:
    assert decimation_factor(1000.0, 100.0) == 10
    assert decimation_factor(2048.0, 64.0) == 32
    with pytest.raises(InputError, match=r"plot_rate_hz = 300 Hz does not divide the sample rate 1000 Hz"):
        decimation_factor(1000.0, 300.0)
    with pytest.raises(InputError, match="plot_metrics_rate_hz = 2000 Hz"):
        decimation_factor(1000.0, 2000.0, "plot_metrics_rate_hz")
    np.testing.assert_array_equal(instants(95, 30, 10), [100, 110, 120])
    np.testing.assert_array_equal(instants(100, 1, 10), [100])
    assert len(instants(101, 9, 10)) == 0
    # the group delay of the stated filter: phase slope of its sections
    assert group_delay_s(10, FS) == pytest.approx(0.0243, abs=1e-4)


def _blocks(x: np.ndarray, lengths: list[int], start: int = 0) -> list[Block]:
    out, pos, k = [], 0, 0
    while pos < len(x):
        m = lengths[k % len(lengths)]
        out.append(Block(x[pos:pos + m, None], ("seat.z:acc",), ("m/s^2",), FS, start + pos, k, 10**9))
        pos += m
        k += 1
    return out


def _bank_points(x: np.ndarray, lengths: list[int], rate_hz: float = 10.0) -> list:
    models = pl.load_models("demo", vehicle=False)
    bank = RaterBank(models, models.candidates[0], {})
    bank.plot_metrics_rate_hz = rate_hz
    pts = []
    for b in _blocks(x, lengths):
        bank.feed("pilot1", b)
        pts += bank.pop_points("pilot1")
    return pts


def test_rating_points_are_the_raters_values_after_their_sample() -> None:
    rng = np.random.default_rng(11)
    t = np.arange(int(3.5 * FS)) / FS
    x = 0.8 * np.sin(2 * np.pi * 5 * t) + 0.2 * rng.standard_normal(len(t))
    pts = _bank_points(x, [50])
    assert [p.sample_index for p in pts] == list(range(0, len(x), 100))
    for p in pts[::7] + pts[-1:]:
        # reference: a rater given the record up to the point's sample, in one block
        ref = StreamingRater(("a",), FS, "Wk", 1.0)
        ref.update(x[:p.sample_index + 1])
        r = ref.result("a")
        assert p.stamp_ns == sample_time_ns(10**9, p.sample_index, FS)
        assert p.running_rms == pytest.approx(r.running_rms_exp, rel=1e-12, abs=1e-15)
        assert p.aw == pytest.approx(r.aw, rel=1e-12, abs=1e-15)


def test_rating_points_partition_invariant() -> None:
    x = np.random.default_rng(2).standard_normal(2500)
    ref = _bank_points(x, [2500])
    for lengths in ([50], [1, 99, 333], [1000]):
        got = _bank_points(x, lengths)
        assert [p.sample_index for p in got] == [p.sample_index for p in ref]
        np.testing.assert_allclose([p.running_rms for p in got], [p.running_rms for p in ref], rtol=1e-12)
        np.testing.assert_allclose([p.aw for p in got], [p.aw for p in ref], rtol=1e-12)


def test_rating_points_rate_must_divide() -> None:
    with pytest.raises(InputError, match="plot_metrics_rate_hz = 3 Hz does not divide"):
        _bank_points(np.zeros(100), [100], rate_hz=3.0)
