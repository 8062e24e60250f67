<?xml version="1.0" encoding="UTF-8" ?>
<!--
  igp_sim's Fast DDS profile for pump_node's writers (igp_sim/nodes/dds_profile.py applies it
  unless Fast DDS is configured otherwise). Only the NACK suppression of reliable writers
  differs from Fast DDS's default (0): a NACK for a sample sent less than 5 ms ago is not
  answered with a resend, since the sample is most likely still on its way. With the default,
  the writer's event thread wakes after every sample to end its suppression, a quarter of the
  node's CPU at 1 kHz; with 5 ms it wakes at most every 5 ms. The QoS of ROS (reliability,
  history, depth) is not touched: rmw_fastrtps_cpp still sets it from the node's QoS.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="igp_sim_writer" is_default_profile="true">
    <times>
      <nackSupressionDuration>
        <sec>0</sec>
        <nanosec>5000000</nanosec>
      </nackSupressionDuration>
    </times>
  </publisher>
</profiles>
