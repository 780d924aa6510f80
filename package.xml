<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>tugwar_ros</name>
  <version>0.1.0</version>
  <description>
    A ROS 2 lab for selective control of multi-helical magnetic micro-swimmers
    ("Micro-Tug-of-War"): field generator, swimmer simulator and selector nodes, MCAP recording,
    and the model behind them (velocity-frequency profiles, inverse design, fabrication Monte Carlo).
  </description>
  <maintainer email="tugwar-ros@example.com">tugwar_ros developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- ros2 launch tugwar_ros lab.launch.py / lab.launch.xml -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>launch_xml</exec_depend>
  <exec_depend>ros2launch</exec_depend>
  <!-- Python packages: the rosdep keys rosdistro defines for setup.py's install_requires
       (test/test_install.py checks both against a list verified in ros/rosdistro) -->
  <exec_depend>python3-setuptools</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-numba</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <!-- a pip key: installs mcap-ros2-support and with it mcap, zstandard and lz4 -->
  <exec_depend>mcap-ros2-support</exec_depend>
  <!-- rosdistro has no key for foxglove-sdk (the live view) or dask and distributed (sweeps on a
       cluster): `pip install foxglove-sdk distributed` after rosdep (docs/install.md) -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>  <!-- scripts/test runs two workers -->
  <test_depend>python3-pytest-timeout</test_depend>  <!-- the per-test timeout of setup.cfg -->
  <test_depend>python3-websockets</test_depend>
  <test_depend>python3-ruff-pip</test_depend>  <!-- the linter of test/test_lint.py, as ament_flake8 is for other packages -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
