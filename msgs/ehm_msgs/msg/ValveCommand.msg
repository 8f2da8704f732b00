# Valve commands per cylinder (controller -> actuation).
#
# Constants are written without a trailing comment: in a .msg file a string constant's value is the
# rest of its line, and parsers differ on whether a "#" ends it (rosidl and the mcap reader cut there,
# rosbags keeps it in the value). Their comments therefore stand on the line above them.

# mode value: each command is a normalised spool position in [-1, 1]
string MODE_SPOOL=spool
# mode value: each command is a commanded flow [m^3/s], > 0 extends the rod
string MODE_FLOW=flow

std_msgs/Header header
string[] name
float64[] command   # one per name, in the unit that mode names
string mode         # MODE_SPOOL or MODE_FLOW
