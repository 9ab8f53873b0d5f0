"""Plottable series: the streaming decimator and the rating series points (hems_vibration.plot_series).

References: scipy.signal.decimate (an independent implementation of the same low-pass),
one sosfilt over the whole record, the filter's own frequency response for alias
rejection, and a rater fed the record up to each point's sample in one block.
"""

from __future__ import annotations

import json
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import signal

from hems_vibration import bagio, pipeline as pl
from hems_vibration.errors import InputError
from hems_vibration.graph_core.rater_bank import RaterBank
from hems_vibration.plot_series import (ALIAS_REJECTION_DB, Decimator, antialias_sos, as_vectors,
                                        decimation_factor, group_delay_s, instants, vector_groups)
from hems_vibration.rating_stream import StreamingRater
from hems_vibration.signal_block import Block, from_msg, sample_time_ns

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


@pytest.mark.parametrize("m", [1, 2, 50])
def test_the_input_block_is_never_written(m: int) -> None:
    # the filter runs in place on a copy: a one-sample block's transpose is contiguous already, a view
    x = np.arange(2.0 * m).reshape(m, 2) + 1.0
    kept = x.copy()
    dec = Decimator(10, 2)
    for first in (0, m, 2 * m):
        dec.feed(first, x)
    np.testing.assert_array_equal(x, kept)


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


# ----------------------------------------------------------------------------- the graph publishes and logs them
SHIPPED = Path(__file__).parent.parent / "bags" / "synthetic_flight_struts.mcap"
BIN = Path(sys.executable).parent
SECONDS = 3


def _log_messages(rec: Path) -> dict[str, list]:
    from rosbags.highlevel import AnyReader

    (bag,) = [p for p in rec.iterdir() if (p / "metadata.yaml").exists()]
    out: dict[str, list] = {}
    with AnyReader([bag], default_typestore=bagio.typestore()) as r:
        for c, _t, raw in r.messages():
            out.setdefault(c.topic, []).append(r.deserialize(raw, c.msgtype))
    return out


def _series(msgs: list) -> tuple[np.ndarray, np.ndarray]:
    stamps = np.array([m.header.stamp.sec * 10**9 + m.header.stamp.nanosec for m in msgs], dtype=np.int64)
    return stamps, np.array([[m.vector.x, m.vector.y, m.vector.z] for m in msgs])


def _record(msgs: list) -> Block:
    blocks = [from_msg(m) for m in msgs]
    return Block(np.concatenate([b.data for b in blocks]), blocks[0].channels, blocks[0].units,
                 blocks[0].sample_rate_hz, blocks[0].first_sample_index, 0, blocks[0].stream_start_ns)


def _decimated_reference(x: np.ndarray, q: int) -> np.ndarray:
    """One sosfilt over the whole record from the steady state of its first sample, every q-th sample."""
    sos = antialias_sos(q)
    y, _ = signal.sosfilt(sos, x, axis=0, zi=signal.sosfilt_zi(sos)[:, :, None] * x[0][None, None, :])
    return y[::q]


