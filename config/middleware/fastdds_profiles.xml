<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS defaults for the ehm graph (rmw_fastrtps_cpp). scripts/run.py and scripts/env.sh point
  FASTRTPS_DEFAULT_PROFILES_FILE here unless it (or FASTDDS_DEFAULT_PROFILES_FILE) is already set.

  nackSupressionDuration: how long a reliable writer ignores a NACK for a sample it has just sent.
  Fast DDS's default, 0, arms the suppression timer for every sample and every remote reader, so each
  delivery also wakes the writer's event thread: on the 1 kHz topics that is a context switch per
  message and reader. With 50 ms the timer is simply re-armed while pending. Measured with
  scripts/bench_graph.py on 2 cores: arm 2.7x -> 3.0x real time. Nothing is lost on a NACK that is
  suppressed: the reader asks again at the writer's next heartbeat. On one host (shared memory) a
  sample is lost only when a reader's port overflows.
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="ehm_default_writer" is_default_profile="true">
    <times>
      <nackSupressionDuration>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </nackSupressionDuration>
    </times>
  </data_writer>
</profiles>
