"""The rclpy nodes of the four layers and the recorder (thin translations of topics to the core classes)."""

#: Environment variable naming the pid of the supervising runner (ehm.runner); a node started with it
#: exits when that process is gone, so a killed runner leaves no orphaned nodes on the domain.
SUPERVISOR_ENV = "EHM_SUPERVISOR_PID"

#: Prefix of the actuation node's progress lines (sim time [s]) on its stdout, read by the runner.
PROGRESS_PREFIX = "EHM_PROGRESS "