@pytest.mark.skipif(not SHIPPED.exists(), reason="shipped strut bag not in this checkout")
def test_graph_publishes_the_series_into_its_log(tmp_path: Path) -> None:
    topic = "/hems/strut_elongation"
    blocks = []
    for b in bagio.read_blocks(SHIPPED, topic):
        blocks.append(b)
        if b.next_sample_index >= SECONDS * b.sample_rate_hz:
            break
    bag = tmp_path / "struts"
    bagio.write_blocks(bag, topic, [*blocks[:-1], replace(blocks[-1], end_of_stream=True)])
    # 0.25 s blocks: the log's blocks and the plot points' decimation do not line up with 1 s
    params = tmp_path / "params.yaml"
    params.write_text("\n".join([
        "/**:", "  ros__parameters:", f"    models: {Path(__file__).parent / 'graph_models.py'}:small_models",
        "    advisor_window_s: 1.0", '    source: "strut_bag"', f"    bag_path: {json.dumps(str(bag))}",
        "    block_s: 0.25", "    plot_rate_hz: 100.0", "rater:", "  ros__parameters:", "    plot_metrics_rate_hz: 20.0"])
        + "\n")
    rec = tmp_path / "rec"
    res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--config", str(params), "--pacing", "fast",
                          "--record-dir", str(rec), "--log-level", "warn"], capture_output=True, text=True, timeout=300)
    assert res.returncode == 0, res.stdout + res.stderr
    log = _log_messages(rec)
    n = int(SECONDS * FS)

    models = pl.load_models(str(Path(__file__).parent / "graph_models.py") + ":small_models", vehicle=False)
    layout = models.candidates[0]
    for p in layout.placements:
        sid = p.subject_id
        acc = _record(log[f"/hems/subjects/{sid}/accel"])
        spec = models.element(p).rating_spec[0]
        x = acc.channel(spec.output)
        assert acc.first_sample_index == 0 and len(x) == n
        # the waveform: one point per 10 samples, stamped with its sample's data time, = the whole-record filter
        stamps, v = _series(log[f"/hems/subjects/{sid}/plot/accel"])
        np.testing.assert_array_equal(stamps, [sample_time_ns(acc.stream_start_ns, i, FS) for i in range(0, n, 10)])
        assert np.isnan(v[:, :2]).all()  # only the vertical axis is rated
        np.testing.assert_allclose(v[:, 2], _decimated_reference(x[:, None], 10)[:, 0], rtol=0, atol=1e-12)
        # running rms and a_w: the rater's values after every 50th sample
        for name in ("running_rms", "aw"):
            stamps, v = _series(log[f"/hems/subjects/{sid}/plot/{name}"])
            np.testing.assert_array_equal(stamps, [sample_time_ns(acc.stream_start_ns, i, FS)
                                                   for i in range(0, n, 50)])
            for k in (1, 17, len(v) - 1):
                ref = StreamingRater(("a",), FS, spec.weighting, float(spec.k))
                ref.update(x[:50 * k + 1])
                r = ref.result("a")
                assert v[k, 2] == pytest.approx(r.running_rms_exp if name == "running_rms" else r.aw, rel=1e-9)
    floor = _record(log["/hems/floor_accel"])
    for point, group in vector_groups(floor.channels).items():
        stamps, v = _series(log[f"/hems/floor_plot/point_{point}"])
        assert len(stamps) == n // 10
        ref = as_vectors(_decimated_reference(floor.data[:, [c for c, _a in group]], 10),
                         tuple((k, a) for k, (_c, a) in enumerate(group)))
        np.testing.assert_allclose(v, ref, rtol=0, atol=1e-12)


def test_channels_to_vector_points() -> None:
    from hems_vibration.plot_series import axis_of

    assert axis_of("1L.z:acc") == ("1L", 2) and axis_of("seat.x") == ("seat", 0)
    assert axis_of("a") is None and axis_of("1L.rx:acc") is None
    groups = vector_groups(("1L.z:acc", "1L.x:acc", "2R.z:acc", "hub.f1"))
    assert groups == {"1L": ((0, 2), (1, 0)), "2R": ((2, 2),)}
    v = as_vectors(np.array([[1.0, 2.0, 3.0, 4.0]]), groups["1L"])
    np.testing.assert_array_equal(v[:, [0, 2]], [[2.0, 1.0]])
    assert np.isnan(v[0, 1])
    with pytest.raises(InputError, match="two channels on axis z of point '1L'"):
        vector_groups(("1L.z:acc", "1L.z:vel"))


