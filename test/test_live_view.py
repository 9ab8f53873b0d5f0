"""live_view: the graph's topics over the Foxglove WebSocket protocol, and the shipped Foxglove layout.

* A real WebSocket client (test/foxglove_client.py) on the composed graph's live
  view receives VI, ratings, the ranking and the plottable series; each payload
  is byte for byte a message of the run's MCAP log, and decodes (with the
  advertised schema, through mcap_ros2, not the typestore that wrote it) to the
  values the log decodes to.
* A client that subscribes and then never reads (4 KiB receive buffer, 536-byte
  segments: little kernel buffering) does not stop the graph (it
  ends with its results and a complete log) and the live view reports the
  client as dropping (stdout line, ``live view`` status on /diagnostics).
* config/foxglove/hems_live.json parses and every topic and message path it
  uses exists in a recorded graph log.
"""

from __future__ import annotations

import json
import math
import re
import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).parent))
from foxglove_client import FoxgloveClient  # noqa: E402

from hems_vibration import bagio  # noqa: E402
from hems_vibration.live_bridge import (BridgeStats, bridge_status, ros2msg_schema,  # noqa: E402
                                         select_topics)

HERE = Path(__file__).parent
REPO = HERE.parent
BIN = Path(sys.executable).parent
LAYOUT = REPO / "config" / "foxglove" / "hems_live.json"
SUBJECTS = ("pilot1", "crew1", "patient")  # test/graph_models.py small_models
LISTENING = r"hems_vibration live_view listening ws://127\.0\.0\.1:(\d+)"


def write_params(tmp: Path, duration_s: float, pacing: str) -> Path:
    p = tmp / "params.yaml"
    p.write_text("\n".join([
        "/**:", "  ros__parameters:", f"    models: {HERE / 'graph_models.py'}:small_models",
        "    advisor_window_s: 1.0", "    block_s: 0.5", "    source: model", f"    duration_s: {duration_s}",
        "vehicle:", "  ros__parameters:", f"    pacing: {pacing}"]) + "\n")
    return p


def log_messages(rec: Path) -> dict[str, list[bytes]]:
    """Raw CDR payloads per topic of the one MCAP log under ``rec`` (mcap's own reader)."""
    from mcap.reader import make_reader

    (mcap_file,) = rec.glob("*/*.mcap")
    out: dict[str, list[bytes]] = {}
    with open(mcap_file, "rb") as fh:
        for _schema, channel, message in make_reader(fh).iter_messages():
            out.setdefault(channel.topic, []).append(bytes(message.data))
    return out


def decode_log(topic: str, payloads: list[bytes], types: dict[str, str]) -> list:
    """The log's messages decoded by the project's typestore (what wrote the log's schemas)."""
    ts = bagio.typestore()
    return [ts.deserialize_cdr(p, types[topic]) for p in payloads]


def log_types(rec: Path) -> dict[str, str]:
    from mcap.reader import make_reader

    (mcap_file,) = rec.glob("*/*.mcap")
    with open(mcap_file, "rb") as fh:
        summary = make_reader(fh).get_summary()
    assert summary is not None
    return {c.topic: summary.schemas[c.schema_id].name for c in summary.channels.values()}


def assert_same_message(live: object, logged: object, where: str) -> None:
    """Every field of ``logged`` (rosbags dataclass) equals that of ``live`` (mcap_ros2 object), NaN = NaN."""
    import dataclasses

    import numpy as np

    if dataclasses.is_dataclass(logged):
        for f in dataclasses.fields(logged):
            if f.name != "__msgtype__":
                assert_same_message(getattr(live, f.name), getattr(logged, f.name), f"{where}.{f.name}")
    elif isinstance(logged, (list, tuple, np.ndarray)) and not isinstance(logged, (str, bytes)):
        assert len(live) == len(logged), where
        for i, (a, b) in enumerate(zip(live, logged)):
            assert_same_message(a, b, f"{where}[{i}]")
    elif isinstance(logged, float) or isinstance(logged, np.floating):
        assert float(live) == float(logged) or (math.isnan(float(live)) and math.isnan(float(logged))), where
    else:
        assert live == logged, (where, live, logged)


