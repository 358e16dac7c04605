<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm_controller</name>
  <version>0.1.0</version>
  <description>
    Simulated dual-axis arm and the NFTSMC / TDE / ARBNN controllers of Wu, Cen and Ho,
    Appl. Sci. 2022, 12, 9605, as ROS 2 nodes, with MCAP recording and offline scoring.
  </description>
  <maintainer email="arm_controller@example.com">arm_controller maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- One key per import of arm_sim/, arm_controller/, launch/ and test/ (checked by
       test/packaging/test_package_xml.py). The -pip keys are defined in rosdep.yaml
       (docs/workspace.md); arm_msgs is the package in arm_msgs/. -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>tf2_msgs</exec_depend>
  <exec_depend>arm_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-numba-pip</exec_depend>
  <exec_depend>python3-optuna-pip</exec_depend>
  <!-- optuna's own storage layer: arm-tune reads a storage URL with it (masked, checked). -->
  <exec_depend>python3-sqlalchemy</exec_depend>
  <exec_depend>python3-distributed-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <!-- Pinocchio reads the URDFs (arm_sim.chain) and is the tests' independent dynamics. -->
  <exec_depend>pinocchio</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-mcap-ros2-support-pip</test_depend>
  <test_depend>python3-websockets-pip</test_depend>
  <!-- psycopg: the tests' PostgreSQL client; also what arm-tune loads for a postgresql:// storage (through
       SQLAlchemy, so no import of the installed code names it) -->
  <test_depend>python3-psycopg-pip</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
