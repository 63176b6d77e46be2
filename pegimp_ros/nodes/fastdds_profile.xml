<?xml version="1.0" encoding="UTF-8"?>
<!-- The Fast DDS profile of pegimp's nodes (pegimp_ros.nodes.common.use_dds_profile).
     A reliable writer resends a sample a reader missed (a full shared-memory queue under load)
     only once the reader asks, and a reader asks only after the writer's heartbeat: every 3 s
     by default, here every 0.1 s while a sample is unacknowledged. Everything else keeps its
     default; the ROS QoS of each publisher still applies. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="pegimp_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
