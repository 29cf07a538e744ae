# Separation-study bench with its drive train (PHYSICS 1.1): 45 kW variable drive motor ->
# flexible coupling (torsional spring-damper) -> input shaft -> one wet pack k1 (6 paper-based
# friction plates, 7 steel plates, ratio 1) -> output shaft -> CZ-500 magnetic powder brake.
# The same bench as single_clutch.yaml except the coupling, which single_clutch.yaml takes
# as rigid.  Piston load 1.0 MPa in the tests; program config/programs/separation.yaml.
# ROS params-file format; SI units, temperatures in °C.  Values marked [ASSUMED] come from
# no source (PHYSICS 3.5 defaults).
/**:
  ros__parameters:
    packs: [k1]
    device_period: 1.0e-3          # s
    watchdog_timeout: 0.2          # s

/**/solenoid_valve:
  ros__parameters:
    k1:
      valve_type: on_off
      line_pressure: 1.0e+6        # Pa; piston load of the separation tests
      max_pressure: 6.0e+6         # Pa
      charge_flow: 8.333e-5        # m³/s; [ASSUMED] 5 L/min auxiliary pump
      piston_area: 2.5e-3          # m²; [ASSUMED] sized so 1.0 MPa gives ~400 N·m, within what the
                                   #     45 kW drive can slip at 720 r/min (597 N·m there)
      spring_stiffness: 5.0e+4     # N/m; [ASSUMED]
      spring_preload: 0.017        # m; [ASSUMED] kiss point at 0.4 MPa
      stroke: 3.0e-3               # m; 6 friction pairs x 0.5 mm nominal gap (PHYSICS 3.2)
      chamber_volume: 2.0e-5       # m³; [ASSUMED]
      bulk_modulus: 1.2e+9         # Pa
      leak_coefficient: 1.5e-12    # m³/(s·Pa); [ASSUMED]
      valve_pressure_drop: 2.0e+5  # Pa; [ASSUMED]
      drain_time_constant: 0.05    # s; gradual decline (separation study)
      valve_time_constant: 0.005   # s; [ASSUMED]

/**/clutch_plant:
  ros__parameters:
    physics_step: 1.0e-4
    # The driveline network (README "The bench as a driveline network").
    motor: {type: inertia, J: 0.35, w0: 0.0}          # kg·m²; [ASSUMED] 45 kW motor rotor
    input_shaft: {type: inertia, J: 0.05, w0: 0.0, torque: input_coupling}  # [ASSUMED] shaft, drum
    output_shaft: {type: inertia, J: 0.05, w0: 0.0, torque: output_coupling}  # [ASSUMED] hub, shaft, sensor
    brake: {type: inertia, J: 0.25}                   # kg·m²; [ASSUMED] CZ-500 rotor
    input_coupling:                # flexible coupling between motor and input shaft
      type: spring
      a: motor
      b: input_shaft
      c: 2.0e+4                    # N·m/rad; [ASSUMED] dynamic torsional stiffness of an elastomer
                                   #   jaw coupling for ~600 N·m (coupled mode ~108 Hz)
      d: 5.0                       # N·m·s/rad; [ASSUMED] damping ratio ~0.08 of that mode
    output_coupling: {type: rigid, a: output_shaft, b: brake}
    drive: {type: torque, at: motor, input: motor_torque}
    k1:
      type: wet_pack               # clamp force from solenoid_valve k1
      a: input_shaft
      b: output_shaft
      ratio: 1.0
      friction_surfaces: 12        # 6 friction plates x 2 faces
      r_outer: 0.06545             # m (friction plate OD 130.9 mm)
      r_inner: 0.0505              # m (friction plate ID 101.0 mm)
      friction_law: temperature    # PHYSICS 2.4b table x Stribeck shape
      mu_static: 0.38              # sets only the slipping/sticking ratio for the shape
      mu_slip: 0.34                # [ASSUMED] 10 % Stribeck drop
      stribeck_velocity: 10.0      # rad/s
      stribeck_exponent: 1.0
      peak: 1.0
      drag_coefficient: 0.05       # N·m·s/rad; [ASSUMED] MOTUL oil shear, open pack
      thermal:
        steel_plates: 7
        friction_plates: 6
        steel_plate_mass: 0.680    # kg (Table 1)
        friction_plate_mass: 0.292 # kg (Table 1)
        steel_specific_heat: 450.0
        friction_specific_heat: 1500.0   # [ASSUMED]
        steel_conductivity: 50.0
        steel_density: 7850.0
        friction_conductivity: 0.9
        friction_density: 2500.0
        oil_heat_transfer: 1000.0  # W/(m²·K); [ASSUMED] 500-2000
        oil_temperature: 20.0      # °C ambient of the FE runs
        initial_temperature: 20.0
    load: {type: brake, at: brake, input: brake_torque}

/**/drive_motor:
  ros__parameters:
    motor_type: electric
    rated_power: 45.0e+3           # W
    max_speed: 523.6               # rad/s = 5000 r/min
    max_torque: 2000.0             # N·m
    speed_kp: 20.0
    speed_ki: 400.0
    torque_time_constant: 0.005

/**/powder_brake:
  ros__parameters:
    torque_per_amp: 1800.0         # N·m/A; [ASSUMED]
    current_offset: 0.1            # A; [ASSUMED]
    rated_current: 3.0             # A; [ASSUMED]
    rated_torque: 5000.0           # N·m (CZ-500)
    residual_torque: 0.01          # [ASSUMED]
    hysteresis: 0.03               # [ASSUMED]
    time_constant: 0.1             # s
    max_slip_power: 45.0e+3        # W (CZ-500)

/**/torque_speed_sensor:
  ros__parameters:
    torque_range: 1000.0           # N·m (TR-1C)
    accuracy: 0.001
    time_constant: 0.002
    rate: 1000.0

/**/pressure_sensor:
  ros__parameters:
    range_max: 1.0e+7
    accuracy: 0.0036
    sample_rate: 9600.0
    rate: 1000.0

/**/temperature_sensor:
  ros__parameters:
    range_min: -60.0
    range_max: 380.0
    time_constant: 0.1
    rate: 10.0
