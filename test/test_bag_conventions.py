"""Every bag the project writes follows rosbag2 Jazzy's conventions, checked by independent readers.

The ``mcap`` reader with ``mcap_ros2``'s decoder (what Foxglove-like tools use) decodes
every message from the schema embedded in the file; the channel metadata are compared
with what rosbag2_storage_mcap (Jazzy) writes: ``topic_type_hash`` equal to the RIHS01
hash rosidl generated for the type (``share/<pkg>/msg/<Type>.json``) and to the one the
RMW reports for a live publisher of it; ``offered_qos_profiles`` a YAML list of rosbag2
profiles equal to the QoS the nodes offer. The time base: log time = header stamp,
non-decreasing per channel, nothing on 1970-01-01. rosbags (the project's reader) reads
the same bytes. Bags: the shipped ones, ``synth-flight``, ``import`` (MCAP and sqlite3)
and a fresh log of the composed graph.
"""

from __future__ import annotations

import json
import math
import sqlite3
import subprocess
import sys
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
import yaml
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

sys.path.insert(0, str(Path(__file__).parent))
import graph_models as gm  # noqa: E402

from hems_vibration import bagio, pipeline as pl  # noqa: E402
from hems_vibration.cli import main  # noqa: E402
from hems_vibration.recorder import carries_data_time  # noqa: E402
from hems_vibration.signal_block import from_msg, split_record  # noqa: E402

HERE = Path(__file__).parent
REPO = HERE.parent
BIN = Path(sys.executable).parent
SHIPPED = sorted((REPO / "bags").glob("*.mcap"))
YEAR_2001_NS = 10**18  # anything before is "1970 + a few years": a relative clock, not a date

# rosbag2 Jazzy's text for one KEEP_ALL/RELIABLE/VOLATILE profile with unset (infinite)
# durations, as yaml-cpp's YAML::Dump writes it (rosbag2_storage/src/rosbag2_storage/qos.cpp)
BLOCK_QOS_TEXT = """- history: keep_all
  depth: 1
  reliability: reliable
  durability: volatile
  deadline:
    sec: 9223372036
    nsec: 854775807
  lifespan:
    sec: 9223372036
    nsec: 854775807
  liveliness: automatic
  liveliness_lease_duration:
    sec: 9223372036
    nsec: 854775807
  avoid_ros_namespace_conventions: false"""


def rosidl_hash(msgtype: str) -> str:
    """RIHS01 hash rosidl_generator_type_description wrote for ``msgtype`` at build time."""
    pkg, _, name = msgtype.split("/")
    doc = json.loads((Path(sys.prefix) / "share" / pkg / "msg" / f"{name}.json").read_text())
    return next(h["hash_string"] for h in doc["type_hashes"] if h["type_name"] == msgtype)


_RMW_HASHES: dict[str, str] = {}


def rmw_hash(msgtype: str) -> str:
    """The type hash the RMW reports for a live publisher of ``msgtype`` (rclpy's C type support)."""
    if msgtype not in _RMW_HASHES:
        import rclpy
        from rclpy.context import Context

        from hems_vibration.nodes.graph_logger import message_class

        ctx = Context()
        rclpy.init(context=ctx)
        try:
            node = rclpy.create_node("bag_conventions_hash", context=ctx)
            topic = "/bag_conventions/" + msgtype.replace("/", "_")
            node.create_publisher(message_class(msgtype), topic, 1)
            (info,) = node.get_publishers_info_by_topic(topic)
            _RMW_HASHES[msgtype] = str(info.topic_type_hash)
            node.destroy_node()
        finally:
            rclpy.shutdown(context=ctx)
    return _RMW_HASHES[msgtype]


def header_stamp_ns(msg) -> int | None:
    t = getattr(msg, "header", None)
    t = t.stamp if t is not None else getattr(msg, "clock", None)
    return None if t is None else int(t.sec) * 10**9 + int(t.nanosec)


