"""SignalBlock helper: exact round trips, exact stamps, and each malformed-block rule."""

import array

import numpy as np
import pytest

from hems_vibration.signal_block import (Block, MalformedBlockError, from_msg, sample_time_ns,
                                         split_record, to_bag_msg, to_msg)


def make_block(**kw):
    args = dict(data=np.random.default_rng(1).standard_normal((250, 4)),
                channels=("1L.z", "1R.z", "3L.z", "3R.z"), units=("m/s^2",) * 4,
                sample_rate_hz=1000.0, first_sample_index=12345, sequence=7,
                stream_start_ns=1_700_000_000_123_456_789)
    args.update(kw)
    return Block(**args)


def test_rclpy_round_trip_is_exact():
    b = make_block(end_of_stream=True)
    msg = to_msg(b)
    assert isinstance(msg.data, array.array) and msg.data.typecode == "d"
    back = from_msg(msg)
    assert back == b
    assert back.data.tobytes() == b.data.tobytes()
    assert msg.data[1 * 4 + 2] == b.data[1, 2]  # sample-major layout


def test_rosbags_round_trip_is_exact():
    from hems_vibration.bagio import typestore

    store = typestore()
    b = make_block()
    raw = store.serialize_cdr(to_bag_msg(b, store), "hems_vibration_msgs/msg/SignalBlock")
    back = from_msg(store.deserialize_cdr(raw, "hems_vibration_msgs/msg/SignalBlock"))
    assert back == b


@pytest.mark.parametrize("rate, expected_ns", [
    (1000.0, 10_000 * 10**9),            # 1e7 samples / 1 kHz = 10,000 s exactly
    (2048.0, 4_882_812_500_000),         # 1e7 / 2048 = 4882.8125 s exactly
])
def test_stamps_exact_after_1e7_samples(rate, expected_ns):
    start = 1_700_000_000_000_000_001
    b = make_block(sample_rate_hz=rate, first_sample_index=10**7, stream_start_ns=start)
    assert b.stamp_ns == start + expected_ns
    msg = to_msg(b)
    assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == start + expected_ns
    assert from_msg(msg).stream_start_ns == start
    # no accumulation: the stamp of every block of a split stream is derived from its index
    blocks = split_record(np.zeros((4096, 1)), ["a.z"], ["m/s^2"], rate, 1000, stream_start_ns=start)
    for blk in blocks:
        assert blk.stamp_ns == start + round(blk.first_sample_index * 10**9 / rate)


def test_sample_time_exact_rational():
    # 3 samples at 3 Hz after 10^7 s of samples: float arithmetic would drift, rational does not
    assert sample_time_ns(0, 3 * 10**7, 3.0) == 10**7 * 10**9


@pytest.mark.parametrize("rate", [1000.0, 2048.0, 1e3 / 3, 44100.0, 0.1, 1234.5678, 2e9, 2e9 / 3, 6e9])
def test_sample_time_equals_exact_rational_rounding(rate):
    # the integer arithmetic of sample_time_ns against the definition: the Fraction of the
    # float rate, rounded half to even (2e9 and 6e9 Hz put indices on exact half-ns ties)
    import random
    from fractions import Fraction

    rng = random.Random(7)
    idx = [0, 1, 2, 3, -1, -3, *range(-40, 40), *(rng.randrange(10**15) for _ in range(300))]
    for i in idx:
        start = rng.randrange(2 * 10**18)
        assert sample_time_ns(start, i, rate) == start + round(Fraction(i * 10**9) / Fraction(rate)), (i, rate)


def _msg(**over):
    msg = to_msg(make_block())
    for k, v in over.items():
        setattr(msg, k, v)
    return msg


@pytest.mark.parametrize("over, rule", [
    (dict(samples=249), "data-shape"),
    (dict(units=["m/s^2"] * 3), "units-length"),
    (dict(sample_rate=0.0), "sample-rate"),
    (dict(sample_rate=float("nan")), "sample-rate"),
    (dict(sample_rate=float("inf")), "sample-rate"),
    (dict(channels=["1L.z", "1R.z", "1L.z", "3R.z"]), "duplicate-channel"),
])
def test_malformed_message_rejected_with_rule(over, rule):
    with pytest.raises(MalformedBlockError) as exc:
        from_msg(_msg(**over))
    assert exc.value.rule == rule
    assert rule in str(exc.value)


def test_malformed_block_construction():
    with pytest.raises(MalformedBlockError, match="data-shape"):
        make_block(data=np.zeros((10, 3)))
    with pytest.raises(MalformedBlockError, match="units-length"):
        make_block(units=("m/s^2",))
    with pytest.raises(MalformedBlockError, match="sample-rate"):
        make_block(sample_rate_hz=-1.0)
    with pytest.raises(MalformedBlockError, match="duplicate-channel"):
        make_block(channels=("a", "a", "b", "c"))
    with pytest.raises(MalformedBlockError, match="index"):
        make_block(first_sample_index=-1)


def test_split_record_marks_end_and_covers_all_samples():
    data = np.arange(2500.0).reshape(-1, 1)
    blocks = split_record(data, ["a.z"], ["m"], 100.0, 1000)
    assert [b.samples for b in blocks] == [1000, 1000, 500]
    assert [b.sequence for b in blocks] == [0, 1, 2]
    assert [b.end_of_stream for b in blocks] == [False, False, True]
    assert np.array_equal(np.vstack([b.data for b in blocks]), data)


@pytest.mark.parametrize("bad", [float("nan"), float("inf"), -float("inf")])
def test_non_finite_sample_rejected_naming_sample_and_channel(bad):
    msg = to_msg(make_block())
    msg.data[5 * 4 + 2] = bad  # sample 5 of channel 3L.z
    with pytest.raises(MalformedBlockError) as exc:
        from_msg(msg)
    assert exc.value.rule == "non-finite"
    assert f"sample 5 of channel '3L.z' is {bad!r}" in str(exc.value)
    # the rosbags dataclass goes through the same rule
    from hems_vibration.bagio import typestore
    bag_msg = to_bag_msg(make_block(), typestore())
    bag_msg.data[0] = bad
    with pytest.raises(MalformedBlockError, match="non-finite"):
        from_msg(bag_msg)


@pytest.mark.parametrize("rate", [1000.0, 2048.0, 1e3 / 3, 44100.0, 1234.5678])
def test_sample_index_arithmetic_equals_fractions(rate):
    # the integer forms of the advisor's instants and the rater bank's seconds against their
    # Fraction definitions (they decide which samples an estimate or a second holds)
    import math
    import random
    from fractions import Fraction

    from hems_vibration.graph_core.advisor import instants
    from hems_vibration.graph_core.rater_bank import _SubjectRater

    rng = random.Random(11)
    sr = _SubjectRater.__new__(_SubjectRater)
    sr.fs = rate
    for period in (1.0, 0.1, 0.25, 1 / 3, 2.0):
        step = Fraction(period) * Fraction(rate)
        for _ in range(40):
            first, n = rng.choice([0, rng.randrange(10**7), rng.randrange(10**12)]), rng.randrange(5000)
            k = max(1, math.floor(Fraction(first) / step))
            ref = [m for m in (math.ceil(j * step) for j in range(k, k + int(n / step) + 3)) if first < m <= first + n]
            assert instants(first, n, period, rate) == ref, (first, n, period)
    for i in [0, 1, *range(995, 1005), *(rng.randrange(10**13) for _ in range(300))]:
        assert sr.second_of(i) == int(Fraction(i) / Fraction(rate)), i
        assert sr.boundary(i) == math.ceil(Fraction(i + 1) * Fraction(rate)), i