# ---------------------------------------------------------------------------------------------- core, no ROS
def test_select_topics_namespace_and_exclusions() -> None:
    graph = [("/hems/vi", ["hems_vibration_msgs/msg/VibrationIndex"]),
             ("/hems/floor_accel", ["hems_vibration_msgs/msg/SignalBlock"]),
             ("/hems/ack", ["std_msgs/msg/String"]),
             ("/hems/_hidden", ["std_msgs/msg/String"]),
             ("/heli2/hems/vi", ["hems_vibration_msgs/msg/VibrationIndex"]),
             ("/diagnostics", ["diagnostic_msgs/msg/DiagnosticArray"]),
             ("/rosout", ["rcl_interfaces/msg/Log"])]
    got = select_topics(graph, "/hems/", extra=("/diagnostics",), exclude_topics=("/hems/ack",),
                        exclude_types=("hems_vibration_msgs/msg/SignalBlock",))
    assert got == {"/hems/vi": "hems_vibration_msgs/msg/VibrationIndex",
                   "/diagnostics": "diagnostic_msgs/msg/DiagnosticArray"}
    assert set(select_topics(graph, "/heli2/hems/")) == {"/heli2/hems/vi"}


def test_bridge_status_reports_drops() -> None:
    base = dict(received=10, forwarded=10, dropped=0, dropped_by_topic=(), clients=1, slow_clients=(),
                outbox_full_reports=0, queue_size=8, client_backlog=4)
    assert bridge_status(BridgeStats(**base), "ws://x", 3).level == 0
    st = bridge_status(BridgeStats(**{**base, "outbox_full_reports": 1, "slow_clients": ("127.0.0.1:5",)}), "ws://x", 3)
    assert st.level == 1 and "127.0.0.1:5" in st.message and st.value("slow_clients") == "127.0.0.1:5"


def test_bridge_serves_cdr_decodable_with_advertised_schema() -> None:
    # in-process: the bridge's bytes reach a client untouched and its schema decodes them
    from rclpy.serialization import serialize_message

    from hems_vibration.live_bridge import FoxgloveBridge
    from hems_vibration_msgs.msg import VibrationIndex

    b = FoxgloveBridge(port=0)
    port = b.start()
    try:
        b.add_topic("/hems/vi", "hems_vibration_msgs/msg/VibrationIndex")
        b.add_topic("/hems/active_layout", "hems_vibration_msgs/msg/CabinLayout", latched=True)
        from hems_vibration_msgs.msg import CabinLayout

        b.offer("/hems/active_layout", serialize_message(CabinLayout(layout_id="L7")))  # before any client
        c = FoxgloveClient(port)
        assert c.pump(lambda c: len(c.topics) == 2 and b.stats().clients == 1, 20)
        msgs = [VibrationIndex(vi=0.1 * k, layout_id="L1", subject_ids=["a", "b"], aw=[0.01 * k, 0.5], cost=[1., 2.])
                for k in range(1, 6)]
        for k, m in enumerate(msgs):
            m.header.stamp.sec, m.header.stamp.nanosec = 1_577_836_800 + k, 250_000_000
        raw = [serialize_message(m) for m in msgs]
        # subscribed once the server says so: has_sinks
        assert c.pump(lambda c: b._channels["/hems/vi"].has_sinks(), 20)
        for r in raw:
            b.offer("/hems/vi", r)
        assert c.pump(lambda c: len(c.messages.get("/hems/vi", [])) == 5 and "/hems/active_layout" in c.messages, 20)
        assert [p for _t, p in c.messages["/hems/vi"]] == raw
        # log time = the header stamp (data time), as in the MCAP log of a graph on sim time
        assert [t for t, _p in c.messages["/hems/vi"]] == [(1_577_836_800 + k) * 10**9 + 250_000_000
                                                          for k in range(5)]
        got = [c.decode("/hems/vi", p) for _t, p in c.messages["/hems/vi"]]
        assert [g.vi for g in got] == [m.vi for m in msgs] and list(got[2].aw) == [0.03, 0.5]
        assert c.decode("/hems/active_layout", c.messages["/hems/active_layout"][0][1]).layout_id == "L7"
        assert c.server_info is not None and b.stats().forwarded >= 6
        c.close()
    finally:
        b.close()
    assert b"MSG: builtin_interfaces/Time" in ros2msg_schema("hems_vibration_msgs/msg/VibrationIndex")


