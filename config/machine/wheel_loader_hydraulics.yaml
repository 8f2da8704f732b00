# Load-sensing working hydraulics of the small (~1.5 t) two-wheel loader (seed §5.1: M4-12 LS valve
# block with upstream compensators + A10VO variable pump, Bosch Rexroth).
# ASSUMPTIONS: the paper gives no hydraulic data and the M4-12 / A10VO data sheets could not be read
# (arc.md §5.2–5.3). Every number here is OUR plausible choice for a machine of this size, documented
# inline. Cylinder geometry (areas, strokes) is NOT repeated here: it comes from wheel_loader_arm.yaml.
# Exponents are written as e+N (YAML 1.1 reads 1.0e7 as a string).
hydraulics:
  pump:
    max_flow: 7.5e-4          # m³/s = 45 L/min (A10VO size 18 at ~2500 rpm)
    margin: 2.0e+6            # Pa, LS margin / stand-by 20 bar (typical 15–30 bar, arc.md §5.2)
    max_pressure: 2.0e+7      # Pa, pressure cut-off 200 bar
    lag: 0.03                 # s, swash-plate controller time constant
  compensator:
    pressure_drop: 1.0e+6     # Pa, Δp_c held across each meter-in edge (10 bar; < margin)
    lag: 0.002                # s, compensator spool lag (small fast spool; Hopsan default 0.01 s gives a
                              #    poorly damped boom oscillation together with the 30 ms pump lag)
    signal_band: 0.01         # LS signal + compensator engage over the first 1 % of spool opening
  bulk_modulus: 7.0e+8        # Pa, effective βe with hoses
  tank_pressure: 0.0          # Pa (gauge)
  sqrt_regularisation: 3.0e+5 # Pa, smooth-√ band (≈ 3 bar)
  sections:
    - name: boom              # 80/45 mm: 30 L/min in -> ≈ 0.10 m/s extending
      nominal_flow_head: 5.0e-4       # m³/s P→A at full spool (compensated)
      nominal_flow_rod: 3.5e-4        # m³/s P→B
      nominal_flow_head_out: 6.5e-4   # m³/s A→T at full spool and meter_out_rated_drop
      nominal_flow_rod_out: 5.0e-4    # m³/s B→T
      meter_out_rated_drop: 1.0e+7    # Pa (notches sized to hold overrunning loads, no counterbalance valve)
      dead_volume_head: 4.0e-4        # m³ (hoses + ports)
      dead_volume_rod: 4.0e-4
      overlap: 0.0
      spool: {enabled: true, natural_frequency: 80.0, damping: 0.8, saturation: 1.0}
      leakage: 2.0e-13                # m³/(s·Pa)
      viscous_friction: 2000.0        # N·s/m
      coulomb_friction: 300.0         # N
      coulomb_velocity: 0.005         # m/s
    - name: arm               # 63/36 mm: 25 L/min in
      nominal_flow_head: 4.2e-4
      nominal_flow_rod: 3.0e-4
      nominal_flow_head_out: 6.0e-4
      nominal_flow_rod_out: 4.5e-4
      meter_out_rated_drop: 1.0e+7
      dead_volume_head: 3.0e-4
      dead_volume_rod: 3.0e-4
      overlap: 0.0
      spool: {enabled: true, natural_frequency: 80.0, damping: 0.8, saturation: 1.0}
      leakage: 2.0e-13
      viscous_friction: 1500.0
      coulomb_friction: 200.0
      coulomb_velocity: 0.005
    - name: tilt              # 50/30 mm: 20 L/min in
      nominal_flow_head: 3.3e-4
      nominal_flow_rod: 2.4e-4
      nominal_flow_head_out: 5.0e-4
      nominal_flow_rod_out: 3.5e-4
      meter_out_rated_drop: 1.0e+7
      dead_volume_head: 2.5e-4
      dead_volume_rod: 2.5e-4
      overlap: 0.0
      spool: {enabled: true, natural_frequency: 80.0, damping: 0.8, saturation: 1.0}
      leakage: 2.0e-13
      viscous_friction: 1000.0
      coulomb_friction: 150.0
      coulomb_velocity: 0.005
  end_stops: {enabled: true, stiffness: 1.0e+8, damping: 1.0e+5}   # N/m, N·s/m
  pressure_limits:
    enabled: true
    cavitation_pressure: 0.0  # Pa
    relief_pressure: 2.5e+7   # Pa, port reliefs 250 bar (> pump cut-off)
    relief_override: 1.5e+6   # Pa, cracking 15 bar below
    relief_gain: 2.0e-10      # m³/(s·Pa)
  sensors:
    position_noise: 0.0
    velocity_noise: 0.0
    pressure_noise: 0.0
    position_quantisation: 0.0
    pressure_quantisation: 0.0
  substeps: 2                 # RK4 substeps per 1 ms control period (h = 0.5 ms)
  backend: auto               # auto | numba | python: compiled kernel (same bits) or the Python reference

