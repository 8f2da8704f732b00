# Motion-controller internals per cylinder (controller -> analysis).
std_msgs/Header header
string controller               # arc | drc | lightweight | open_loop | pid
string[] name
float64[] reference_position    # [m]
float64[] reference_velocity    # [m/s]
float64[] position_error        # x - x_r [m]
float64[] velocity_error        # x' - x_r' [m/s]
float64[] command               # as in ValveCommand
bool[] saturated
string[] parameter_names
float64[] parameter_estimates   # cylinder-major, len(name) * len(parameter_names)
float64[] load_force_estimate   # [N]
float64[] parameter_true        # the plant's true θ(t), same layout as parameter_estimates; analysis only (the law never reads it), empty where unknown
