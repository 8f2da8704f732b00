# Hydraulic state of the actuation layer.
std_msgs/Header header
string[] name
float64[] head_pressure      # [Pa]
float64[] rod_pressure       # [Pa]
float64[] head_flow          # into the head chamber [m^3/s]
float64[] rod_flow           # out of the rod chamber [m^3/s]
float64 supply_pressure      # [Pa] (pump pressure for a load-sensing circuit)
float64 pump_flow            # [m^3/s]
float64 load_sensing_pressure  # [Pa]
float64 tipping_moment       # static tipping moment about the front axle [N m] (0 where not modelled)
float64 tank_pressure        # [Pa] (return line; the controllers' nominal models read it from here)
