<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>igp_sim</name>
  <version>0.1.0</version>
  <description>Trapped-oil pressure of an involute internal gear pump, simulated as a live ROS 2 sensor stream, with MCAP recording, replay and offline analysis.</description>
  <maintainer email="igp-sim@example.org">igp_sim developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <!-- launch/*.launch.py (ros2 launch igp_sim pump.launch.py | bench.launch.py) -->
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-zstandard</exec_depend>
  <exec_depend>python3-lz4</exec_depend>
  <exec_depend>python3-shapely</exec_depend>
  <!-- The Python packages `mcap` (MCAP records) and `numba` (required: the compiled
       integrator; without it the stream keeps real time only at low speed, and pump_node
       warns at start with the speed it still keeps) have no rosdep key everywhere: install
       them with `pip install -r requirements-science.txt` (into the Python that runs colcon build).
       `shapely` must be version 2 or later (GEOS polygon booleans for the trapped cells); older
       distributions ship 1.x, so prefer requirements-science.txt there too. -->
  <!-- Design studies (igp-sim sweep/optimize/sensitivity/tolerance): `pyarrow` (Parquet),
       `dask[distributed]` (clusters), `SALib` (Morris, Sobol) and `pymoo` (NSGA-II) from pip,
       also in requirements-science.txt. -->

  <test_depend>python3-pytest</test_depend>
  <!-- style is checked by ruff (ruff.toml, run first by scripts/test), not ament_flake8 -->
  <!-- test/test_recording_foxglove.py runs Foxglove's decoders under Node.js (node >= 20 and
       npm; skipped without them): npm ci installs test/js/package-lock.json's pinned packages. -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
