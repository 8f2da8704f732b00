# Single-cylinder rig "AS BUILT" (issue 21): the machine the paper cases run against. It differs from the
# rig's data sheet (config/machine/single_cylinder.yaml, which is also the controllers' nominal model in
# config/control/*.yaml) by documented amounts, as a real rig differs from its data sheet:
#   moving mass   150 -> 195 kg   (+30 %: sledge + 45 kg payload plate not on the data sheet)
#   constant load -1471.5 -> -1912.95 N (gravity on the 195 kg, lifted vertically)
#   bulk modulus  0.8 -> 0.6 GPa  (-25 %: entrained air, long hoses)
#   valve kq1/kq2 3.564e-7 -> 2.851e-7 m³/(s·√Pa) (-20 %: weaker valve than its rating)
#   viscous       1000 -> 1300 N·s/m (+30 %), Coulomb 150 -> 200 N (+33 %, new seals)
#   leakage       5e-13 -> 7e-13 m³/(s·Pa) (+40 %)
# Everything else (geometry, volumes, spool, supply, limits, sensors, CAN) is the data sheet's.
plant:
  geometry:
    bore: 0.063              # m, piston 63 mm   -> A1 = 3.117e-3 m²
    rod: 0.035               # m, rod 35 mm      -> A2 = 2.155e-3 m²
    stroke: 0.5              # m
    retracted_length: 0.0    # m (rig without pins)
  dead_volume_head: 3.0e-4   # m³, hose + port volume on the head side at x = 0 (0.3 L)
  dead_volume_rod: 3.0e-4    # m³, same on the rod side at x = stroke
  bulk_modulus: 6.0e+8        # Pa, effective βe with hoses/air (arc.md §3.2: 0.2–1.0 GPa in rigs)
  mass: 195.0                # kg, moving mass (piston, rod, sledge + payload)
  constant_load: -1912.95    # N, gravity on the 195 kg mass lifted vertically (pushes the rod in)
  leakage: 7.0e-13           # m³/(s·Pa), internal leakage Ci (0.15 L/min at 5 MPa)
  viscous_friction: 1300.0   # N·s/m
  coulomb_friction: 200.0    # N, amplitude Fc of Fc·tanh(ẋ/vc)
  coulomb_velocity: 0.005    # m/s, smoothing vc of the Coulomb term
  valve:
    # 40 L/min at 35 bar per edge (servo-style rating, like the SMISMO rig valve: 40 L/min at 3.5 MPa):
    # kq = 6.667e-4 m³/s / sqrt(3.5e+6 Pa) = 3.564e-7 m³/(s·√Pa); symmetric spool (kq1 = kq2).
    # At Ps = 10 MPa and a typical 3 MPa load this gives ~0.3 m/s extension at u = 1.
    kq1: 2.851e-7
    kq2: 2.851e-7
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

# CAN mapping of the rig (ehm.hardware.config.CanConfig; frames and raw scaling in the DBC). The bridge
# sends per-section solenoid currents, reads the sensors; the simulated ECU (python -m ehm.hardware.ecu)
# plays the rig behind the bus. SI value of a sensor = scale * (DBC physical value) + offset.
can:
  dbc: config/machine/can/single_cylinder_rig.dbc
  command_mode: spool           # the controller's ValveCommand mode for this machine
  bus: {interface: socketcan, channel: can0, bitrate: 1000000, max_load: 0.6}
  heartbeat: Bridge_Heartbeat
  status: ECU_Status
  sections:
    - name: cylinder
      message: Valve_Cylinder
      sign: 1                   # solenoid A extends
      command_deadband: 0.002   # |u| below this -> neutral
      current_min: 300.0        # mA, spool starts to meter here (deadband compensation: u -> 300 + |u|*900)
      current_max: 1200.0       # mA at full opening (12 V proportional solenoid)
      # mA/s: full travel in 4.5 ms, faster than the spool itself (omega = 120 rad/s -> 8 ms time
      # constant), so the ramps do not slow the closed loop; they only cut steps off the solenoid
      ramp_up: 2.0e+5
      ramp_down: 2.0e+5
  cylinders:
    - name: cylinder
      # magnetostrictive sensor: the magnet at the fully retracted rod reads 30.0 mm
      position: {message: Position_Cylinder, signal: Position, scale: 1.0e-3, offset: -0.030, range: [-0.005, 0.505]}
      velocity: {message: Position_Cylinder, signal: Velocity, scale: 1.0e-3, offset: 0.0, range: [-1.5, 1.5]}
      head_pressure: {message: Pressure_Cylinder, signal: HeadPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 1.7e+7]}
      rod_pressure: {message: Pressure_Cylinder, signal: RodPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 1.7e+7]}
  supply_pressure: {message: Pressure_Cylinder, signal: SupplyPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 1.7e+7]}
  load_sensing_pressure: null   # constant-pressure supply: no LS signal
  tank_pressure: 0.0            # Pa, not measured
  timeouts:
    command: 0.05               # s, no valid ValveCommand -> neutral frames (the actuation node's input_timeout)
    sensor: 0.02                # s, 20 cycles of the 1 ms sensor frames (margin for a non-real-time OS)
    ecu_status: 0.04            # s, 4 cycles of ECU_Status
    heartbeat: 0.04             # s, 4 heartbeat cycles: the ECU's watchdog on the bridge
    reconnect: 0.5              # s between attempts to reopen a failed bus
  safety:
    enable_delay: 0.05          # s all enable conditions must hold
    max_lost_frames: 2          # counter steps up to 3 tolerated (and counted)
    stuck_time: 0.1             # s without a position change while motion is expected
    stuck_opening: 0.05         # at this opening the rig moves >= 10 mm/s: 1 um (one count) in < 0.1 ms
    stuck_velocity: 0.01        # m/s measured while the position does not change -> stuck
    end_margin: 0.002           # m, no stuck check when driven into an end stop within this
    latch_faults: true          # a fault stays until reset
    recovery_time: 0.2          # s (only with latch_faults false)
    error_passive: neutral
  ecu:
    valve_truth: {}             # simulated ECU: the valve's true current characteristic = the calibration