def test_bridge_queue_drops_oldest_and_counts() -> None:
    # the sender held up (a slow SDK): offers never block, the oldest are dropped and counted
    import threading

    from rclpy.serialization import serialize_message

    from hems_vibration.live_bridge import FoxgloveBridge
    from hems_vibration_msgs.msg import VibrationIndex

    release = threading.Event()
    b = FoxgloveBridge(port=0, queue_size=2)
    send_loop = b._send_loop
    b._send_loop = lambda: (release.wait(), send_loop())  # type: ignore[method-assign]
    port = b.start()
    try:
        b.add_topic("/hems/vi", "hems_vibration_msgs/msg/VibrationIndex")
        c = FoxgloveClient(port)
        assert c.pump(lambda c: b.has_subscribers("/hems/vi"), 20)
        raw = [serialize_message(VibrationIndex(vi=float(k))) for k in range(5)]
        for r in raw:
            b.offer("/hems/vi", r)
        st = b.stats()
        assert (st.received, st.dropped, st.dropped_by_topic) == (5, 3, (("/hems/vi", 3),)) and st.dropping
        release.set()
        assert c.pump(lambda c: len(c.messages.get("/hems/vi", [])) == 2, 20)
        assert [p for _t, p in c.messages["/hems/vi"]] == raw[3:]  # the newest two
        c.close()
    finally:
        release.set()
        b.close()


def test_live_view_bad_bind_is_a_named_error(tmp_path: Path) -> None:
    # a port in use and a host that is not an address: exit 2, one line naming the value
    import socket
    import subprocess

    with socket.socket() as busy:
        busy.bind(("127.0.0.1", 0))
        busy.listen()
        port = busy.getsockname()[1]
        for extra, want in ((["-p", f"port:={port}"], f"cannot listen on 127.0.0.1:{port}"),
                            (["-p", "host:=localhost"], "host 'localhost' is not an IP address")):
            res = subprocess.run([str(BIN / "live_view_node"), "--ros-args", *extra], capture_output=True, text=True,
                                 timeout=120)
            assert res.returncode == 2 and want in res.stderr, res.stdout + res.stderr


