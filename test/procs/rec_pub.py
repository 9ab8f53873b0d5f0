"""Test process: publish known numbers of several message types for the recorder tests.

argv: mode n_blocks n_vi n_diag
  mode "finite": publish a CabinLayout (transient local, before anyone listens),
      then once every volatile topic has a subscriber: n_blocks SignalBlocks on
      /hems/floor_accel, n_vi VibrationIndex on /hems/vi, n_diag DiagnosticArray
      on /diagnostics; wait until all are acknowledged, print
      ``DONE {"topic": count, ...}`` and stay alive until stopped.
  mode "stream": publish SignalBlocks (sequence 0, 1, ...) on /hems/floor_accel
      every 5 ms until stopped (after the first subscriber matched);
      prints ``PUBLISHED n`` every 50 blocks.
Prints READY when the publishers exist.
"""

import json
import sys
import time

import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.duration import Duration
from rclpy.executors import ExternalShutdownException
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from hems_vibration.signal_block import Block, to_msg
from hems_vibration_msgs.msg import CabinLayout, SignalBlock, VibrationIndex

RELIABLE = QoSProfile(depth=1, history=HistoryPolicy.KEEP_ALL, reliability=ReliabilityPolicy.RELIABLE)
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)
CHANNELS = ("1L.z", "3L.z", "3R.z")


def block(seq: int, samples: int = 50) -> SignalBlock:
    data = np.random.default_rng(seq).standard_normal((samples, len(CHANNELS)))
    return to_msg(Block(data, CHANNELS, ("m/s^2",) * 3, 1000.0, first_sample_index=seq * samples, sequence=seq))


def vi(i: int) -> VibrationIndex:
    m = VibrationIndex(layout_id="L1", cost_id="equal", vi=0.01 * i, subject_ids=["pilot1", "patient"])
    m.header.stamp.sec = i
    m.aw = [0.1, 0.2]
    m.cost = [1.0, 1.0]
    return m


def diag(i: int) -> DiagnosticArray:
    m = DiagnosticArray()
    m.header.stamp.sec = i
    m.status = [DiagnosticStatus(level=DiagnosticStatus.OK, name="hems/pilot1", message="ok",
                                 hardware_id="pilot1", values=[KeyValue(key="aw", value=str(0.1 * i))])]
    return m


def wait_matched(node, pubs, timeout=20.0) -> None:
    deadline = time.monotonic() + timeout
    while any(p.get_subscription_count() < 1 for p in pubs):
        if time.monotonic() > deadline:
            raise RuntimeError("no subscriber matched")
        rclpy.spin_once(node, timeout_sec=0.05)


def main() -> int:
    mode, n_blocks, n_vi, n_diag = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), int(sys.argv[4])
    rclpy.init()
    try:
        node = rclpy.create_node("rec_pub")
        blocks = node.create_publisher(SignalBlock, "/hems/floor_accel", RELIABLE)
        if mode == "stream":
            print("READY", flush=True)
            wait_matched(node, [blocks])
            seq = 0
            while True:
                blocks.publish(block(seq))
                seq += 1
                if seq % 50 == 0:
                    print(f"PUBLISHED {seq}", flush=True)
                rclpy.spin_once(node, timeout_sec=0.005)
        layout = node.create_publisher(CabinLayout, "/hems/active_layout", LATCHED)
        vis = node.create_publisher(VibrationIndex, "/hems/vi", RELIABLE)
        diags = node.create_publisher(DiagnosticArray, "/diagnostics", RELIABLE)
        layout.publish(CabinLayout(layout_id="L1", subject_ids=["pilot1", "patient"], roles=["pilot", "patient"],
                                   locations=["1L", "3L-3R"]))
        print("READY", flush=True)
        wait_matched(node, [blocks, vis, diags])
        for i in range(max(n_blocks, n_vi, n_diag)):
            if i < n_blocks:
                blocks.publish(block(i))
            if i < n_vi:
                vis.publish(vi(i))
            if i < n_diag:
                diags.publish(diag(i))
        for p in (blocks, vis, diags, layout):
            if not p.wait_for_all_acked(Duration(seconds=20)):
                raise RuntimeError(f"{p.topic_name}: not acknowledged")
        counts = {"/hems/floor_accel": n_blocks, "/hems/vi": n_vi, "/diagnostics": n_diag,
                  "/hems/active_layout": 1}
        print("DONE " + json.dumps(counts), flush=True)
        while True:
            rclpy.spin_once(node, timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
