"""Test process: a rogue second publisher on /hems/floor_accel while the real stream runs.

argv: n_foreign n_replayed min_matched. Waits until the rater acknowledged block 1 on
/hems/ack (every subject follows the real stream by then) and its writer is matched
with ``min_matched`` readers (a reader matched later would never see the blocks:
volatile durability), then publishes
``n_foreign`` blocks of another stream (its own start time, indices from 0) and
``n_replayed`` blocks claiming the real stream's identity but starting at sample
0 again -- random data shaped like the real floor blocks, never an
end_of_stream. Prints READY, then SENT; stays until SIGINT.
"""

import sys

import numpy as np
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration.signal_block import Block, from_msg, to_msg
from hems_vibration_msgs.msg import SignalBlock
from std_msgs.msg import String


def main() -> int:
    n_foreign, n_replayed, min_matched = int(sys.argv[1]), int(sys.argv[2]), int(sys.argv[3])
    rclpy.init()
    qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
    st = {"real": None, "acked": -1}
    try:
        node = rclpy.create_node("rogue_pub")
        pub = node.create_publisher(SignalBlock, "/hems/floor_accel", qos)

        def on_floor(m):
            if st["real"] is None:
                st["real"] = from_msg(m)

        def on_ack(m):
            parts = m.data.split()
            if len(parts) == 2 and parts[0] == "block":
                st["acked"] = max(st["acked"], int(parts[1]))

        node.create_subscription(SignalBlock, "/hems/floor_accel", on_floor, qos)
        node.create_subscription(String, "/hems/ack", on_ack, qos)
        print("READY", flush=True)
        while st["acked"] < 1 or st["real"] is None or pub.get_subscription_count() < min_matched:
            rclpy.spin_once(node, timeout_sec=0.02)
        real: Block = st["real"]
        rng = np.random.default_rng(11)
        n = real.samples

        def block(k: int, start_ns: int) -> Block:
            return Block(rng.standard_normal(real.data.shape), real.channels, real.units, real.sample_rate_hz,
                         first_sample_index=k * n, sequence=k, stream_start_ns=start_ns)

        for k in range(n_foreign):
            pub.publish(to_msg(block(k, real.stream_start_ns + 10 ** 12)))
        for k in range(n_replayed):
            pub.publish(to_msg(block(k, real.stream_start_ns)))
        print("SENT", flush=True)
        while True:
            rclpy.spin_once(node, timeout_sec=0.1)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