def check_mcap(path: Path) -> dict:
    """Check one MCAP file against rosbag2 Jazzy's conventions; returns what it found per topic.

    ``{"channels": {topic: (schema name, metadata)}, "log": {topic: [log_time]}, "stamp":
    {topic: [header stamp]}, "raw": {topic: [bytes]}, "decoded": {topic: [msg]}, "meta": bag metadata}``
    """
    out: dict = {"channels": {}, "log": defaultdict(list), "stamp": defaultdict(list),
                 "raw": defaultdict(list), "decoded": defaultdict(list)}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        header = reader.get_header()
        assert header.profile == "ros2"
        summary = reader.get_summary()
        assert summary is not None, f"{path}: no summary"
        for ch in summary.channels.values():
            schema = summary.schemas[ch.schema_id]
            assert ch.message_encoding == "cdr" and schema.encoding == "ros2msg"
            assert set(ch.metadata) == {"offered_qos_profiles", "topic_type_hash"}, ch.metadata
            assert ch.metadata["topic_type_hash"] == rosidl_hash(schema.name), (ch.topic, schema.name)
            profiles = yaml.safe_load(ch.metadata["offered_qos_profiles"])
            assert isinstance(profiles, list) and profiles, (ch.topic, ch.metadata)
            out["channels"][ch.topic] = (schema.name, ch.metadata)
        # every message decoded from the embedded schema, in file order (not re-sorted)
        for schema, ch, msg, decoded in reader.iter_decoded_messages(log_time_order=False):
            assert msg.publish_time == msg.log_time
            out["log"][ch.topic].append(msg.log_time)
            out["stamp"][ch.topic].append(header_stamp_ns(decoded) if carries_data_time(schema.name) else None)
            out["raw"][ch.topic].append(bytes(msg.data))
            out["decoded"][ch.topic].append(decoded)
        (rec,) = [m for m in reader.iter_metadata() if m.name == "rosbag2"]
    meta = yaml.safe_load(rec.metadata["serialized_metadata"])
    assert meta["ros_distro"] == bagio.ROS_DISTRO == "jazzy" and meta["version"] == 9
    assert meta["storage_identifier"] == "mcap"
    for t in meta["topics_with_message_count"]:
        tm = t["topic_metadata"]
        schema_name, chmeta = out["channels"][tm["name"]]
        assert tm["type"] == schema_name and tm["serialization_format"] == "cdr"
        assert tm["type_description_hash"] == chmeta["topic_type_hash"]
        assert tm["offered_qos_profiles"] == yaml.safe_load(chmeta["offered_qos_profiles"])
        assert t["message_count"] == len(out["log"].get(tm["name"], []))
    out["meta"] = meta
    for topic, times in out["log"].items():
        assert times == sorted(times) or topic == "/diagnostics", f"{path}: {topic}: log time goes back"
        assert min(times) >= YEAR_2001_NS, f"{path}: {topic}: log time {min(times)} ns is in 1970"
    return out


def check_rosbags_reads_the_same(bag: Path, found: dict) -> None:
    """rosbags reads every topic's messages with the same bytes and log times (per topic, same order)."""
    raw: dict[str, list] = defaultdict(list)
    times: dict[str, list] = defaultdict(list)
    with AnyReader([bag], default_typestore=bagio.typestore()) as r:
        for c, t, data in r.messages():
            raw[c.topic].append(bytes(data))
            times[c.topic].append(t)
    for topic, log in found["log"].items():
        if log == sorted(log):  # same order: rosbags reads by log time, ties in file order
            assert times[topic] == log and raw[topic] == found["raw"][topic], topic
        else:  # several publishers (/diagnostics), each with its own data time: same messages
            assert sorted(zip(times[topic], raw[topic])) == sorted(zip(log, found["raw"][topic])), topic


def check_blocks(bag: Path, found: dict, topic: str) -> list:
    """Blocks via bagio (rosbags) equal the mcap_ros2 decoding; log time = stamp for every block."""
    blocks = list(bagio.read_blocks(bag, topic))
    decoded = found["decoded"][topic]
    assert len(blocks) == len(decoded)
    for b, m in zip(blocks, decoded):
        assert np.array_equal(b.data.reshape(-1), np.asarray(m.data, dtype=np.float64))
        assert (b.sequence, b.first_sample_index, tuple(m.channels)) == (m.sequence, m.first_sample_index, b.channels)
    assert found["log"][topic] == found["stamp"][topic] == [b.stamp_ns for b in blocks]
    return blocks


# --------------------------------------------------------------------------- QoS text and hashes

def test_offered_qos_text_is_rosbag2s_and_matches_the_nodes_profiles() -> None:
    from hems_vibration.nodes import common
    from hems_vibration.nodes.graph_logger import topic_qos

    assert bagio.qos_profiles_yaml([bagio.BLOCK_QOS]) == BLOCK_QOS_TEXT
    # the bag's rclpy-free statement of the nodes' profiles is the nodes' profiles
    assert topic_qos(common.block_qos()) == bagio.BLOCK_QOS
    assert topic_qos(common.latched_qos()) == bagio.LATCHED_QOS
    latched = yaml.safe_load(bagio.qos_profiles_yaml([bagio.LATCHED_QOS]))
    assert latched == [bagio.LATCHED_QOS.as_rosbag2()]
    assert (latched[0]["history"], latched[0]["depth"], latched[0]["durability"]) == ("keep_last", 1, "transient_local")


