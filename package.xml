<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>hems_vibration</name>
  <version>0.1.0</version>
  <description>Cabin vibration rating (ISO 2631-1) and layout optimisation for helicopter
    emergency medical service (HEMS) helicopters: a reduced-order helicopter model coupled
    with dynamic models of pilots, crew, patient and equipment, as a ROS 2 node graph.</description>
  <maintainer email="hems-vibration@example.invalid">hems_vibration developers</maintainer>
  <license>Apache-2.0</license>

  <!-- Run-time dependencies: every third-party module hems_vibration/ and launch/ import
       (test/test_colcon_install.py checks the list against the code). rosdep keys where
       rosdep has one; a pip-only package rosdep has no key for is named in a comment. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>hems_vibration_msgs</exec_depend>
  <!-- launch/hems_graph.launch.py -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-h5py</exec_depend>
  <exec_depend>python3-rich</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <!-- pip only, no rosdep key: distributed from dask[distributed] (rank executor dask) -->
  <!-- pip only, no rosdep key: foxglove from foxglove-sdk (live view bridge) -->
  <!-- pip only, no rosdep key: pyNastran from pyNastran, cpylog from cpylog (import-model; in a tool venv of their own, tools/nastran-requirements.txt: pyNastran needs numpy < 2) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-websockets</test_depend>
  <!-- pip only, no rosdep key (tests): mcap from mcap, mcap_ros2 from mcap-ros2-support -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
