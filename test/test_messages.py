"""hems_vibration_msgs: generated classes, serialisation, rosbags registration, MCAP bags."""

import json
import sys
from pathlib import Path

import numpy as np
import pytest

from hems_vibration import bagio
from hems_vibration.signal_block import Block, split_record, to_msg

MESSAGES = ["SignalBlock", "CabinLayout", "SubjectRating", "VibrationIndex", "LayoutScore", "LayoutRanking",
            "PlotPoints"]


def _example(name):
    from hems_vibration_msgs import msg as m

    if name == "SignalBlock":
        return to_msg(Block(np.arange(6.0).reshape(3, 2), ("3L.z", "3R.z"), ("m/s^2",) * 2, 1000.0,
                            first_sample_index=3, sequence=1, end_of_stream=True))
    if name == "CabinLayout":
        return m.CabinLayout(layout_id="L7", subject_ids=["pilot1", "patient"], roles=["pilot", "patient"],
                             locations=["1L", "5L-5R"], effective=True)
    if name == "SubjectRating":
        return m.SubjectRating(subject_id="crew1", role="crew", location="3L", weighting="Wk", k_factor=1.0,
                               exposure_s=12.5, aw=0.42, running_rms=0.41, mtvv=0.5, vdv=1.1, crest_factor=1.5,
                               a8=0.42, comfort="a little uncomfortable", lost_s=0.25, settled=True)
    if name == "VibrationIndex":
        return m.VibrationIndex(layout_id="L1", cost_id="equal", vi=1.25, subject_ids=["a", "b"],
                                aw=[0.5, 1.0], cost=[1.0, 1.0], missing_subject_ids=["b"])
    if name == "PlotPoints":
        return m.PlotPoints(topics=["/hems/floor_plot/point_1L", "/hems/subjects/crew1/plot/aw"],
                            frame_ids=["base_link", "base_link"], counts=[2, 1], stamps_ns=[10, 20, 10],
                            xyz=[0.0, 0.0, 1.0, 0.0, 0.0, 2.0, 0.1, -0.2, 0.3])
    score = m.LayoutScore(layout_id="L2", subject_ids=["a"], locations=["2L"], vi=0.3, vi_normalized=0.9, aw=[0.5])
    if name == "LayoutScore":
        return score
    return m.LayoutRanking(plant_id="nominal", cost_id="equal", baseline_layout_id="L1", layouts=[score, score])


@pytest.mark.parametrize("name", MESSAGES)
def test_generated_message_round_trips_through_rclpy_serialization(name):
    from rclpy.serialization import deserialize_message, serialize_message

    msg = _example(name)
    back = deserialize_message(serialize_message(msg), type(msg))
    assert back == msg


def _rosidl_hash(name):
    share = Path(sys.prefix) / "share" / "hems_vibration_msgs" / "msg" / f"{name}.json"
    doc = json.loads(share.read_text())
    full = f"hems_vibration_msgs/msg/{name}"
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == full)


@pytest.mark.parametrize("name", MESSAGES)
def test_rosbags_type_hash_equals_rosidl(name):
    assert bagio.typestore().hash_rihs01(f"hems_vibration_msgs/msg/{name}") == _rosidl_hash(name)


def test_rosbags_uses_msg_defs_as_the_source():
    assert (bagio.msg_definitions_dir() / "SignalBlock.msg").is_file()


@pytest.mark.parametrize("storage", ["mcap", "sqlite3"])
def test_bag_written_by_rosbags_decodes_with_rclpy(tmp_path, storage):
    from rclpy.serialization import deserialize_message
    from rosbags.highlevel import AnyReader

    from hems_vibration_msgs.msg import SignalBlock

    data = np.random.default_rng(3).standard_normal((2000, 3))
    blocks = split_record(data, ["2L.z", "2R.z", "hub.fz"], ["m/s^2", "m/s^2", "N"], 2048.0, 512,
                          stream_start_ns=10**18)
    bag = tmp_path / "bag"
    assert bagio.write_blocks(bag, "/hems/floor_accel", blocks, storage=storage) == len(blocks)
    assert not (tmp_path / "bag.partial").exists()
    got = []
    with AnyReader([bag]) as reader:  # definitions embedded in the bag: no typestore passed
        for conn, t, raw in reader.messages():
            msg = deserialize_message(raw, SignalBlock)
            got.append((t, msg))
    assert len(got) == len(blocks)
    for (t, msg), b in zip(got, blocks):
        assert t == b.stamp_ns
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == b.stamp_ns
        assert list(msg.channels) == list(b.channels) and list(msg.units) == list(b.units)
        assert np.array_equal(np.frombuffer(msg.data, dtype=np.float64).reshape(-1, 3), b.data)
        assert msg.end_of_stream == b.end_of_stream


