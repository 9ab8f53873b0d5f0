"""hems_vibration: cabin vibration rating and layout optimisation for HEMS helicopters.

The numerical core (state space, coupling, subjects, ISO 2631 rating, vibration
index, layouts) is plain numpy/scipy and never imports rclpy; the ROS 2 nodes in
:mod:`hems_vibration.nodes` are thin shells over it.
"""

__version__ = "0.1.0"
