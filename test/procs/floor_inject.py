"""Test process: stand in for the vehicle and publish recorded floor blocks with injected faults.

argv: bag layout.json plan.json. ``layout.json``: the effective layout (as
graph_models.layout_dict). ``plan.json``: ``[[sequence, fault], ...]`` in publish
order; fault ``""`` (as recorded), ``"shape"`` (samples one too few for the data),
``"rate0"`` (sample rate 0), ``"nan"`` (one sample NaN). Publishes the effective
layout (latched), waits until ``min_floor`` readers are matched and every node
named in ``ready`` (comma-separated, argv[4]) acknowledged the layout on
/hems/ack, announces the end on /hems/stream_end and publishes the plan at once
(KEEP_ALL, reliable: every reader gets every message in order). Prints READY,
then DONE; stays until SIGINT so late readers are served.
"""

import json
import sys

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration import bagio
from hems_vibration.nodes import convert
from hems_vibration.pipeline import LayoutSpec
from hems_vibration.signal_block import to_msg
from hems_vibration_msgs.msg import CabinLayout, SignalBlock
from std_msgs.msg import String


def main() -> int:
    bag, lay_file, plan_file, ready, min_floor = sys.argv[1:6]
    blocks = {b.sequence: b for b in bagio.read_blocks(bag)}
    lay = json.loads(open(lay_file).read())
    layout = LayoutSpec.from_lists(lay["layout_id"], lay["subject_ids"], lay["roles"], lay["locations"])
    plan = json.loads(open(plan_file).read())
    waiting = set(ready.split(","))
    rclpy.init()
    qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    try:
        node = rclpy.create_node("floor_inject")
        pub = node.create_publisher(SignalBlock, "/hems/floor_accel", qos)
        pub_layout = node.create_publisher(CabinLayout, "/hems/active_layout", latched)
        pub_end = node.create_publisher(String, "/hems/stream_end", latched)

        def on_ack(m):
            parts = m.data.split()
            if len(parts) >= 3 and parts[0] == "layout" and parts[1] == layout.layout_id:
                waiting.discard(parts[2])

        node.create_subscription(String, "/hems/ack", on_ack, qos)
        first = min(blocks.values(), key=lambda b: b.sequence)
        pub_layout.publish(convert.layout_to_msg(layout, first.stamp_ns, effective=True))
        print("READY", flush=True)
        while waiting or pub.get_subscription_count() < int(min_floor):
            rclpy.spin_once(node, timeout_sec=0.05)
        last = blocks[max(blocks)]
        pub_end.publish(String(data=f"end {last.sequence} {last.next_sample_index} complete"))
        for seq, fault in plan:
            msg = to_msg(blocks[seq])
            if fault == "shape":
                msg.samples = msg.samples - 1
            elif fault == "rate0":
                msg.sample_rate = 0.0
            elif fault == "nan":
                msg.data[len(msg.data) // 2] = float("nan")
            pub.publish(msg)
        print("DONE", flush=True)
        while True:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
