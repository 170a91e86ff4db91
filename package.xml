<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>trajgen_ros</name>
  <version>0.1.0</version>
  <description>
    Exact trajectories, IMU increments (coning, sculling, precession) and reference strapdown
    INS algorithms for ROS 2: play a scenario as topics in real or accelerated time, run the INS,
    record rosbag2, and compare estimates with the truth offline.
  </description>
  <maintainer email="trajgen_ros@example.com">trajgen_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- rosbags (rosbag2 read/write without rclpy) has no rosdep key; it is installed by pip
       (setup.py install_requires). -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