# ---------------------------------------------------------------------------------------------- real processes
def test_graph_live_view_equals_log_and_layout_matches(ros_procs, tmp_path: Path) -> None:
    # the demo graph (the layout's subjects) on the shipped bag, fast pacing, in one process
    rec = tmp_path / "rec"
    g = ros_procs.start("graph", [str(BIN / "hems-vibration"), "graph", "--record-dir", str(rec),
                                  "--live-view", "0", "--json", str(tmp_path / "g.json")])
    port = int(g.wait_for(LISTENING, 90).group(1))
    # the WebSocket server listens on 127.0.0.1 only (the process's TCP sockets, from /proc)
    from test_loopback_sockets import inet_sockets_by_inode, socket_inodes

    table = inet_sockets_by_inode()
    tcp = [table[i] for i in socket_inodes(g.popen.pid) if i in table and table[i][0].startswith("tcp")]
    assert any(t[2] == port for t in tcp) and all(t[1] == "127.0.0.1" for t in tcp), tcp
    c = FoxgloveClient(port)
    c.pump(lambda c: c.closed or g.popen.poll() is not None, 120)
    assert g.wait(60) == 0, g.output()
    c.close()
    log, types = log_messages(rec), log_types(rec)
    wanted = ["/hems/vi", "/hems/subjects/patient/rating", "/hems/layout_ranking", "/hems/active_layout"]
    series = sorted(t for t in log if "/plot/" in t or "/floor_plot/" in t)
    # the log holds every point of every series: 30 s of data, 100 Hz waveforms, 10 Hz metrics
    # (a log taking one message per wait once kept 125 of 3000)
    assert len(series) == 6 * 3 + 8, series
    for t in series:
        assert len(log[t]) == (300 if t.endswith(("/plot/aw", "/plot/running_rms")) else 3000), (t, len(log[t]))
    wanted.append(next(t for t in series if t.endswith("/plot/aw")))
    for topic in wanted:
        got = [p for _t, p in c.messages.get(topic, [])]
        assert got, f"no {topic} over the WebSocket (advertised: {sorted(c.topics)})"
        assert set(got) <= set(log[topic]), f"{topic}: a live message that is not in the log"
        live = [c.decode(topic, p) for p in got]
        ref = {p: m for p, m in zip(log[topic], decode_log(topic, log[topic], types))}
        for p, m in zip(got, live):
            assert_same_message(m, ref[p], topic)
    # the VIs seen live are those of the run: the final VI (--json) is the log's last
    final = json.loads((tmp_path / "g.json").read_text())["final_vi"]["vi"]
    assert decode_log("/hems/vi", log["/hems/vi"], types)[-1].vi == pytest.approx(final, rel=1e-12)
    assert len(c.messages["/hems/vi"]) >= 2
    assert_layout_matches_log(json.loads(LAYOUT.read_text()), log, types)


def test_stalled_client_does_not_stop_the_graph_and_is_reported(ros_procs, tmp_path: Path) -> None:
    # real-time pacing: the graph does not wait for the live view (nor should it), and a fast
    # run of these 10 s was over in 1.6 s on CI, before the live view had seen its topics
    params = write_params(tmp_path, 10.0, "realtime")
    rec = tmp_path / "rec"
    # a small outbox (64 messages; the SDK's control queue has the same size: much smaller and
    # advertising a round of new channels would overflow it and disconnect the client)
    lv = ros_procs.start("live_view", [str(BIN / "live_view_node"), "--ros-args", "-p", "port:=0",
                                       "-p", "client_backlog:=64"])
    port = int(lv.wait_for(LISTENING, 90).group(1))
    stalled = FoxgloveClient(port, rcvbuf=4096, maxseg=536)
    g = ros_procs.start("graph", [str(BIN / "hems-vibration"), "graph", "--config", str(params),
                                  "--record-dir", str(rec)])
    # subscribe to everything the graph publishes (series included: thousands of points), then never
    # read again
    want = {"/hems/vi", "/hems/layout_ranking", *(f"/hems/subjects/{s}/rating" for s in SUBJECTS)}
    assert stalled.pump(lambda c: want <= set(c.topics), 120), sorted(stalled.topics)
    assert g.wait(120) == 0, g.output()
    assert "VI (equal) of layout S1" in "\n".join(g.lines)
    m = lv.wait_for(r"hems_vibration live_view drops dropped=(\d+) outbox_full=(\d+) slow_clients=(\S*)", 30)
    assert int(m.group(2)) >= 1 and stalled.address in m.group(3).split(","), m.group(0)
    # ... and on /diagnostics (in the run's log: the live view's status, WARN, naming the client)
    ts = bagio.typestore()
    statuses = [s for raw in log_messages(rec)["/diagnostics"]
                for s in ts.deserialize_cdr(raw, "diagnostic_msgs/msg/DiagnosticArray").status
                if s.name.endswith("live view")]
    assert statuses, "no live view status on /diagnostics"
    assert any(s.level == 1 and stalled.address in {kv.value for kv in s.values} | set(s.message.split())
               or any(kv.key == "slow_clients" and stalled.address in kv.value for kv in s.values)
               for s in statuses)
    stalled.close()
    assert lv.stop() == 0


