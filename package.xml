<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>curved_deposition</name>
  <version>0.1.0</version>
  <description>
    Curved-layer, contour-parallel continuous deposition paths for 6-DOF printing robots:
    A part file in, one continuous toolpath, Pinocchio IK and TOPP-RA-timed joint trajectories out, over ROS 2.
  </description>
  <maintainer email="maintainers@curved-deposition.invalid">curved_deposition maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>nav_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>control_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>curved_deposition_interfaces</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>robot_state_publisher</exec_depend>
  <exec_depend>domain_coordinator</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>

  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-networkx</exec_depend>
  <exec_depend>python3-rtree</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <exec_depend>python3-sklearn</exec_depend>
  <exec_depend>python3-skimage</exec_depend>
  <exec_depend>python3-pyclipper</exec_depend>
  <exec_depend>python3-lxml</exec_depend>
  <exec_depend>pinocchio</exec_depend>
  <exec_depend>coal</exec_depend>
  <!-- No rosdep rule for Jazzy on Ubuntu 24.04, or only a pip one (which stops at PEP 668):
       trimesh, potpourri3d, libigl, toppra, ruckig, example-robot-data, rosbags.
       They are the README's pip step ("Jazzy workspace"), pinned in requirements.txt. -->

  <test_depend>ament_copyright</test_depend>
  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>action_msgs</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-rosdep</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
