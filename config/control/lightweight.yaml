# Lightweight controller (seed §4.2, eqs 4.15–4.16) for pressure-compensated (upstream compensator)
# valve sections: v = ẋ_r + kp·(x_r − x) + kv·(ẋ_r − ẋ), Q = v·A (A1 if ẋ_r ≥ 0 else A2) [m³/s].
lightweight:
  kp: 2.0      # 1/s. Bounded by the arm's lightly damped hydraulic modes (boom ω_h ≈ 33 rad/s, ζ ≈ 0.06 with
               # compensated meter-in = a flow source, plus 80 rad/s spools): kp = 5 limit-cycles at ~4.5 Hz after
               # moves at 4 of 6 probed hold poses, 2.5 at 2, 2.0 at 1 (arm high and far out, (2.4, 1.4) m)
  kv: 0.0      # - (velocity feedback off by default: ẋ on a flow-fed cylinder is noisy/derivative-like)
  cylinders:
    # areas from config/machine/wheel_loader_arm.yaml bores/rods; flow_limit: assumed 40 L/min per
    # section (M4-12 section rating NOT verified, arc.md §5.3)
    boom: {head_area: 5.02655e-3, rod_area: 3.43612e-3, flow_limit: 6.667e-4}
    arm:  {head_area: 3.11725e-3, rod_area: 2.09937e-3, flow_limit: 6.667e-4}
    tilt: {head_area: 1.96350e-3, rod_area: 1.25664e-3, flow_limit: 6.667e-4}
    cylinder: {head_area: 3.11725e-3, rod_area: 2.15513e-3, flow_limit: 6.667e-4}