@pytest.mark.parametrize("frame_id", ["", "a", "base_link", "abcdefgh"])
def test_plot_points_serialize_as_rclpy_does(frame_id: str) -> None:
    # the publisher writes CDR itself; rclpy's own deserializer must read it back, and the size is rclpy's
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import deserialize_message, serialize_message

    from hems_vibration.nodes.plot_pub import vector3_stamped_cdr

    raw = vector3_stamped_cdr(12 * 10**9 + 345, frame_id, 1.5, float("nan"), -2.25)
    m = deserialize_message(raw, Vector3Stamped)
    assert (m.header.stamp.sec, m.header.stamp.nanosec, m.header.frame_id) == (12, 345, frame_id)
    assert m.vector.x == 1.5 and np.isnan(m.vector.y) and m.vector.z == -2.25
    ref = Vector3Stamped()
    ref.header.frame_id = frame_id
    assert len(raw) == len(serialize_message(ref))


def test_many_points_serialize_each_as_rclpy_reads_it() -> None:
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.serialization import deserialize_message

    from hems_vibration.nodes.plot_pub import points_cdr

    stamps = np.array([0, 999_999_999, 10**18 + 7, 1_700_000_000 * 10**9 + 123_456_789])
    xyz = np.array([[1.0, 2.0, 3.0], [np.nan, -0.0, 1e-300], [-4.5, 0.0, 2.0], [7.0, 8.0, 9.0]])
    raws = points_cdr(stamps, xyz, "heli_frame")
    assert len(raws) == 4 and len(set(map(len, raws))) == 1
    for raw, t, v in zip(raws, stamps, xyz):
        m = deserialize_message(raw, Vector3Stamped)
        assert (m.header.stamp.sec * 10**9 + m.header.stamp.nanosec, m.header.frame_id) == (t, "heli_frame")
        np.testing.assert_array_equal([m.vector.x, m.vector.y, m.vector.z], v)
    assert points_cdr(np.zeros(0, dtype=np.int64), np.zeros((0, 3)), "x") == []


def test_vehicle_refuses_a_plot_rate_that_does_not_divide_the_sample_rate() -> None:
    models = f"models:={Path(__file__).parent / 'graph_models.py'}:small_models"
    res = subprocess.run([str(BIN / "vehicle_node"), "--ros-args", "-p", models, "-p", "source:=model",
                          "-p", "duration_s:=1.0", "-p", "plot_rate_hz:=300.0"], capture_output=True, text=True,
                         timeout=120)
    assert res.returncode == 2, res.stdout + res.stderr
    assert "vehicle plot_rate_hz = 300 Hz does not divide the sample rate 1000 Hz" in res.stderr, res.stderr
    assert "Traceback" not in res.stderr


@pytest.mark.parametrize("fs", [1000.0, 2048.0, 999.0, 500.0])
@pytest.mark.parametrize("start_ns", [17, 1_766_400_000_123_456_789, 2 ** 62 - 10**9])
def test_sample_times_equal_sample_time_ns(fs: float, start_ns: int) -> None:
    from hems_vibration.plot_series import sample_times_ns

    # epoch stamps, and one start so late that the int64 product would overflow (the slow path)
    idx = np.arange(0, 10**8, 7777777)
    got = sample_times_ns(start_ns, idx, fs)
    assert got == [sample_time_ns(start_ns, int(i), fs) for i in idx]
    assert all(type(t) is int for t in got)


def _spin_until(executor, cond, timeout_s: float = 20.0) -> None:
    import time

    end = time.monotonic() + timeout_s
    while not cond():
        assert time.monotonic() < end, "timed out"
        executor.spin_once(timeout_sec=0.05)


