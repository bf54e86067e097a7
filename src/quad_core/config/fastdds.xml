<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default profile of the quadcopter stack (rmw_fastrtps_cpp, Fast DDS 2.14).

  Only the reliability protocol's timing changes; every QoS the nodes ask for (reliable,
  history depth, durability) still comes from the nodes. Why: on the lockstep path each
  step writes 8 samples to ~17 reliable readers in 6 processes. With the defaults the
  writer's event thread woke once per reader per sample written (NACK suppression with a
  0 s duration: ~9 wake-ups per step in the plant, 7938/s) and the readers answered
  piggybacked HEARTBEATs with ACKNACKs; on 2 cores that was about a fifth of the graph's
  CPU. With this profile the plant's event thread wakes 2582 times a second, and
  `./quad bench` (README, Benchmarks; 60 s flights, medians of 3, interleaved) gives
  8.6 -> 10.5 x real time, CPU per step 1.97 -> 1.57 ms.

  Delivery is still reliable: a lost sample is repaired after one or two periodic
  HEARTBEATs (100 ms here; 3 s by default), well inside the writers' 1000-sample lockstep
  history at 10 x real time. The plant also re-sends an unanswered tick (resend_period).

  Used by every node of the stack (quad_core.node_tools.run) and by the launcher and the
  tests (quad_bringup.graph.graph_env) unless FASTRTPS_DEFAULT_PROFILES_FILE is already set:
  a profile of your own wins.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <participant profile_name="quad_stack_participant" is_default_profile="true">
      <rtps>
        <builtin>
          <discovery_config>
            <!-- A process that died without saying goodbye (kill -9) is dropped from
                 discovery after 3 s (20 s by default). Until then its writers still count
                 as publishers of their topics, and the nodes refuse a topic with two
                 (quad_core.source_guard), so a restarted node is taken 3 s after its
                 predecessor died. Announcements every 0.5 s keep live ones alive. -->
            <leaseDuration><sec>3</sec><nanosec>0</nanosec></leaseDuration>
            <leaseAnnouncement><sec>0</sec><nanosec>500000000</nanosec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
    <data_writer profile_name="quad_stack_writer" is_default_profile="true">
      <qos>
        <!-- HEARTBEATs only periodically, not with every sample -->
        <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
      </qos>
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
        <!-- NACKs for a sample within 100 ms of sending it are not acted on: one timer
             per reader, restarted (a wake-up of the event thread) once per 100 ms of
             writing, not once per reader per sample as with 0 s. At 10 ms it was still 4 %
             of a composed graph's time (py-spy); 100 ms: +4 % real-time factor. A lost
             sample waits one more HEARTBEAT period (0.1 s) for its repair. -->
        <nackSupressionDuration><sec>0</sec><nanosec>100000000</nanosec></nackSupressionDuration>
      </times>
    </data_writer>
    <data_reader profile_name="quad_stack_reader" is_default_profile="true">
      <times>
        <!-- answer a HEARTBEAT after 20 ms (5 ms by default) -->
        <heartbeatResponseDelay><sec>0</sec><nanosec>20000000</nanosec></heartbeatResponseDelay>
      </times>
    </data_reader>
  </profiles>
</dds>
