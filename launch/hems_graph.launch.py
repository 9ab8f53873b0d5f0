"""Launch the hems_vibration node graph, one process per node (needs a full ROS 2 Jazzy install).

    ros2 launch hems_vibration hems_graph.launch.py [namespace:=/heli1] [params_file:=FILE]
        [source:=strut_bag] [bag:=BAG] [pacing:=fast|realtime] [use_sim_time:=true] [record_dir:=DIR]

Starts the vehicle, one subject node per subject of the configuration's candidate
layouts, the rater and the layout advisor: the node set ``hems-vibration graph``
composes in one process (hems_vibration.graph_core.config.graph_nodes). The
parameters of every node are merged by hems_vibration.nodes.launch_plan from the
params file (default: the shipped config/nodes/demo.yaml) and these arguments;
paths in the params file are relative to it or ``package://hems_vibration/...``,
paths given here relative to the current directory.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from hems_vibration.nodes.launch_plan import LAUNCH_ARGUMENTS, launch_plan


def _nodes(context, *args, **kwargs):
    # an OpaqueFunction: the subject nodes depend on the configuration, known only once the arguments are
    plan = launch_plan({name: LaunchConfiguration(name).perform(context) for name in LAUNCH_ARGUMENTS})
    return [Node(package="hems_vibration", executable=p.node.executable, name=p.node.name,
                 namespace=p.namespace or None, parameters=[dict(p.parameters)], output="screen")
            for p in plan]


def generate_launch_description():
    return LaunchDescription([
        *(DeclareLaunchArgument(name, default_value=default, description=text)
          for name, (default, text) in LAUNCH_ARGUMENTS.items()),
        OpaqueFunction(function=_nodes),
    ])
