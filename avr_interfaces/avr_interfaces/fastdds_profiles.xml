<?xml version="1.0" encoding="UTF-8" ?>
<!-- avr's Fast DDS defaults (avr_interfaces.qos.use_transport_defaults; a FASTRTPS_DEFAULT_PROFILES_FILE you set wins).
     Reliable writers announce unacknowledged samples every 20 ms instead of Fast DDS's 3 s, so the planner's
     wait for the episode start to be acknowledged by nodes in other processes takes milliseconds, not ~3 s
     (docs/graph.md, Performance). ROS QoS (reliability, durability, depth) still comes from avr_interfaces.qos. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <publisher profile_name="avr_default_publisher" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>20000000</nanosec>
        </heartbeatPeriod>
      </times>
    </publisher>
  </profiles>
</dds>
