# ARC (C1) / DRC (C2) motion controller for the proportional-valve single-cylinder rig (seed §4.1).
# Load with ehm.control.make_controller("arc" | "drc", load_yaml(this)["arc"], names).
# The nominal model below is the controller's own belief (data-sheet numbers of the rig, see
# config/machine/single_cylinder.yaml); it is deliberately a separate copy of the plant's values.
# Gains were tuned on the simulated rig (spool 120 rad/s, ζ 0.7, NOT in the controller model) for
# stability with a ±30 % mismatched nominal model and a 1 kN load step; see the control report.
arc:
  k1: 80.0                  # 1/s, position-error filter z2 = ż1 + k1·z1
  k2: 10.0                  # 1/s, step-1 robust gain (F_hds = −k2·z2/θ1,min -> ≥ k2·m_max/m)
  k3: 30.0                  # 1/s, step-2 robust gain (u_s = −k3·z3/(θ5,min·f_u))
  coulomb_velocity: 0.02    # m/s, S_f(v) = tanh(v/0.02): kept moderate (∂S_f/∂v enters Ḟ_hdc)
  min_pressure_drop: 1.0e+5 # Pa, floor of ΔP under the valve square roots
  command_limit: 1.0        # normalised spool command limit
  use_measured_supply: true # take Ps/Pr from the measurement when present
  force_error_weight: 1.0e-9  # (m/s)²/N², Lyapunov weight w3 of z3 (≈ (θ1/κ)², κ ≈ 200 1/s)
  adapt: true               # "drc" forces false
  cylinders:
    cylinder:
      head_area: 3.11725e-3           # m², bore 63 mm
      rod_area: 2.15513e-3            # m², rod 35 mm
      head_volume_at_zero: 3.0e-4     # m³, V01 (dead volume at x = 0)
      rod_volume_at_zero: 1.37757e-3  # m³, V02 = dead 3e-4 + A2·0.5 m stroke
      flow_gain_head: 3.564e-7        # m³/(s·√Pa), kq1 at u = 1 (40 L/min at 35 bar per edge)
      flow_gain_rod: 3.564e-7         # m³/(s·√Pa), kq2
      supply_pressure: 1.0e+7         # Pa, nominal Ps (used if the measurement has none)
      tank_pressure: 0.0              # Pa, nominal Pr
      # θ = [1/m, b_v/m, b_c/m, F_dn/m, βe, βe·Ci]; θ̂(0) from m 150 kg, b_v 1000 N·s/m, b_c 150 N,
      # F_dn = −1471.5 N (gravity), βe 0.8 GPa, Ci 5e-13 m³/(s·Pa).
      theta_initial: [6.6667e-3, 6.6667, 1.0, -9.81, 8.0e+8, 4.0e-4]
      # Ω_θ from m ∈ [50, 400] kg, b_v ≤ 4000 N·s/m, b_c ≤ 600 N, |F_dn| ≤ 5 kN, βe ∈ [0.2, 2] GPa,
      # Ci ≤ 5e-12 m³/(s·Pa).
      theta_min: [2.5e-3, 0.0, 0.0, -100.0, 2.0e+8, 0.0]
      theta_max: [2.0e-2, 80.0, 12.0, 100.0, 2.0e+9, 1.0e-2]
      # Γ: only F_dn/m is adapted by default. Adapting 1/m, b_v/m, b_c/m or βe with the unmodelled
      # 120 rad/s spool lag made the −30 % mismatch case burst into saturation (see report).
      adaptation_rate: [0.0, 0.0, 0.0, 2000.0, 0.0, 0.0]