@pytest.mark.parametrize("msgtype", ["hems_vibration_msgs/msg/SignalBlock", "hems_vibration_msgs/msg/CabinLayout",
                                     "diagnostic_msgs/msg/DiagnosticArray", "rosgraph_msgs/msg/Clock",
                                     "std_msgs/msg/String"])
def test_recorded_type_hash_is_rosidls_and_the_rmws(msgtype: str) -> None:
    from hems_vibration.recorder import Recorder

    assert Recorder.type_hash(msgtype) == rosidl_hash(msgtype) == rmw_hash(msgtype)


# --------------------------------------------------------------------------- shipped, synth, import

@pytest.mark.skipif(not SHIPPED, reason="no shipped bags in this checkout")
@pytest.mark.parametrize("path", SHIPPED, ids=[p.name for p in SHIPPED])
def test_shipped_bags(path: Path) -> None:
    found = check_mcap(path)
    ((topic, (schema, meta)),) = found["channels"].items()
    assert schema == bagio.SIGNAL_BLOCK
    assert meta["offered_qos_profiles"] == BLOCK_QOS_TEXT
    blocks = check_blocks(path, found, topic)
    assert len(blocks) == 300 and blocks[0].stamp_ns == bagio.DEFAULT_EPOCH_NS  # 2020-01-01T00:00:00Z
    assert found["meta"]["starting_time"]["nanoseconds_since_epoch"] == bagio.DEFAULT_EPOCH_NS
    check_rosbags_reads_the_same(path, found)


def test_synth_flight_and_import_bags(tmp_path: Path) -> None:
    s = tmp_path / "synth"
    assert main(["synth-flight", "-o", str(s), "--duration", "1", "--sample-rate", "500"]) == 0
    found = check_mcap(next(s.glob("*.mcap")))
    blocks = check_blocks(s, found, "/hems/strut_elongation")
    assert blocks[0].stamp_ns == bagio.DEFAULT_EPOCH_NS  # the documented epoch, not 1970
    check_rosbags_reads_the_same(s, found)
    meta = yaml.safe_load((s / "metadata.yaml").read_text())["rosbag2_bagfile_information"]
    assert meta["ros_distro"] == "jazzy" and meta["version"] == 9

    # import: an absolute time column is the stream start; a relative one starts at the epoch
    rate, n = 1000.0, 400
    x = np.sin(np.arange(n) / 7.0)[:, None] * 1e-4
    for name, t0_ns, want in (("abs", 1_700_000_000_250_000_000, 1_700_000_000_250_000_000),
                              ("rel", 2_000_000_000, bagio.DEFAULT_EPOCH_NS + 2_000_000_000)):
        t_ns = t0_ns + np.arange(n, dtype=np.int64) * 1_000_000
        csv = tmp_path / f"{name}.csv"
        csv.write_text("time_ns,strut1:elongation [m]\n" + "\n".join(f"{t},{float(v)!r}" for t, v in zip(t_ns, x[:, 0])))
        for storage in ("mcap", "sqlite3"):
            out = tmp_path / f"{name}_{storage}"
            assert main(["import", str(csv), "-o", str(out), "--storage", storage]) == 0
            blocks = list(bagio.read_blocks(out))
            assert blocks[0].stamp_ns == want and np.array_equal(np.vstack([b.data for b in blocks]), x)
            if storage == "mcap":
                found = check_mcap(next(out.glob("*.mcap")))
                check_blocks(out, found, "/hems/strut_elongation")
                continue
            # sqlite3 storage: rosbag2's schema table, topic row and stored metadata
            with sqlite3.connect(next(out.glob("*.db3"))) as db:
                assert db.execute("SELECT ros_distro FROM schema").fetchall() == [("jazzy",)]
                ((qos, h),) = db.execute("SELECT offered_qos_profiles, type_description_hash FROM topics").fetchall()
                ((m,),) = db.execute("SELECT metadata FROM metadata").fetchall()
            assert qos == BLOCK_QOS_TEXT and h == rosidl_hash(bagio.SIGNAL_BLOCK)
            assert yaml.safe_load(m)["ros_distro"] == "jazzy"


# --------------------------------------------------------------------------- a fresh graph log

LATCHED_TOPICS = ("/hems/active_layout", "/hems/layout_ranking", "/hems/stream_end")
SINGLE_PUBLISHER = ("/hems/floor_accel", "/hems/hub_loads", "/hems/vi", "/clock")


