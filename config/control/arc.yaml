# ARC (C1) / DRC (C2) motion controller for the proportional-valve single-cylinder rig (seed §4.1,
# Yao et al. 2000). Load with ehm.control.make_controller("arc" | "drc", load_yaml(this)["arc"], names).
# The nominal model below is the controller's own belief: the rig's DATA SHEET
# (config/machine/single_cylinder.yaml). The paper cases run it against the rig "as built"
# (config/machine/single_cylinder_as_built.yaml: +30 % mass, −25 % βe, −20 % valve gain, more friction and
# leakage); the controller never reads those numbers.
arc:
  k1: 80.0                  # 1/s, position-error filter z2 = ż1 + k1·z1
  k2: 10.0                  # 1/s, step-1 linear robust gain (F_hds1 = −k2·z2/θ1,min -> ≥ k2·m_max/m)
  k3: 30.0                  # 1/s, step-2 linear robust gain (u_cs2 = −k3·z3/(θ7,min·f_u))
  coulomb_velocity: 0.005   # m/s, S_f(v) = tanh(v/0.005): the data sheet's friction smoothing (single_cylinder.yaml)
  min_pressure_drop: 1.0e+5 # Pa, floor of ΔP under the valve square roots
  command_limit: 1.0        # normalised spool command limit
  use_measured_supply: true # take Ps/Pr from the measurement when present
  # z3 normalisation z̄3 = z3·θ1,n/κ (w3 = (θ1,n/κ)² = 1.1e-9 (m/s)²/N² with θ1,n = 1/150 kg):
  force_loop_rate: 200.0    # 1/s, κ: the rate the force loop closes at (k3·θ7/θ7,min ≈ 30..160 1/s plus u_cs1)
  # Yao's nonlinear robust terms F_hds2 = −h2²z2/(4ε2θ1,min), u_cs1 = −w3·h3²z3/(4ε3θ7,min f_u):
  robust_bound_step1: 4000.0   # m²/s³, ε2 (h2 ≈ 165 m/s² on the rig -> extra step-1 gain h2²/(4ε2) ≈ 1.7 1/s)
  robust_bound_step2: 3.0e+4   # m²/s³, ε3 (h3 ≈ 1e6..2e7 N/s -> extra step-2 rate w3·h3²/(4ε3) ≤ 4 1/s)
  model_error_bound: 2.0       # m/s², δ2: |Δ| (unmodelled friction shape, the plant's regularised √)
  force_rate_error_bound: 2.0e+3   # N/s, δ3: the reference-jerk term m̂·x⃛_r and the spool-model error
  spool:                    # the valve's data sheet: 120 rad/s, ζ 0.7 (config/machine/single_cylinder.yaml)
    natural_frequency: 120.0
    damping: 0.7
    enabled: true           # spool model ŝ in the regressor of θ7
    lead: 1.0               # u + (2ζ/ω)·u̇: the lag's first-order inverse (cut the load-estimate error at 4 s periods 17 % -> 5-9 %)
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
      # θ = [1/m, b_v/m, b_c/m, F_dn/m, βe, βe·Ci, βe·k_v]; θ̂(0) from the data sheet: m 150 kg,
      # b_v 1000 N·s/m, b_c 150 N, F_dn = −1471.5 N (gravity), βe 0.8 GPa, Ci 5e-13 m³/(s·Pa), k_v = 1.
      theta_initial: [6.6667e-3, 6.6667, 1.0, -9.81, 8.0e+8, 4.0e-4, 8.0e+8]
      # Ω_θ (documented bounds of what the rig can be): m ∈ [100, 300] kg, b_v ≤ 3000 N·s/m, b_c ≤ 500 N,
      # |F_dn| ≤ 4 kN, βe ∈ [0.3, 1.5] GPa, Ci ≤ 3e-12 m³/(s·Pa), k_v ∈ [0.5, 1.5].
      theta_min: [3.3333e-3, 0.0, 0.0, -40.0, 3.0e+8, 0.0, 1.5e+8]
      theta_max: [1.0e-2, 30.0, 5.0, 40.0, 1.5e+9, 4.5e-3, 2.25e+9]
      # normalised rates γ_i [-] (Γ_ii = γ_i·(θ_max,i − θ_min,i)²·1 s/m²)
      adaptation_rate: [2.0, 2.0, 2.0, 0.3, 0.5, 0.5, 0.5]
