<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS default profile of the quadcopter stack (rmw_fastrtps_cpp, Fast DDS 2.14).

  Only the reliability protocol's timing changes; every QoS the nodes ask for (reliable,
  history depth, durability) still comes from the nodes. Why: on the lockstep path each
  step writes 8 samples to ~17 reliable readers in 6 processes. With the defaults each
  sample written wakes the writer's event thread once per reader (NACK suppression, 0 s)
  and carries a piggybacked HEARTBEAT that each reader answers with an ACKNACK: ~3 thread
  wake-ups per delivery, about a fifth of the graph's CPU on 2 cores. Measured with
  `./quad bench` (README, Benchmarks): 8.0 -> 10.3 x real time, CPU per step 2.32 -> 1.9 ms.

  Delivery is still reliable: a lost sample is repaired after the next periodic HEARTBEAT
  (100 ms here; 3 s by default), well inside the writers' 1000-sample lockstep history at
  10 x real time. The plant also re-sends an unanswered tick (resend_period).

  Used by every node of the stack (quad_sim.node_tools.run) and by the launcher and the
  tests (quad_sim.graph.graph_env) unless FASTRTPS_DEFAULT_PROFILES_FILE is already set:
  a profile of your own wins.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="quad_stack_writer" is_default_profile="true">
      <qos>
        <!-- HEARTBEATs only periodically, not with every sample -->
        <disable_heartbeat_piggyback>true</disable_heartbeat_piggyback>
      </qos>
      <times>
        <heartbeatPeriod><sec>0</sec><nanosec>100000000</nanosec></heartbeatPeriod>
        <!-- NACKs for a sample within 10 ms of sending it are not acted on (one timer,
             not one wake-up per reader per sample) -->
        <nackSupressionDuration><sec>0</sec><nanosec>10000000</nanosec></nackSupressionDuration>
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
