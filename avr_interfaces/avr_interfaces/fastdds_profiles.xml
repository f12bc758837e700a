<?xml version="1.0" encoding="UTF-8" ?>
<!-- avr's Fast DDS defaults (avr_interfaces.qos.use_transport_defaults; a FASTRTPS_DEFAULT_PROFILES_FILE you set wins).
     Reliable writers announce unacknowledged samples every 20 ms instead of Fast DDS's 3 s, so the planner's
     wait for the episode start to be acknowledged by nodes in other processes takes milliseconds, not ~3 s
     (docs/graph.md, Performance).
     Participants re-announce themselves every 250 ms instead of every 3 s: a participant's first announcements are
     sometimes missed by a process started just before or after it (measured here: 3 of 12 pairs of processes found
     each other only after ~3.4 s, so the first seconds of images were lost), and the next announcement now comes
     within a quarter second (16 of 16 pairs within 0.75 s). ROS QoS (reliability, durability, depth) still comes from avr_interfaces.qos. -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="avr_default_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <leaseAnnouncement>
              <sec>0</sec>
              <nanosec>250000000</nanosec>
            </leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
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
