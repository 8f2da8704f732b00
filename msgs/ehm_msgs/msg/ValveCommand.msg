# Valve commands per cylinder (controller -> actuation).
string MODE_SPOOL=spool   # normalised spool position in [-1, 1]
string MODE_FLOW=flow     # commanded flow [m^3/s], > 0 extends
std_msgs/Header header
string[] name
float64[] command
string mode