def test_a_series_goes_out_per_point_only_while_subscribed_and_always_in_its_batch() -> None:
    # the graph's CPU: one DDS message per point only for a reader of that series; the MCAP log
    # gets every point from the batch (GraphLogger writes it out per point, test_live_view)
    import time

    import rclpy
    from geometry_msgs.msg import Vector3Stamped
    from rclpy.context import Context
    from rclpy.executors import SingleThreadedExecutor
    from rclpy.serialization import deserialize_message

    from hems_vibration.nodes import common
    from hems_vibration.nodes.plot_pub import PlotBatch, PlotPublisher, expand, plot_qos
    from hems_vibration_msgs.msg import PlotPoints

    ctx = Context()
    rclpy.init(context=ctx)
    try:
        node = rclpy.create_node("plot_pub_test", namespace="/heli9", context=ctx)
        ex = SingleThreadedExecutor(context=ctx)
        ex.add_node(node)
        batch = PlotBatch(node)
        floor = PlotPublisher(node, common.floor_plot_topic("1L"), batch)
        aw = PlotPublisher(node, common.subject_plot_topic("crew1", "aw"), batch)
        assert floor.topic == "/heli9/hems/floor_plot/point_1L"
        batches: list = []
        node.create_subscription(PlotPoints, common.PLOT_POINTS, batches.append, common.block_qos())
        _spin_until(ex, lambda: batch.get_subscription_count() == 1)

        floor.publish([10, 20], np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0]]), "base_link")
        aw.publish(np.array([15]), np.array([[np.nan, np.nan, 0.25]]), "base_link")
        batch.flush()
        batch.flush()  # nothing added since: no message
        _spin_until(ex, lambda: len(batches) == 1)

        points: list = []
        node.create_subscription(Vector3Stamped, common.floor_plot_topic("1L"), points.append, plot_qos())
        _spin_until(ex, lambda: floor.pub.get_subscription_count() == 1)
        floor.publish([30], np.array([[0.0, 0.0, 3.0]]), "base_link")
        aw.publish([30], np.array([[np.nan, np.nan, 0.5]]), "base_link")
        batch.flush()
        _spin_until(ex, lambda: len(batches) == 2 and len(points) == 1)
        end = time.monotonic() + 0.5
        while time.monotonic() < end:
            ex.spin_once(timeout_sec=0.05)
        node.destroy_node()
    finally:
        rclpy.shutdown(context=ctx)

    # per point: only what was published while subscribed
    assert [(p.header.stamp.nanosec, p.vector.z) for p in points] == [(30, 3.0)]
    assert len(batches) == 2
    first = {t: raws for t, _stamps, raws in expand(batches[0])}
    assert list(first) == ["/heli9/hems/floor_plot/point_1L", "/heli9/hems/subjects/crew1/plot/aw"]
    got = [deserialize_message(r, Vector3Stamped) for r in first["/heli9/hems/floor_plot/point_1L"]]
    assert [(m.header.stamp.nanosec, m.header.frame_id, m.vector.z) for m in got] == [(10, "base_link", 1.0),
                                                                                      (20, "base_link", 2.0)]
    (m,) = [deserialize_message(r, Vector3Stamped) for r in first["/heli9/hems/subjects/crew1/plot/aw"]]
    assert np.isnan(m.vector.x) and np.isnan(m.vector.y) and m.vector.z == 0.25
    assert batches[0].header.stamp.nanosec == 10  # the first point's data time
    # the batch's point and the live one are the same message (the live one as rclpy decoded it)
    (logged,) = {t: raws for t, _s, raws in expand(batches[1])}["/heli9/hems/floor_plot/point_1L"]
    assert deserialize_message(logged, Vector3Stamped) == points[0]


def test_a_batch_whose_counts_do_not_fit_is_refused_naming_them() -> None:
    from hems_vibration.nodes.plot_pub import expand
    from hems_vibration_msgs.msg import PlotPoints

    bad = PlotPoints(topics=["/a", "/b"], frame_ids=["", ""], counts=[2, 2], stamps_ns=[1, 2, 3],
                     xyz=[0.0] * 9)
    with pytest.raises(ValueError, match="2 topics, 2 frame_ids, counts summing to 4, 3 stamps_ns and 9 xyz"):
        expand(bad)
    with pytest.raises(ValueError, match="3 stamps_ns and 8 xyz"):
        expand(PlotPoints(topics=["/a"], frame_ids=[""], counts=[3], stamps_ns=[1, 2, 3], xyz=[0.0] * 8))
