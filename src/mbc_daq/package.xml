<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>mbc_daq</name>
  <version>0.1.0</version>
  <description>Data acquisition of the MBC rig emulator: the G-Link accelerometer (own clock, saturation, quantisation, noise, causal 30 Hz Butterworth stream) and the analyzer that records rosbag2/MCAP bags and computes residual-vibration reports.</description>
  <maintainer email="mbc-rig@example.com">mbc-rig maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- Sibling packages whose numeric cores this one imports (direction: mbc_plant <- mbc_daq <- mbc_profiles). -->
  <exec_depend>mbc_plant</exec_depend>

  <!-- ROS client library and the standard message packages of SPEC §4 decision 3. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>

  <!-- Numeric core (SPEC §4 decision 1). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <!-- The bag writer/readers also need the PyPI packages mcap and
       mcap-ros2-support: rosdep has no key for them, so they come from
       requirements/runtime.txt (pip) in both the venv and colcon set-ups. -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-hypothesis</test_depend>
  <!-- Tests read bags back with rosbags (PyPI, no rosdep key). -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
