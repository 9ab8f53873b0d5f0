"""Test process: publish N SignalBlocks of deterministic data once a subscriber is matched.

argv: topic n_blocks samples channels. Prints READY when the publisher exists,
DONE when every block was published.
"""

import sys

import numpy as np
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration.signal_block import Block, to_msg
from hems_vibration_msgs.msg import SignalBlock


def block_data(seq: int, samples: int, channels: int) -> np.ndarray:
    return np.random.default_rng(seq).standard_normal((samples, channels))


def main() -> int:
    topic, n_blocks, samples, n_ch = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    rclpy.init()
    try:
        node = rclpy.create_node("test_block_pub")
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        pub = node.create_publisher(SignalBlock, topic, qos)
        print("READY", flush=True)
        while pub.get_subscription_count() < 1:
            rclpy.spin_once(node, timeout_sec=0.05)
        channels = tuple(f"p{j}.z" for j in range(n_ch))
        for seq in range(n_blocks):
            block = Block(block_data(seq, samples, n_ch), channels, ("m/s^2",) * n_ch, 1000.0,
                          first_sample_index=seq * samples, sequence=seq,
                          end_of_stream=seq == n_blocks - 1)
            pub.publish(to_msg(block))
        print("DONE", flush=True)
        # keep the writer alive until the reader has everything (reliable delivery)
        while pub.get_subscription_count() > 0:
            rclpy.spin_once(node, timeout_sec=0.05)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
