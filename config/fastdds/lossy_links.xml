<?xml version="1.0" encoding="UTF-8"?>
<!--
  Fast DDS profile for swarms on lossy links (radio, tc netem): reliable topics repair a lost
  sample within about 50 ms instead of waiting for Fast DDS's default 3 s heartbeat. Reliable
  readers deliver in order, so until a lost command is repaired every later one waits.
  Use: export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/fastdds/lossy_links.xml
  The ROS QoS of each topic (reliability, history, durability) still comes from the nodes;
  this file only sets the protocol's timing.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="swarm_lossy_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
      <nackResponseDelay><sec>0</sec><nanosec>0</nanosec></nackResponseDelay>
    </times>
  </publisher>
  <subscriber profile_name="swarm_lossy_reader" is_default_profile="true">
    <times>
      <heartbeatResponseDelay><sec>0</sec><nanosec>0</nanosec></heartbeatResponseDelay>
    </times>
  </subscriber>
</profiles>