def test_graph_log(tmp_path: Path) -> None:
    chans = tuple(f"strut{i}:elongation" for i in range(1, 5))
    models = gm.small_models()
    H = pl.strut_response(models, gm.SMALL[0], chans, 25.0)
    E = H @ np.asarray(pl.table5_loads().amplitudes_n)
    t = np.arange(2000) / 1000.0
    x = np.real(E[None, :] * np.exp(2j * np.pi * 25.0 * t)[:, None])
    bag = tmp_path / "struts"
    start = bagio.DEFAULT_EPOCH_NS + 123_456_789
    bagio.write_blocks(bag, "/hems/strut_elongation", split_record(x, chans, ("m",) * 4, 1000.0, 500,
                                                                   stream_start_ns=start))
    params = tmp_path / "params.yaml"
    params.write_text("\n".join([
        "/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
        "    advisor_window_s: 1.0", "    block_s: 0.5", '    source: "strut_bag"', f'    bag_path: "{bag}"']) + "\n")
    rec, graph_json = tmp_path / "rec", tmp_path / "graph.json"
    res = subprocess.run([str(BIN / "hems-vibration"), "graph", "--config", str(params), "--record-dir", str(rec),
                          "--json", str(graph_json)], capture_output=True, text=True, timeout=180)
    assert res.returncode == 0, res.stdout + res.stderr
    (log,) = [p for p in rec.iterdir() if (p / "metadata.yaml").exists()]
    found = check_mcap(next(log.glob("*.mcap")))
    check_rosbags_reads_the_same(log, found)

    # every topic: the type hash also equals the RMW's; QoS as the nodes offer it, one profile per publisher
    from hems_vibration.nodes.graph_logger import declared_qos, topic_qos

    for topic, (schema, meta) in found["channels"].items():
        assert meta["topic_type_hash"] == rmw_hash(schema), topic
        profiles = yaml.safe_load(meta["offered_qos_profiles"])
        dec = declared_qos(topic)
        if dec is not None:
            want = topic_qos(dec).as_rosbag2()
            assert all(p == want for p in profiles), (topic, profiles)
    for topic in LATCHED_TOPICS:
        (p, *more) = yaml.safe_load(found["channels"][topic][1]["offered_qos_profiles"])
        assert (p["durability"], p["history"], p["depth"]) == ("transient_local", "keep_last", 1), topic
    for topic in ("/hems/floor_accel", "/hems/vi"):
        (p,) = yaml.safe_load(found["channels"][topic][1]["offered_qos_profiles"])
        assert (p["durability"], p["history"], p["reliability"]) == ("volatile", "keep_all", "reliable")

    # time base: log time = header stamp for every stamped message; the log starts at the source's start
    for topic, stamps in found["stamp"].items():
        for lt, st in zip(found["log"][topic], stamps):
            # stamp 0 = unset (a node that had seen no data yet): placed in the data's span, below
            assert not st or lt == st, (topic, lt, st)
    for topic in SINGLE_PUBLISHER:
        assert found["log"][topic] == sorted(found["log"][topic]) and found["log"][topic]
    assert min(min(v) for v in found["log"].values()) == start
    assert found["meta"]["starting_time"]["nanoseconds_since_epoch"] == start
    floor = check_blocks(log, found, "/hems/floor_accel")
    assert floor[0].stamp_ns == start and [b.sequence for b in floor] == list(range(4))
    # unstamped messages (acknowledgements, the stream's end) sit inside the data's time span
    last = max(max(v) for v in found["log"].values())
    for topic in ("/hems/ack", "/hems/stream_end"):
        assert all(start <= lt <= last for lt in found["log"][topic]) and found["log"][topic], topic
    for topic, stamps in found["stamp"].items():
        assert all(start <= lt <= last for lt, st in zip(found["log"][topic], stamps) if st == 0), topic
    # a block in the log is the block published: the floor decoded by both readers is the replay's input
    assert [from_msg(m).sequence for m in found["decoded"]["/hems/floor_accel"]] == [b.sequence for b in floor]
    # replay of the log (its floor topic, read in log-time order) gives the graph's own numbers
    floor_params = tmp_path / "floor.yaml"
    floor_params.write_text(params.read_text().replace('source: "strut_bag"', 'source: "floor_bag"'))
    out = tmp_path / "replay.json"
    assert main(["replay", str(log), "--topic", "/hems/floor_accel", "--config", str(floor_params),
                 "--json", str(out), "--no-progress"]) == 0
    got, ref = json.loads(out.read_text()), json.loads(graph_json.read_text())
    assert math.isclose(got["final_vi"]["vi"], ref["final_vi"]["vi"], rel_tol=1e-12)
    for a, b in zip(got["ratings"], ref["ratings"], strict=True):
        assert a["subject_id"] == b["subject_id"] and math.isclose(a["aw"], b["aw"], rel_tol=1e-12)
