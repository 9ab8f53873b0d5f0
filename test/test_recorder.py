"""MCAP graph log: recorder core (no ROS) and the GraphLogger node in its own process.

Every bag is read back twice, with rosbags ``AnyReader`` and with the ``mcap``
reader + ``mcap_ros2`` decoder (the decoders Foxglove-like tools use), and the
message count per topic is compared with what the publisher process published.
"""

from __future__ import annotations

import json
import signal
import threading
import time
from collections import Counter
from pathlib import Path

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory
from rosbags.highlevel import AnyReader

from hems_vibration import bagio
from hems_vibration.errors import InputError
from hems_vibration.bagio import TopicQos
from hems_vibration.recorder import Recorder, RecorderError, message_counts
from hems_vibration.signal_block import Block, from_msg, to_bag_msg

PROCS = Path(__file__).parent / "procs"
LOGGER = ["-m", "hems_vibration.nodes.graph_logger"]
VI = "hems_vibration_msgs/msg/VibrationIndex"


def read_rosbags(bag: Path) -> tuple[Counter, dict[str, list]]:
    """Counts per topic from messages actually read, metadata counts checked equal; messages."""
    counts: Counter = Counter()
    msgs: dict[str, list] = {}
    with AnyReader([bag], default_typestore=bagio.typestore()) as reader:
        meta = {c.topic: c.msgcount for c in reader.connections}
        for conn, _t, raw in reader.messages():
            counts[conn.topic] += 1
            msgs.setdefault(conn.topic, []).append(reader.deserialize(raw, conn.msgtype))
    assert {t: n for t, n in meta.items() if n} == dict(counts)
    return counts, msgs


