# The cylinder states of consecutive control ticks in one message (ehm extension of DESIGN.md).
# In lockstep the actuation node publishes one on every planner tick, and after the last tick, holding the
# ticks since the previous batch; sample j equals the /ehm/cylinder_states message stamped stamp[j].
# A reader that needs every state but not at once (the arm's command node: the measured tool pose) then
# wakes at the planner rate instead of the control rate.
# Arrays are tick-major: the value of cylinder i in sample j is at index j * len(name) + i.
std_msgs/Header header                 # stamp of the last sample
string[] name
builtin_interfaces/Time[] stamp        # one per sample, increasing
float64[] position                     # rod extension x [m]
float64[] velocity                     # x' [m/s]
float64[] effort                       # hydraulic force P_A*A_A - P_B*A_B [N]
