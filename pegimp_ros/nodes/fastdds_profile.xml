<?xml version="1.0" encoding="UTF-8"?>
<!-- The Fast DDS profile of pegimp's nodes (pegimp_ros.nodes.common.use_dds_profile).
     Transport: UDPv4 only, also between processes of one PC. With Fast DDS's default
     shared-memory transport, a process that stalls for about a second while its queue is full
     (a recorder waiting on the disk, a process starved of CPU or stopped) has its port
     given up and re-created by the senders; it never receives from them again, although it
     runs on. Over UDP a stalled reader only misses datagrams, and reliable writers send them
     again.
     Heartbeat: a reliable writer resends a sample a reader missed only once the reader asks,
     and a reader asks only after the writer's heartbeat: every 3 s by default, here every
     0.1 s while a sample is unacknowledged. Everything else keeps its default; the ROS QoS of
     each publisher still applies. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>pegimp_udpv4</transport_id>
      <type>UDPv4</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="pegimp_participant" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>pegimp_udpv4</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
  <data_writer profile_name="pegimp_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
