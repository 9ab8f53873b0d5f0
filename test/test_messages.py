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
