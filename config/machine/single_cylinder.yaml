# Single-cylinder test rig (seed §5.2, Cases 1 and 2): the "true" machine of the simulated plant.
# Units SI. These are OUR documented assumptions for a realistic rig (arc.md §3), not data of the paper's rig.
# A controller's nominal model lives elsewhere (config/scenarios/...): the mismatch is deliberate.
plant:
  geometry:
    bore: 0.063              # m, piston 63 mm   -> A1 = 3.117e-3 m²
    rod: 0.035               # m, rod 35 mm      -> A2 = 2.155e-3 m²
    stroke: 0.5              # m
    retracted_length: 0.0    # m (rig without pins)
  dead_volume_head: 3.0e-4   # m³, hose + port volume on the head side at x = 0 (0.3 L)
  dead_volume_rod: 3.0e-4    # m³, same on the rod side at x = stroke
  bulk_modulus: 8.0e+8        # Pa, effective βe with hoses/air (arc.md §3.2: 0.2–1.0 GPa in rigs)
  mass: 150.0                # kg, moving mass (piston, rod, sledge + payload)
  constant_load: -1471.5     # N, gravity on the 150 kg mass lifted vertically (pushes the rod in)
  leakage: 5.0e-13           # m³/(s·Pa), internal leakage Ci (0.15 L/min at 5 MPa)
  viscous_friction: 1000.0   # N·s/m
  coulomb_friction: 150.0    # N, amplitude Fc of Fc·tanh(ẋ/vc)
  coulomb_velocity: 0.005    # m/s, smoothing vc of the Coulomb term
  valve:
    # 40 L/min at 35 bar per edge (servo-style rating, like the SMISMO rig valve: 40 L/min at 3.5 MPa):
    # kq = 6.667e-4 m³/s / sqrt(3.5e+6 Pa) = 3.564e-7 m³/(s·√Pa); symmetric spool (kq1 = kq2).
    # At Ps = 10 MPa and a typical 3 MPa load this gives ~0.3 m/s extension at u = 1.
    kq1: 3.564e-7
    kq2: 3.564e-7
    supply_pressure: 1.0e+7   # Pa, constant-pressure supply Ps (100 bar)
    tank_pressure: 0.0       # Pa, Pr (gauge)
    sqrt_regularisation: 4.0e+5   # Pa, δ of the smooth √ (cubic band ±4 bar, exact √ outside; Chrono: 2 bar)
    overlap: 0.0             # fraction of travel; 0 = critical centre (set e.g. 0.05 to test deadband)
    spool:
      enabled: true
      natural_frequency: 120.0   # rad/s (≈ 19 Hz, a proportional valve; SMISMO: 86–91 rad/s)
      damping: 0.7
      saturation: 1.0
  end_stops:
    enabled: true
    stiffness: 1.0e+8         # N/m (1 mm penetration per 100 kN)
    damping: 1.0e+5           # N·s/m
  pressure_limits:
    enabled: true
    cavitation_pressure: 0.0     # Pa, floor of the chamber pressures
    relief_pressure: 1.6e+7       # Pa, hard upper bound (160 bar)
    relief_override: 1.0e+6       # Pa, relief starts to crack 10 bar below
    relief_gain: 2.5e-10         # m³/(s·Pa): 15 L/min at full override (kept non-stiff for h = 1 ms)
  sensors:
    position_noise: 0.0          # m (e.g. 1e-5 for a magnetostrictive sensor)
    velocity_noise: 0.0          # m/s
    pressure_noise: 0.0          # Pa (e.g. 2e+4)
    position_quantisation: 0.0   # m (e.g. 1e-6)
    pressure_quantisation: 0.0   # Pa (e.g. 1e+3)
  substeps: 1                # RK4 substeps per control period (1 kHz control -> h = 1 ms)

# Seed Case 2 disturbance (for scenarios; positive pushes the rod out):
#   ForceProfile.from_mapping(load_yaml(...)["case2_disturbance"])
case2_disturbance:
  components:
    - {kind: step, amplitude: 1000.0, start_time: 2.0}   # N, s
