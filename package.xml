<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>arm_ftc</name>
  <version>0.1.0</version>
  <description>
    Adaptive finite-time command-filtered backstepping control of robot arms with uncertain
    parameters and unknown backlash (Meng, Zhao and Yu, J. Franklin Inst. 2019): plant, reference,
    command filter and controller as rclpy nodes in deterministic lockstep, recorded to MCAP bags.
  </description>
  <maintainer email="arm_ftc@example.com">arm_ftc developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <!-- The mcap Python library; where rosdep lacks this key, `pip install mcap==1.6.0`. -->
  <exec_depend>python3-mcap</exec_depend>
  <!-- model: urdf (any arm from a URDF); from PyPI: `pip install pin==4.1.0`. -->
  <exec_depend>pinocchio</exec_depend>
  <!-- plant.engine: mujoco; a pip key (`pip install mujoco==4.2.0`). -->
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>xacro</exec_depend>
  <!-- the core's compiled substep loops; from PyPI: `pip install numba==0.68.1`. -->
  <exec_depend>python3-numba</exec_depend>

  <!-- Optional: studies on the Dask engine need python3-distributed; the local pool needs nothing. -->

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
