"""Test process: a node with ``use_sim_time`` whose ROS clock follows its namespace's clock topic.

Built like every graph node (:func:`hems_vibration.nodes.common.node_kwargs`: the
node-local ``/clock:=clock`` rule), started with ``--ros-args -r __ns:=<ns>``.
Prints ``READY`` once spinning, ``clock <ns>`` each time its ROS clock (read
every 20 ms of wall time) shows a new value, and ``final <ns>`` on SIGINT.
"""

import sys

import rclpy
from rclpy.signals import SignalHandlerOptions

from hems_vibration.nodes.common import node_kwargs, stop_on_signals, wall_timer


def main() -> int:
    with stop_on_signals() as stop:
        rclpy.init(args=sys.argv, signal_handler_options=SignalHandlerOptions.NO)
        node = rclpy.create_node("clock_probe", **node_kwargs({"parameter_overrides": [
            rclpy.parameter.Parameter("use_sim_time", value=True)]}))
        seen = {"last": -1}

        def look() -> None:
            t = node.get_clock().now().nanoseconds
            if t != seen["last"]:
                seen["last"] = t
                print(f"clock {t}", flush=True)

        wall_timer(node, 0.02, look)  # a ROS-time timer would wait for the clock it is to watch
        print("READY", flush=True)
        try:
            while not stop.is_set():
                rclpy.spin_once(node, timeout_sec=0.05)
            print(f"final {node.get_clock().now().nanoseconds}", flush=True)
        finally:
            node.destroy_node()
            rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
