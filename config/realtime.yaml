# Real-time profile of the node processes in real-time mode (ehm.realtime.profile.RealtimeProfile).
# Applied by each node process after its set-up, where the OS permits it (SCHED_FIFO and mlockall need
# root or CAP_SYS_NICE / CAP_IPC_LOCK and an RLIMIT_RTPRIO / RLIMIT_MEMLOCK that allow it); where not, one
# warning and the plain scheduler. scripts/run.py --no-rt-profile switches it off.
profile:
  # Measured on this 2-core machine (case 1, real time, 5 s, recorder on, load ~12, per-process CPU from
  # /proc): with SCHED_FIFO and the SingleThreadedExecutor the actuation and controller processes each ran
  # at 95 % of a CPU (the kernel's real-time limit) and starved the planner (3.5 % of the periods fresh);
  # so a node under SCHED_FIFO is spun by the events executor (ehm.nodes.process): 98.3 % fresh and on
  # time, ~50 % of a CPU each. Without the profile at that load: 0.2 %.
  enabled: true
  # SCHED_FIFO priority (1..99) per node. The 1 kHz chain (actuation, controller) is on top; the 100 Hz
  # planner and 20 Hz command node run below it, so that they never delay a control period but still
  # preempt the machine's ordinary load (on 2 cores, plain-priority planner/command nodes were starved by
  # a SCHED_FIFO ECU and CAN bridge: issue 18's over-CAN run stalled). The recorder and the description
  # node stay on the plain scheduler (outside the chain). The CAN bridge node keeps its own
  # actuation.bridge_fifo and the simulated ECU its actuation.ecu_fifo.
  priority: {actuation: 80, controller: 80, planner: 60, command: 50}
  lock_memory: true          # mlockall(MCL_CURRENT | MCL_FUTURE): no page fault inside a period
  gc_freeze: true            # gc.freeze() after set-up, then gc.disable(): no cyclic collection in a callback
  # CPU per node, as an index into the CPUs the process may use; nodes not listed are left to the OS
  # (the runner pins the actuation and controller nodes to a CPU each already). Measured here (case 1,
  # 2 cores): the actuation process takes 60-90 % of its CPU (main thread + Fast DDS's async thread);
  # with the planner and command node pinned beside it that CPU's SCHED_FIFO load passed the kernel's
  # real-time limit (sched_rt_runtime_us 950000 of 1000000) and every real-time task on it was throttled
  # for ~50 ms each second (49-56 periods lost at a time): they are not pinned.
  cpu: {}