def test_mcap_reader_decodes_our_bag(tmp_path):
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    blocks = split_record(np.ones((100, 1)), ["a.z"], ["m/s^2"], 100.0, 50)
    bagio.write_blocks(tmp_path / "b", "/t", blocks)
    with open(next((tmp_path / "b").glob("*.mcap")), "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        msgs = [m for _s, _c, _m, m in reader.iter_decoded_messages()]
    assert [m.sequence for m in msgs] == [0, 1]
    assert list(msgs[0].data) == [1.0] * 50


def test_read_blocks_errors(tmp_path):
    from hems_vibration.errors import InputError

    with pytest.raises(InputError, match="no such bag"):
        list(bagio.read_blocks(tmp_path / "missing"))
    bagio.write_blocks(tmp_path / "b", "/t", split_record(np.ones((10, 1)), ["a.z"], ["m"], 10.0, 5))
    with pytest.raises(InputError, match="no topic '/other'"):
        list(bagio.read_blocks(tmp_path / "b", "/other"))
    with pytest.raises(InputError, match="already exists"):
        bagio.write_blocks(tmp_path / "b", "/t", [])


def _same_signal_block(a, b):
    """Field by field (the data as bytes, dtype and writability), and of the same class."""
    fields = ("sequence", "first_sample_index", "sample_rate", "channels", "units", "samples", "end_of_stream")
    return (type(a) is type(b) and (a.header.stamp.sec, a.header.stamp.nanosec, a.header.frame_id)
            == (b.header.stamp.sec, b.header.stamp.nanosec, b.header.frame_id)
            and all(getattr(a, f) == getattr(b, f) for f in fields)
            and a.data.dtype == b.data.dtype and a.data.tobytes() == b.data.tobytes()
            and a.data.flags.writeable == b.data.flags.writeable)


def _varied_blocks():
    """Blocks whose strings move every alignment (names of 1-9 bytes, non-ASCII units, frame ids of
    several lengths), with no samples, and repeating and changing channels (the decoder's string runs)."""
    rng = np.random.default_rng(5)
    out = []
    for k in range(24):
        n_ch = 1 + k % 4
        chans = tuple(f"{'abcdefghi'[:1 + (k + j) % 9]}{j}" for j in range(n_ch))
        units = tuple(("m", "m/s²", "N", "rad")[(k + j) % 4] for j in range(n_ch))
        samples = 0 if k % 7 == 3 else 1 + k % 5
        for rep in range(1 + k % 2):   # some twice in a row: the second decodes from the cached runs
            out.append(Block(rng.normal(size=(samples, n_ch)), chans, units,
                             1000.0 + k, first_sample_index=10 * k + rep, sequence=k, end_of_stream=k % 3 == 0,
                             stream_start_ns=1_577_836_800 * 10**9 + k, frame_id=("base_link", "b", "cabin_fl")[k % 3]))
    for chans in (("x.z", "y.z"), ("x.z", "q.z"), ("x.z", "y.z")):   # same lengths, other names
        out.append(Block(rng.normal(size=(2, 2)), chans, ("m", "m"), 1000.0))
    return out


def test_fast_signal_block_decoder_equals_rosbags_and_reads_what_rclpy_writes():
    from rclpy.serialization import serialize_message

    from rosbags.serde import SerdeError

    store = bagio.typestore()
    fast = bagio._SignalBlockCdr(store)
    for b in _varied_blocks():
        for raw in (bytes(store.serialize_cdr(bagio.to_bag_msg(b, store), bagio.SIGNAL_BLOCK)),
                    serialize_message(to_msg(b))):   # rosbags' encoder and rosidl's C one
            got = fast(raw)
            if got is None:
                # Fast CDR aligns an empty float64[] to 8 bytes where rosbags does not, so rosbags
                # finds bytes left over (when the offset there is not a multiple of 8): neither
                # decodes such a message (a zero-sample block as ROS 2 serialises it)
                assert b.samples == 0
                with pytest.raises(SerdeError, match="size mismatch"):
                    store.deserialize_cdr(raw, bagio.SIGNAL_BLOCK)
                continue
            assert _same_signal_block(got, store.deserialize_cdr(raw, bagio.SIGNAL_BLOCK))
            assert got.channels == list(b.channels) and got.data.tobytes() == b.data.tobytes()
            assert got.header.frame_id == b.frame_id and got.units == list(b.units)


def test_fast_signal_block_decoder_reuses_strings_across_fast_cdr_padding():
    """Fast CDR leaves the padding between strings uncleared: a stream's names are still decoded once."""
    from rclpy.serialization import serialize_message

    store = bagio.typestore()
    fast = bagio._SignalBlockCdr(store)
    chans = ("strut1:elongation", "rotor.speed", "a.z")
    blocks = [Block(np.full((4, 3), float(k)), chans, ("m", "rad/s", "m/s^2"), 1000.0, first_sample_index=4 * k,
                    sequence=k) for k in range(20)]
    raws = [serialize_message(to_msg(b)) for b in blocks]
    assert fast(raws[0]).channels == list(chans)
    names = fast._names
    for raw, b in zip(raws[1:], blocks[1:]):
        got = fast(raw)
        assert got.channels == list(chans) and got.sequence == b.sequence and got.data.tobytes() == b.data.tobytes()
    assert fast._names is names   # every later message matched the first one's string runs


def test_fast_signal_block_decoder_leaves_broken_messages_to_rosbags():
    from rosbags.serde import SerdeError

    store = bagio.typestore()
    b = Block(np.arange(6.0).reshape(3, 2), ("3L.z", "3R.z"), ("m/s^2",) * 2, 1000.0, sequence=1)
    good = bytes(store.serialize_cdr(bagio.to_bag_msg(b, store), bagio.SIGNAL_BLOCK))
    name_at = good.index(b"3L.z")
    broken = {
        "big endian flag": b"\x00\x00" + good[2:],
        "truncated": good[:-10],
        "no string terminator": good[:name_at + 4] + b"X" + good[name_at + 5:],
        "not UTF-8": good[:name_at] + b"\xff" + good[name_at + 1:],
        "bytes left over": good + bytes(8),
        "a string length past the end": good[:name_at - 4] + (10**6).to_bytes(4, "little") + good[name_at:],
    }
    for what, raw in broken.items():
        fast = bagio._SignalBlockCdr(store)
        assert fast(good) is not None          # the string runs of a good message are cached first
        assert fast(raw) is None, what
        if what != "big endian flag":          # rosbags reads big endian as such (and finds it broken here)
            with pytest.raises(SerdeError):
                store.deserialize_cdr(raw, bagio.SIGNAL_BLOCK)


def test_read_blocks_decodes_every_block_of_the_shipped_bag_on_the_fast_path(monkeypatch):
    bag = Path(__file__).resolve().parents[1] / "bags" / "synthetic_flight_struts.mcap"
    decoded = []
    call = bagio._SignalBlockCdr.__call__

    def counting(self, raw):
        msg = call(self, raw)
        decoded.append(msg is not None)
        return msg

    monkeypatch.setattr(bagio._SignalBlockCdr, "__call__", counting)
    fast = list(bagio.read_blocks(bag))
    assert decoded and all(decoded) and len(decoded) == len(fast)
    monkeypatch.setattr(bagio._SignalBlockCdr, "usable", staticmethod(lambda bag_store: False))
    decoded.clear()
    slow = list(bagio.read_blocks(bag))
    assert not decoded and slow == fast
    assert all(a.data.tobytes() == b.data.tobytes() for a, b in zip(fast, slow))


def test_signal_block_definitions_are_the_jazzy_stores():
    """The decoder's check compares a bag's definitions with these; they must be rosbags' Jazzy ones."""
    store = bagio.typestore()
    defs = bagio.signal_block_fielddefs()
    assert set(defs) == {"builtin_interfaces/msg/Time", "std_msgs/msg/Header", bagio.SIGNAL_BLOCK}
    assert all(store.fielddefs[n] == d for n, d in defs.items())


def test_bag_reading_builds_the_jazzy_store_only_for_a_bag_without_definitions(tmp_path, monkeypatch):
    """An MCAP bag carries its definitions: reading one never builds the (slow) Jazzy store; a bag
    whose connections carry none falls back to it, and reads the same."""
    from rosbags.interfaces import MessageDefinition, MessageDefinitionFormat
    from rosbags.rosbag2 import Reader

    blocks = split_record(np.arange(20.0).reshape(10, 2), ["a.z", "b.z"], ["m", "m"], 10.0, 5)
    bagio.write_blocks(tmp_path / "b", "/t", blocks)
    built = []
    real = bagio.typestore
    monkeypatch.setattr(bagio, "typestore", lambda: built.append(1) or real())
    assert bagio.topics(tmp_path / "b") == {"/t": bagio.SIGNAL_BLOCK}
    with_defs = list(bagio.read_blocks(tmp_path / "b"))
    assert not built and with_defs == blocks

    connections = Reader.connections.fget

    def without_definitions(self):
        return [c._replace(msgdef=MessageDefinition(MessageDefinitionFormat.NONE, ""), digest="")
                for c in connections(self)]

    monkeypatch.setattr(Reader, "connections", property(without_definitions))
    assert list(bagio.read_blocks(tmp_path / "b")) == blocks
    assert built