# ---------------------------------------------------------------------------------------------- the layout
#: topics a layout's own user scripts publish (Foxglove computes them; not in any log)
SCRIPT_PREFIX = "/studio_script/"


def layout_references(layout: dict) -> list[tuple[str, str]]:
    """(topic, field path) of every message path the layout's panels use, plus its scripts' input topics.

    A Foxglove message path is ``/topic.field.sub`` with optional ``[...]`` slices and
    ``{...}`` filters; the topic is what precedes the first ``.``, ``[`` or ``{``.
    """
    refs: list[tuple[str, str]] = []

    def walk(x: object, key: str = "") -> None:
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, k)
        elif isinstance(x, list):
            for v in x:
                walk(v, key)
        elif isinstance(x, str) and key in ("value", "topicPath", "path", "topicToRender", "messagePath"):
            m = re.match(r"^(/[A-Za-z0-9_/]+)((?:\.|\[|\{).*)?$", x)
            if m:
                refs.append((m.group(1), m.group(2) or ""))

    walk(layout["configById"])
    for node in layout.get("userNodes", {}).values():
        m = re.search(r"export const inputs = \[([^\]]*)\]", node["sourceCode"])
        assert m, f"user script {node['name']}: no inputs"
        refs += [(t, "") for t in re.findall(r'"(/[^"]+)"', m.group(1))]
    return refs


def _fields(path: str) -> list[str]:
    """``.status[:]{name=="x"}.values[:]{key=="y"}.value`` -> ["status", "values", "value"]."""
    clean = re.sub(r"\{[^}]*\}|\[[^\]]*\]", "", path)
    return [f for f in clean.split(".") if f]


def assert_layout_matches_log(layout: dict, log: dict[str, list[bytes]], types: dict[str, str]) -> None:
    refs = layout_references(layout)
    assert refs, "the layout references no topic"
    ts = bagio.typestore()
    for topic, path in refs:
        if topic.startswith(SCRIPT_PREFIX):
            continue  # the layout's user script publishes it (its inputs are checked)
        assert topic in log, f"layout: topic {topic} is not in the recorded log ({sorted(log)})"
        msg = ts.deserialize_cdr(log[topic][-1], types[topic])
        obj = msg
        for f in _fields(path):
            if isinstance(obj, (list, tuple)):
                assert obj, f"layout: {topic}{path}: empty sequence before {f}"
                obj = obj[0]
            assert hasattr(obj, f), f"layout: {topic}{path}: no field {f!r} in {type(obj).__name__}"
            obj = getattr(obj, f)


def test_layout_parses_and_names_the_graph_topics() -> None:
    layout = json.loads(LAYOUT.read_text())
    assert "configById" in layout and "layout" in layout
    refs = layout_references(layout)
    topics = {t for t, _ in refs}
    assert {"/hems/vi", "/hems/layout_ranking", "/hems/active_layout", "/diagnostics"} <= topics
    # every panel of the layout tree is configured, every configured panel is in the tree
    def leaves(node: object) -> set[str]:
        return {node} if isinstance(node, str) else leaves(node["first"]) | leaves(node["second"])
    assert leaves(layout["layout"]) == set(layout["configById"])
    # the EU action value 0.5 m/s^2 is a series of the a_w and running rms plots, from the layout's script
    (script,) = layout["userNodes"].values()
    assert re.search(r"action_value: 0\.5\b", script["sourceCode"])
    out = re.search(r'export const output = "([^"]+)"', script["sourceCode"]).group(1)
    for pid in ("Plot!aw", "Plot!rms"):
        assert f"{out}.action_value" in [p["value"] for p in layout["configById"][pid]["paths"]]
