<?xml version="1.0" encoding="UTF-8"?>
<!-- The Fast DDS profile of pegimp's nodes (pegimp_ros.nodes.common.use_dds_profile).
     Transport: UDPv4 only, also between processes of one PC. With Fast DDS's shared-memory
     transport, a process that stalls while its queue is full can have its port given up by
     the senders and never receive from them again, although it runs on. With
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST ROS sets the transports itself (UDP on 127.0.0.1
     and shared memory) and this part does not apply; pegimp campaign then starts a deaf
     recorder again (pegimp_ros/campaign/recorder_watch.py).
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
