"""Test process: a second publisher on /hems/floor_accel that sends one spurious end_of_stream mid-stream.

argv: at_block ahead min_matched
Listens to /hems/floor_accel; when block ``at_block`` of the source arrives, publishes
a copy of it renumbered ``ahead`` blocks later (sequence and first sample index) with
``end_of_stream`` set -- a valid block of the same stream, so only the protocol can
tell it from the source's. Prints READY once subscribed, ARMED once its writer is
matched with ``min_matched`` readers, SENT <sequence> after publishing; stays until stopped.
"""

import sys
from dataclasses import replace

import rclpy
from rclpy.executors import ExternalShutdownException
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration.signal_block import from_msg, to_msg
from hems_vibration_msgs.msg import SignalBlock

RELIABLE = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)


def main() -> int:
    at_block, ahead, min_matched = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    rclpy.init()
    node = rclpy.create_node("spurious_eos")
    pub = node.create_publisher(SignalBlock, "/hems/floor_accel", RELIABLE)
    st = {"armed": False, "sent": False}

    def on_floor(m):
        b = from_msg(m)
        if not st["armed"] and pub.get_subscription_count() >= min_matched:
            st["armed"] = True  # matched since the last poll: a block must not slip by for want of a poll
            print("ARMED", flush=True)
        if st["sent"] or not st["armed"] or b.end_of_stream or b.sequence != at_block:
            return
        rogue = replace(b, sequence=b.sequence + ahead, first_sample_index=b.first_sample_index + ahead * b.samples,
                        end_of_stream=True)
        pub.publish(to_msg(rogue))
        st["sent"] = True
        print(f"SENT {rogue.sequence}", flush=True)

    node.create_subscription(SignalBlock, "/hems/floor_accel", on_floor, RELIABLE)
    print("READY", flush=True)
    try:
        while rclpy.ok():
            rclpy.spin_once(node, timeout_sec=0.05)
            if not st["armed"] and pub.get_subscription_count() >= min_matched:
                st["armed"] = True
                print("ARMED", flush=True)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