def read_mcap(bag: Path) -> tuple[Counter, dict[str, list]]:
    (mcap_file,) = bag.glob("*.mcap")
    counts: Counter = Counter()
    msgs: dict[str, list] = {}
    with open(mcap_file, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()
        assert summary is not None, f"{mcap_file}: no summary (incomplete file)"
        for _schema, channel, _msg, decoded in reader.iter_decoded_messages():
            counts[channel.topic] += 1
            msgs.setdefault(channel.topic, []).append(decoded)
    return counts, msgs


def bag_sequences_rosbags(bag: Path, topic: str = "/hems/floor_accel") -> list[int]:
    return [from_msg(m).sequence for m in read_rosbags(bag)[1].get(topic, [])]


def wait_counts(proc, expected: dict[str, int], timeout: float = 30.0) -> None:
    """Wait until a ``STATUS`` line of the logger shows at least ``expected`` per topic."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        for line in list(proc.lines):
            if line.startswith("STATUS "):
                counts = json.loads(line[len("STATUS "):])
                if all(counts.get(t, 0) >= n for t, n in expected.items()):
                    return
        time.sleep(0.1)
    raise AssertionError(f"logger never reported {expected}:\n{proc.output()}")


def logger_result(proc) -> dict:
    return json.loads(proc.wait_for(r"^RECORDED (.*)$", 30).group(1))


# --- recorder core, in process ----------------------------------------------------------

def _vi_raw(i: int) -> bytes:
    st = bagio.typestore()
    T = st.types
    msg = T[VI](header=T["std_msgs/msg/Header"](stamp=T["builtin_interfaces/msg/Time"](sec=i, nanosec=0),
                                                 frame_id=""),
                layout_id="L1", cost_id="equal", vi=float(i), subject_ids=["a"], aw=np.array([0.5]),
                cost=np.array([1.0]), missing_subject_ids=[])
    return bytes(st.serialize_cdr(msg, VI))


def _block_raw(seq: int, samples: int = 100) -> bytes:
    st = bagio.typestore()
    b = Block(np.full((samples, 2), float(seq)), ("1L.z", "3L.z"), ("m/s^2",) * 2, 1000.0,
              first_sample_index=seq * samples, sequence=seq)
    return bytes(st.serialize_cdr(to_bag_msg(b, st), bagio.SIGNAL_BLOCK))


def test_recorder_writes_raw_cdr_readable_by_both_readers(tmp_path: Path) -> None:
    with Recorder(tmp_path / "log") as rec:
        rec.add_topic("/hems/vi", VI)
        rec.add_topic("/hems/floor_accel", bagio.SIGNAL_BLOCK)
        rec.add_topic("/hems/active_layout", "hems_vibration_msgs/msg/CabinLayout", TopicQos(transient_local=True))
        rec.add_topic("/hems/vi", VI)  # same topic and type again: no-op
        for i in range(7):
            rec.write("/hems/vi", _vi_raw(i), (i + 1) * 10**9)
        for i in range(5):
            rec.write("/hems/floor_accel", _block_raw(i), (i + 1) * 10**9)
        assert not (tmp_path / "log").exists()  # still being written: only log.partial
        assert (tmp_path / "log.partial").is_dir()
    assert rec.counts == {"/hems/vi": 7, "/hems/floor_accel": 5, "/hems/active_layout": 0}
    bag = tmp_path / "log"
    assert rec.bag_paths == [bag] and not (tmp_path / "log.partial").exists()
    c1, m1 = read_rosbags(bag)
    c2, m2 = read_mcap(bag)
    assert c1 == c2 == Counter({"/hems/vi": 7, "/hems/floor_accel": 5})
    assert [m.vi for m in m1["/hems/vi"]] == [m.vi for m in m2["/hems/vi"]] == [float(i) for i in range(7)]
    assert [int(m.data[0]) for m in m2["/hems/floor_accel"]] == list(range(5))
    meta = (bag / "metadata.yaml").read_text()
    assert "transient_local" in meta  # offered QoS kept for ros2 bag play
    with AnyReader([bag], default_typestore=bagio.typestore()) as reader:
        assert {c.topic: c.msgtype for c in reader.connections}["/hems/active_layout"] == \
            "hems_vibration_msgs/msg/CabinLayout"


@pytest.mark.parametrize("start_ns", [bagio.DEFAULT_EPOCH_NS, 0])
def test_log_many_gives_the_log_times_of_log(tmp_path: Path, start_ns: int) -> None:
    # the graph log writes a plot batch's points with their known stamps; the log times (and
    # the time base: held unstamped messages, zero = unset in absolute time) must be log()'s
    from hems_vibration.nodes.plot_pub import points_cdr

    stamps = [start_ns, start_ns + 5, 0, start_ns + 7, start_ns + 3]
    pts = points_cdr(np.array(stamps), np.arange(15.0).reshape(5, 3), "base_link")
    times = {}
    for how in ("log", "log_many"):
        with Recorder(tmp_path / how) as rec:
            rec.add_topic("/hems/ack", "std_msgs/msg/String")
            rec.add_topic("/p", "geometry_msgs/msg/Vector3Stamped")
            rec.log("/hems/ack", b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00", 1)  # unstamped: held
            for chunk in (slice(0, 1), slice(1, 5)):  # the first sets the time base
                if how == "log":
                    for raw in pts[chunk]:
                        rec.log("/p", raw, 99)
                else:
                    rec.log_many("/p", pts[chunk], stamps[chunk], 99)
        assert rec.counts == {"/hems/ack": 1, "/p": 5}
        with AnyReader([tmp_path / how]) as reader:
            times[how] = [(c.topic, t) for c, t, _raw in reader.messages()]
    assert times["log_many"] == times["log"]
    # (read back in time order) absolute time: the zero stamp is "unset", logged at the latest data time
    assert [t for topic, t in times["log"] if topic == "/p"] == sorted(
        [start_ns, start_ns + 5, start_ns + 5, start_ns + 7, start_ns + 3] if start_ns else stamps)
    with Recorder(tmp_path / "bad") as rec:
        rec.add_topic("/p", "geometry_msgs/msg/Vector3Stamped")
        with pytest.raises(ValueError, match="2 messages but 1 stamps for '/p'"):
            rec.log_many("/p", pts[:2], stamps[:1], 0)


def test_received_time_is_used_only_before_the_time_base_is_known(tmp_path: Path) -> None:
    # the graph logger reads the node clock only while time_base_known is False: log() must not
    # use a message's received_ns after that (the logger passes 0 then)
    from hems_vibration.nodes.plot_pub import points_cdr

    ack = b"\x00\x01\x00\x00\x02\x00\x00\x00a\x00"
    with Recorder(tmp_path / "held") as rec:   # nothing stamped ever: written at the received times
        rec.add_topic("/hems/ack", "std_msgs/msg/String")
        rec.log("/hems/ack", ack, 1234)
        assert not rec.time_base_known
    with AnyReader([tmp_path / "held"]) as reader:
        assert [t for _c, t, _raw in reader.messages()] == [1234]
    start = 1_700_000_000 * 10**9
    with Recorder(tmp_path / "known") as rec:
        rec.add_topic("/hems/ack", "std_msgs/msg/String")
        rec.add_topic("/p", "geometry_msgs/msg/Vector3Stamped")
        rec.log("/p", points_cdr([start], np.zeros((1, 3)), "base_link")[0], 5)
        assert rec.time_base_known
        rec.log("/hems/ack", ack, 0)   # unstamped: the latest data time, whatever was received
    with AnyReader([tmp_path / "known"]) as reader:
        assert [t for _c, t, _raw in reader.messages()] == [start, start]


def _same_files(a: Path, b: Path) -> None:
    """Two bag directories hold the same files, byte for byte."""
    names = sorted(p.name for p in a.iterdir())
    assert names == sorted(p.name for p in b.iterdir()) and names
    for n in names:
        assert (a / n).read_bytes() == (b / n).read_bytes(), n


def _points(n: int, start_ns: int, seed: int) -> tuple[list[int], list[bytes]]:
    from hems_vibration.nodes.plot_pub import points_cdr

    stamps = (start_ns + np.arange(n) * 1_000_000).tolist()
    return stamps, points_cdr(np.array(stamps), np.random.default_rng(seed).normal(size=(n, 3)), "base_link")


def test_write_many_writes_what_write_would_byte_for_byte(tmp_path: Path) -> None:
    """Batches on three channels, over several 1 MB chunks (boundaries inside batches), with times out
    of order and an empty batch: the bag equals the one written message by message."""
    batches = []
    for k in range(60):
        stamps, raws = _points(5 + 97 * (k % 5), bagio.DEFAULT_EPOCH_NS + k * 10**9, k)
        if k == 7:
            stamps = stamps[::-1]
        if k == 11:
            stamps, raws = [], []
        batches.append((k % 3, stamps, raws if k % 4 else [_block_raw(k, 20)] * len(raws)))
    for how in ("one_by_one", "many"):
        with bagio.open_writer(tmp_path / how / "bag") as w:
            conns = [bagio.add_connection(w, f"/p{i}", "geometry_msgs/msg/Vector3Stamped") for i in range(3)]
            for c, stamps, raws in batches:
                if how == "many":
                    bagio.write_many(w, conns[c], stamps, raws)
                else:
                    for t, raw in zip(stamps, raws):
                        w.write(conns[c], t, raw)
    assert (tmp_path / "many" / "bag" / "bag.mcap").stat().st_size > 2 * 2**20   # three chunks
    _same_files(tmp_path / "one_by_one" / "bag", tmp_path / "many" / "bag")
    with pytest.raises(ValueError, match="2 timestamps for 1 messages"):
        with bagio.open_writer(tmp_path / "bad") as w:
            bagio.write_many(w, bagio.add_connection(w, "/p", VI), [1, 2], [b""])


@pytest.mark.parametrize("split", [{}, {"split_bytes": 15_000}, {"split_seconds": 2.2}])
def test_log_many_writes_the_bags_of_log(tmp_path: Path, split: dict, monkeypatch: pytest.MonkeyPatch) -> None:
    """Batches of plot points through log_many, and the same points through log: the same parts, byte for
    byte, whether a batch goes in whole or (a part boundary inside it) point by point."""
    whole = []
    fits = Recorder._fits
    monkeypatch.setattr(Recorder, "_fits", lambda self, raws, stamps: whole.append(fits(self, raws, stamps))
                        or whole[-1])
    for how in ("log", "log_many"):
        with Recorder(tmp_path / how / "rec", **split) as rec:
            rec.add_topic("/p", "geometry_msgs/msg/Vector3Stamped")
            rec.add_topic("/vi", VI)
            for k in range(12):
                stamps, raws = _points(40 + 30 * (k % 3), bagio.DEFAULT_EPOCH_NS + k * 10**9 // 2, k)
                rec.log("/vi", _vi_raw(1_577_836_800 + k), 0)
                if how == "log":
                    for raw in raws:
                        rec.log("/p", raw, 0)
                else:
                    rec.log_many("/p", raws, stamps, 0)
        parts = [b.name for b in rec.bag_paths]
    assert len(parts) == (4 if "split_seconds" in split else 3 if split else 1)
    # batches written whole; with split_bytes two with a part boundary inside, point by point
    assert whole.count(False) == (2 if "split_bytes" in split else 0) and any(whole)
    assert sorted(p.name for p in (tmp_path / "log").iterdir()) == parts
    for part in parts:
        _same_files(tmp_path / "log" / part, tmp_path / "log_many" / part)


def test_recorder_rejects_misuse(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "log")
    with pytest.raises(InputError, match="unknown"):
        rec.add_topic("/x", "no_pkg/msg/Nothing")
    rec.add_topic("/x", VI)
    with pytest.raises(InputError, match="already recorded"):
        rec.add_topic("/x", bagio.SIGNAL_BLOCK)
    with pytest.raises(RecorderError, match="not added"):
        rec.write("/y", b"", 0)
    rec.close()
    assert rec.close() == [tmp_path / "log"]  # idempotent
    with pytest.raises(RecorderError, match="closed"):
        rec.write("/x", _vi_raw(0), 0)
    with pytest.raises(InputError, match="split_bytes"):
        Recorder(tmp_path / "other", split_bytes=0)


def test_recorder_split_by_size_and_time(tmp_path: Path) -> None:
    one = len(_block_raw(0))
    with Recorder(tmp_path / "size", split_bytes=3 * one) as rec:
        rec.add_topic("/b", bagio.SIGNAL_BLOCK)
        for i in range(10):
            rec.write("/b", _block_raw(i), i * 10**8)
    bags = rec.bag_paths
    assert [b.name for b in bags] == ["size_000", "size_001", "size_002", "size_003"]
    seqs = [bag_sequences_rosbags(b, "/b") for b in bags]
    assert seqs == [[0, 1, 2], [3, 4, 5], [6, 7, 8], [9]]
    assert message_counts(bags) == {"/b": 10}
    with pytest.raises(InputError, match="size_009"):
        message_counts([tmp_path / "size_009"])
    for b in bags:
        assert read_mcap(b)[0] == read_rosbags(b)[0]

    with Recorder(tmp_path / "time", split_seconds=2.0) as rec:
        rec.add_topic("/vi", VI)
        for i in range(5):  # stamps 0, 1, ..., 4 s -> [0, 1], [2, 3], [4]
            rec.write("/vi", _vi_raw(i), i * 10**9)
    assert [[m.vi for m in read_rosbags(b)[1]["/vi"]] for b in rec.bag_paths] == [[0, 1], [2, 3], [4]]


def test_interrupted_split_is_never_reported_complete(tmp_path: Path, monkeypatch) -> None:
    # an asynchronous KeyboardInterrupt inside finishing a part (seen with rclpy's SIGINT chain)
    real = bagio._rename_bag
    calls = {"n": 0}

    def flaky(partial: Path, path: Path) -> None:
        calls["n"] += 1
        if calls["n"] == 2:
            raise KeyboardInterrupt
        real(partial, path)

    monkeypatch.setattr(bagio, "_rename_bag", flaky)
    rec = Recorder(tmp_path / "log", split_bytes=2 * len(_block_raw(0)))
    rec.add_topic("/b", bagio.SIGNAL_BLOCK)
    for i in range(4):
        rec.write("/b", _block_raw(i), i)
    with pytest.raises(KeyboardInterrupt):
        rec.write("/b", _block_raw(4), 4)  # second part full: finishing it is interrupted
    with pytest.raises(RecorderError, match="no open bag"):
        rec.write("/b", _block_raw(5), 5)
    assert rec.close() == [tmp_path / "log_000"]
    assert not (tmp_path / "log_001").exists() and (tmp_path / "log_001.partial").is_dir()
    assert bag_sequences_rosbags(tmp_path / "log_000", "/b") == [0, 1]


def test_recorder_is_thread_safe(tmp_path: Path) -> None:
    rec = Recorder(tmp_path / "log", split_bytes=50 * len(_block_raw(0)))
    for t in range(4):
        rec.add_topic(f"/t{t}", bagio.SIGNAL_BLOCK)
    raw = [_block_raw(i) for i in range(100)]

    def work(t: int) -> None:
        for i in range(100):
            rec.write(f"/t{t}", raw[i], i * 10**6)

    threads = [threading.Thread(target=work, args=(t,)) for t in range(4)]
    for th in threads:
        th.start()
    for th in threads:
        th.join()
    bags = rec.close()
    assert len(bags) == 8
    total: Counter = Counter()
    per_topic: dict[str, list[int]] = {}
    for b in bags:
        c, msgs = read_rosbags(b)
        total += c
        for topic, ms in msgs.items():
            per_topic.setdefault(topic, []).extend(from_msg(m).sequence for m in ms)
    assert total == Counter({f"/t{t}": 100 for t in range(4)})
    assert all(seqs == list(range(100)) for seqs in per_topic.values())


# --- GraphLogger node + publisher process -------------------------------------------------

@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_graph_log_holds_every_topic_with_published_counts(ros_procs, tmp_path: Path, sig: int) -> None:
    logger = ros_procs.python("logger", *LOGGER, "--output-dir", str(tmp_path), "--bag-name", "graph",
                              "--status-period", "0.2", ready="READY")
    pub = ros_procs.python("pub", PROCS / "rec_pub.py", "finite", "40", "25", "12", ready="READY")
    expected = json.loads(pub.wait_for(r"^DONE (.*)$", 60).group(1))
    # every message acknowledged by the logger's reader; wait until the callbacks wrote them
    wait_counts(logger, expected)
    assert logger.stop(20, sig=sig) == 0
    result = logger_result(logger)
    bag = tmp_path / "graph"
    assert result["bags"] == [str(bag)]
    c_rosbags, msgs = read_rosbags(bag)
    c_mcap, mmsgs = read_mcap(bag)
    for counts in (c_rosbags, c_mcap, Counter(result["counts"])):
        assert {t: counts[t] for t in expected} == expected
    assert [from_msg(m).sequence for m in msgs["/hems/floor_accel"]] == list(range(40))
    assert [m.header.stamp.sec for m in mmsgs["/hems/vi"]] == list(range(25))
    assert mmsgs["/hems/active_layout"][0].locations == ["1L", "3L-3R"]  # latched, received late
    assert mmsgs["/diagnostics"][-1].status[0].hardware_id == "pilot1"


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
def test_graph_log_stopped_midstream_is_complete_to_last_block(ros_procs, tmp_path: Path, sig: int) -> None:
    split = 8 * len(_block_raw(0, samples=50))  # rec_pub blocks: 50 samples x 3 channels, ~same size
    logger = ros_procs.python("logger", *LOGGER, "--output-dir", str(tmp_path), "--bag-name", "live",
                              "--topics", "/hems/floor_accel", "--split-bytes", str(split),
                              "--status-period", "0.1", ready="READY")
    ros_procs.python("pub", PROCS / "rec_pub.py", "stream", "0", "0", "0", ready="READY")
    logger.wait_for(r'^STATUS \{"/hems/floor_accel": (\d{2,})\}', 60)
    assert logger.stop(20, sig=sig) == 0  # the publisher keeps publishing while the logger stops
    result = logger_result(logger)
    n = result["counts"]["/hems/floor_accel"]
    bags = [Path(b) for b in result["bags"]]
    assert n >= 10 and len(bags) >= 2
    seqs: list[int] = []
    for b in bags:
        assert b.is_dir() and not Path(str(b) + ".partial").exists()
        seqs += bag_sequences_rosbags(b)
        assert read_mcap(b)[0] == read_rosbags(b)[0]
    assert seqs == list(range(n))  # every block written is in a readable bag, none missing


def test_graph_log_after_sigkill_leaves_nothing_that_looks_valid(ros_procs, tmp_path: Path) -> None:
    logger = ros_procs.python("logger", *LOGGER, "--output-dir", str(tmp_path), "--bag-name", "killed",
                              "--topics", "/hems/floor_accel", "--status-period", "0.1", ready="READY")
    ros_procs.python("pub", PROCS / "rec_pub.py", "stream", "0", "0", "0", ready="READY")
    logger.wait_for(r'^STATUS \{"/hems/floor_accel": [1-9]', 60)
    logger.stop(5, sig=signal.SIGKILL)
    assert not (tmp_path / "killed").exists()
    partial = tmp_path / "killed.partial"
    assert partial.is_dir() and not (partial / "metadata.yaml").exists()
    with pytest.raises(InputError):
        bagio.topics(partial)
