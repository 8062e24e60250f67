<?xml version="1.0" encoding="UTF-8" ?>
<!--
  The Fast DDS profile of the test process's own writers (test/conftest.py, rclpy_context):
  a reliable writer sends a heartbeat every 50 ms instead of Fast DDS's 3 s, so that a test's
  publisher learns within 50 ms that its subscribers have a message (wait_for_all_acked). It
  applies to the pytest process only: the nodes a test starts read their own profiles.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="igp_sim_test_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </publisher>
</profiles>
