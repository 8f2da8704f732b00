# One planned sample per cylinder (planner -> controller), with the bounds in force for it.
std_msgs/Header header
string[] name
float64[] position          # x_p [m]
float64[] velocity          # x_p' [m/s]
float64[] acceleration      # x_p'' [m/s^2]
float64[] velocity_min      # [m/s] (< 0)
float64[] velocity_max      # [m/s] (> 0)
float64[] acceleration_min  # [m/s^2] (< 0)
float64[] acceleration_max  # [m/s^2] (> 0)
