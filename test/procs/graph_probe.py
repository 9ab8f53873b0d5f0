"""Test process: listen to the graph's outputs until the end of the stream; write them as JSON.

argv: out.json subject_ids(comma-separated) [layout_request.json after_block]
Records /hems/floor_accel blocks, /hems/vi and the subjects' ratings; optionally
publishes a CabinLayout request once floor block ``after_block`` was received.
Prints READY once subscribed, DONE after writing the file.
"""

import json
import sys

import rclpy
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration.signal_block import from_msg
from hems_vibration_msgs.msg import CabinLayout, SignalBlock, SubjectRating, VibrationIndex


def stamp(h):
    return h.stamp.sec * 1_000_000_000 + h.stamp.nanosec


def main() -> int:
    out, sids = sys.argv[1], sys.argv[2].split(",")
    request = json.loads(open(sys.argv[3]).read()) if len(sys.argv) > 3 else None
    after = int(sys.argv[4]) if len(sys.argv) > 4 else -1
    rclpy.init()
    qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    latched = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
    st = {"floor": [], "vi": [], "ratings": {s: [] for s in sids}, "end_ns": None, "sent": False}
    node = rclpy.create_node("graph_probe")
    pub = node.create_publisher(CabinLayout, "/hems/active_layout", latched)

    def on_floor(m):
        b = from_msg(m)
        st["floor"].append({"seq": b.sequence, "first": b.first_sample_index, "channels": list(b.channels),
                            "data": b.data.tolist()})
        if b.end_of_stream:
            st["end_ns"] = b.end_ns
        if request is not None and b.sequence >= after and not st["sent"]:
            msg = CabinLayout(layout_id=request["layout_id"], subject_ids=request["subject_ids"],
                              roles=request["roles"], locations=request["locations"])
            pub.publish(msg)
            st["sent"] = True

    def on_vi(m):
        st["vi"].append({"stamp": stamp(m.header), "vi": m.vi, "aw": list(m.aw), "layout_id": m.layout_id})

    def on_rating(s, m):
        st["ratings"][s].append({"stamp": stamp(m.header), "aw": m.aw, "exposure_s": m.exposure_s, "vdv": m.vdv,
                                 "mtvv": m.mtvv, "a8": m.a8, "location": m.location})

    subs = [node.create_subscription(VibrationIndex, "/hems/vi", on_vi, qos)]
    for s in sids:
        subs.append(node.create_subscription(SubjectRating, f"/hems/subjects/{s}/rating",
                                             lambda m, s=s: on_rating(s, m), qos))
    print("READY", flush=True)
    # the vehicle starts once the floor topic has all its subscribers: subscribe to it only
    # when the rater's outputs are matched, so nothing the rater publishes is missed
    while not all(x.get_publisher_count() > 0 for x in subs):
        rclpy.spin_once(node, timeout_sec=0.05)
    node.create_subscription(SignalBlock, "/hems/floor_accel", on_floor, qos)

    def done():
        e = st["end_ns"]
        return (e is not None and any(v["stamp"] >= e for v in st["vi"])
                and all(any(r["stamp"] >= e for r in st["ratings"][s]) for s in sids))

    try:
        while not done():
            rclpy.spin_once(node, timeout_sec=0.1)
        # the final messages follow the last per-block ones: give them a moment to arrive
        for _ in range(5):
            rclpy.spin_once(node, timeout_sec=0.05)
        with open(out, "w") as fh:
            json.dump(st, fh)
        print("DONE", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
