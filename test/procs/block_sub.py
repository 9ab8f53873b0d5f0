"""Test process: receive SignalBlocks until end_of_stream and check every one.

argv: topic. Prints READY once subscribed, then
``RESULT received=N lost=N bad=N`` and exits.
"""

import sys

import numpy as np
import rclpy
from rclpy.qos import HistoryPolicy, QoSProfile, ReliabilityPolicy

from block_pub import block_data
from hems_vibration.signal_block import from_msg
from hems_vibration_msgs.msg import SignalBlock


def main() -> int:
    topic = sys.argv[1]
    rclpy.init()
    state = {"received": 0, "bad": 0, "next_index": 0, "lost": 0, "done": False}

    def on_block(msg: SignalBlock) -> None:
        b = from_msg(msg)
        state["received"] += 1
        state["lost"] += b.first_sample_index - state["next_index"]
        state["next_index"] = b.next_sample_index
        if not np.array_equal(b.data, block_data(b.sequence, b.samples, len(b.channels))):
            state["bad"] += 1
        if b.end_of_stream:
            state["done"] = True

    try:
        node = rclpy.create_node("test_block_sub")
        qos = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
        node.create_subscription(SignalBlock, topic, on_block, qos)
        print("READY", flush=True)
        while not state["done"]:
            rclpy.spin_once(node, timeout_sec=0.1)
        print(f"RESULT received={state['received']} lost={state['lost']} bad={state['bad']}", flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
