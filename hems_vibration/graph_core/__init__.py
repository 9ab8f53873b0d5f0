"""ROS-free stages of the live node graph, one module per domain idea.

Import them through :mod:`hems_vibration.pipeline` (the overview and the stable
import the nodes and commands use).
"""
