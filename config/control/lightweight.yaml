# Lightweight controller (seed §4.2, eqs 4.15–4.16) for pressure-compensated (upstream compensator) valve
# sections: v = ẋ_r + kp·(x_r − x) + kv·(ẋ_r − ẋ_f) − g(x)·F̃_h, Q = v·A (A1 if ẋ_r ≥ 0 else A2) [m³/s].
# ẋ_f: measured velocity through a first-order filter; F̃_h: high-passed hydraulic force A1·P1 − A2·P2;
# g(x) = 2ζ_p/√(k_h(x)·m_eff) adds the damping ratio ζ_p to the flow-fed cylinder's hydraulic mode
# (k_h(x) = βe·(A1²/V1 + A2²/V2) from the data-sheet volumes: scheduled over the pose).
lightweight:
  kp: 4.0                 # 1/s
  kv: 0.1                 # -, on the filtered velocity (0.3, or 0.1 with T_v = 3 ms: limit cycles at boom-down corners)
  velocity_filter: 0.03   # s, T_v of the velocity filter
  pressure_damping: 0.3   # -, ζ_p added to the hydraulic mode (0: no pressure feedback, no pressures read)
  pressure_filter: 5.0    # rad/s, high-pass corner: loads slower than this pass (the position loop holds them)
  bulk_modulus: 7.0e+8    # Pa, data-sheet βe (config/machine/wheel_loader_hydraulics.yaml)
  cylinders:
    # areas and strokes from config/machine/wheel_loader_arm.yaml, dead volumes from the hydraulics' data sheet;
    # flow_limit: assumed 40 L/min per section (M4-12 section rating NOT verified, arc.md §5.3);
    # effective_mass: the arm's inertia seen by each cylinder alone (M_qq/(dx/dq)², 50 kg payload), geometric
    # mean over 44 reachable poses (range boom 6.7–21.6 t, arm 2.5–8.0 t, tilt 0.24–0.72 t)
    boom: {head_area: 5.02655e-3, rod_area: 3.43612e-3, flow_limit: 6.667e-4, stroke: 0.45,
           dead_volume_head: 4.0e-4, dead_volume_rod: 4.0e-4, effective_mass: 11200.0}
    arm:  {head_area: 3.11725e-3, rod_area: 2.09937e-3, flow_limit: 6.667e-4, stroke: 0.40,
           dead_volume_head: 3.0e-4, dead_volume_rod: 3.0e-4, effective_mass: 3300.0}
    tilt: {head_area: 1.96350e-3, rod_area: 1.25664e-3, flow_limit: 6.667e-4, stroke: 0.30,
           dead_volume_head: 2.5e-4, dead_volume_rod: 2.5e-4, effective_mass: 300.0}
    # the single-cylinder rig (no pressure feedback: effective_mass 0)
    cylinder: {head_area: 3.11725e-3, rod_area: 2.15513e-3, flow_limit: 6.667e-4, stroke: 0.5,
               dead_volume_head: 3.0e-4, dead_volume_rod: 3.0e-4, effective_mass: 0.0}