# CAN mapping of the valve block and the sensors (ehm.hardware.config.CanConfig; frames and raw scaling
# in the DBC). Rates: spool commands and positions every 2 ms, pressures every 5 ms (the 1 Mbit/s bus
# cannot carry all ten frames every 1 ms: see the DBC comment). SI = scale * (DBC value) + offset.
can:
  dbc: config/machine/can/wheel_loader_valves.dbc
  command_mode: flow            # the lightweight / open-loop controllers command flows
  bus: {interface: socketcan, channel: can0, bitrate: 1000000, max_load: 0.6}
  heartbeat: Bridge_Heartbeat
  status: ECU_Status
  # flow_extend / flow_retract: the sections' calibrated compensated flow at full opening [m³/s] (the
  # data-sheet values, equal to nominal_flow_head / nominal_flow_rod above); currents of 24 V solenoids
  sections:
    - {name: boom, message: Valve_Boom, sign: 1, command_deadband: 0.002, current_min: 200.0, current_max: 700.0,
       ramp_up: 5.0e+4, ramp_down: 5.0e+4, flow_extend: 5.0e-4, flow_retract: 3.5e-4}
    # the arm section is plumbed the other way round: solenoid B extends the arm cylinder
    - {name: arm, message: Valve_Arm, sign: -1, command_deadband: 0.002, current_min: 200.0, current_max: 700.0,
       ramp_up: 5.0e+4, ramp_down: 5.0e+4, flow_extend: 4.2e-4, flow_retract: 3.0e-4}
    - {name: tilt, message: Valve_Tilt, sign: 1, command_deadband: 0.002, current_min: 200.0, current_max: 700.0,
       ramp_up: 5.0e+4, ramp_down: 5.0e+4, flow_extend: 3.3e-4, flow_retract: 2.4e-4}
  cylinders:
    - name: boom
      position: {message: Position_Boom, signal: Position, scale: 1.0e-3, offset: -0.0405, range: [-0.005, 0.455]}
      velocity: {message: Position_Boom, signal: Velocity, scale: 1.0e-3, offset: 0.0, range: [-1.0, 1.0]}
      head_pressure: {message: Pressure_Boom, signal: HeadPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
      rod_pressure: {message: Pressure_Boom, signal: RodPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
    - name: arm
      position: {message: Position_Arm, signal: Position, scale: 1.0e-3, offset: -0.0352, range: [-0.005, 0.405]}
      velocity: {message: Position_Arm, signal: Velocity, scale: 1.0e-3, offset: 0.0, range: [-1.0, 1.0]}
      head_pressure: {message: Pressure_Arm, signal: HeadPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
      rod_pressure: {message: Pressure_Arm, signal: RodPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
    - name: tilt
      position: {message: Position_Tilt, signal: Position, scale: 1.0e-3, offset: -0.0318, range: [-0.005, 0.305]}
      velocity: {message: Position_Tilt, signal: Velocity, scale: 1.0e-3, offset: 0.0, range: [-1.0, 1.0]}
      head_pressure: {message: Pressure_Tilt, signal: HeadPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
      rod_pressure: {message: Pressure_Tilt, signal: RodPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
  supply_pressure: {message: Pump_Pressures, signal: SupplyPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
  load_sensing_pressure: {message: Pump_Pressures, signal: LoadSensingPressure, scale: 1.0e+5, offset: 0.0, range: [-1.0e+5, 2.6e+7]}
  tank_pressure: 0.0            # Pa, not measured
  timeouts:
    command: 0.05               # s, no valid ValveCommand -> neutral frames
    sensor: 0.025               # s, 5 cycles of the 5 ms pressure frames
    ecu_status: 0.04
    heartbeat: 0.04
    reconnect: 0.5
  safety:
    enable_delay: 0.05
    max_lost_frames: 2
    stuck_time: 0.3             # s: an LS section starts to move only once the pump (30 ms lag) exceeds the load
    stuck_opening: 0.05
    stuck_velocity: 0.01
    end_margin: 0.002
    latch_faults: true
    recovery_time: 0.2
    error_passive: neutral
  ecu:
    valve_truth: {}
