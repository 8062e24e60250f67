<?xml version="1.0" encoding="UTF-8" ?>
<!--
  igp_sim's Fast DDS profile when discovery is kept on this machine
  (ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST; igp_sim/nodes/dds_profile.py picks it unless Fast
  DDS is configured otherwise): the writer profile of fastdds_writer.xml (NACK suppression
  5 ms), and participants whose transports are shared memory and UDP on the loopback interface
  only, so that no socket of the node listens on another interface. Without it, Fast DDS binds
  its unicast ports on 0.0.0.0 even though discovery only asks 127.0.0.1.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>igp_sim_loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>igp_sim_shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="igp_sim_loopback_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>igp_sim_shm</transport_id>
        <transport_id>igp_sim_loopback_udp</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <publisher profile_name="igp_sim_writer" is_default_profile="true">
    <times>
      <nackSupressionDuration>
        <sec>0</sec>
        <nanosec>5000000</nanosec>
      </nackSupressionDuration>
    </times>
  </publisher>
</profiles>
