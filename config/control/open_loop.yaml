# Open-loop feed-forward C3: Q = ẋ_r·A (A1 if ẋ_r ≥ 0 else A2), no feedback [m³/s].
open_loop:
  cylinders:
    boom: {head_area: 5.02655e-3, rod_area: 3.43612e-3, flow_limit: 6.667e-4}
    arm:  {head_area: 3.11725e-3, rod_area: 2.09937e-3, flow_limit: 6.667e-4}
    tilt: {head_area: 1.96350e-3, rod_area: 1.25664e-3, flow_limit: 6.667e-4}
    cylinder: {head_area: 3.11725e-3, rod_area: 2.15513e-3, flow_limit: 6.667e-4}
