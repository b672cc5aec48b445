<?xml version="1.0" encoding="UTF-8" ?>
<!-- engraver_ros: the Fast DDS profile every process of the graph loads (bringup, the test
     helpers and scripts/env.sh set FASTRTPS_DEFAULT_PROFILES_FILE to it unless it is set).
     Only what ROS 2's QoS does not fix is changed; ROS 2's QoS still wins for the rest.

     heartbeatPeriod [s]: how often a reliable writer with unacknowledged samples asks its
     readers to acknowledge (Fast DDS default 3 s). A stopping node waits until its readers
     have acknowledged what it published (nodes.readers.wait_acknowledged), and a reader
     acknowledges a sample only when a heartbeat asks: with 3 s, the last sample of a
     stopping node took 2.7-3.0 s to be acknowledged, so every stop of the graph waited
     about that long per node. 0.1 s: measured 0.106 s. The heartbeats go only while a
     writer has unacknowledged samples; lockstep speed and CPU per step were unchanged
     within this machine's noise (docs/graph.md, "Stopping"). -->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="engraver_ros_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>100000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
