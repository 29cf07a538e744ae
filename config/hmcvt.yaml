# HMCVT engagement-study bench (PHYSICS 1.2, 2.1-2.5, 3.1): diesel engine governed at
# 2200 r/min -> input shaft -> wet packs k1 (HM1) and k2 (HM2) -> output shaft ->
# powder brake giving the 300 N·m load.  ROS params-file format: every section is
# usable unchanged by its node (`--ros-args --params-file config/hmcvt.yaml`).
# SI units (rad/s, N·m, Pa, m, kg·m²); temperatures in °C.
#
# Calibration (how the [FITTED] values were found; pinned in test/test_calibration.py):
#   targets (HMCVT study, pack k1, program engage.yaml): peak friction torque 954 N·m at
#   3 MPa and 1352 N·m at 4 MPa, the same at 4 MPa for mu_slip 0.04/0.08/0.12, torque
#   rising 0.20 s after the valve command.
#   * The peak is the sliding torque just before lock-up, where the Stribeck law gives
#     mu -> mu_static: Tf = z*mu_s*Fn*r_m with Fn = p_ss*A - B*(stroke + y0), so it does not
#     depend on mu_slip.  z = 12 and r_m = 58.3 mm are taken from the separation-study pack
#     (the HMCVT geometry table is lost), mu_s = 0.14 -> z*mu_s*r_m = 0.09794 m.
#   * The two peaks fix Fn(4 MPa) = 13805 N and Fn(3 MPa) = 9741 N.  Their difference gives
#     the piston area A = 4064 N / (1 MPa * 0.991) = 4.10e-3 m² (0.991 = steady pressure /
#     set-point with the leakage below); the rest is the spring force at the kiss point,
#     B*(stroke + y0) = 2451 N (0.60 MPa equivalent).
#   * The 0.2 s torque delay is the fill time A*stroke/Q at Q = 5 L/min plus the valve lag:
#     stroke = 3.95 mm.  With B = 125 kN/m the preload displacement is y0 = 15.66 mm.
#   * Inertias I1 = 0.5 (engine + input) and I2 = 1.5 kg·m² (output + brake), PHYSICS 3.5.
#   * The Stribeck shape sigma = 2, w_s = 23 rad/s (PHYSICS 2.4a option) is flat at zero slip,
#     so the 1 kHz truth sample before lock-up is within 1 % of the lock-up torque.
#   `clutch-twin sweep --config config/hmcvt.yaml --program config/programs/engage.yaml
#   --vary solenoid_valve.k1.line_pressure=3e6,4e6 --vary clutch_plant.k1.mu_slip=0.04,0.08,0.12
#   --out DIR` prints the resulting figures.
/**:
  ros__parameters:
    packs: [k1, k2]
    device_period: 1.0e-3          # s; devices step and 1 kHz topics are sampled at this period
    watchdog_timeout: 0.2          # s; no command for this long while a program runs -> safe state

/**/solenoid_valve:
  ros__parameters:
    k1:
      valve_type: on_off
      line_pressure: 4.0e+6        # Pa; relief-valve setting (HMCVT study: 4 MPa)
      max_pressure: 6.0e+6         # Pa; above 6 MPa the friction pairs are damaged
      charge_flow: 8.333e-5        # m³/s = 5 L/min (HMCVT study)
      piston_area: 4.101e-3        # m²; [FITTED] see header
      spring_stiffness: 1.25e+5    # N/m; [ASSUMED]
      spring_preload: 0.015658     # m; [FITTED] y0
      stroke: 3.95e-3              # m; [FITTED] piston travel to the kiss point
      chamber_volume: 3.0e-5       # m³; [ASSUMED]
      bulk_modulus: 1.2e+9         # Pa; PHYSICS 3.5
      leak_coefficient: 1.5e-12    # m³/(s·Pa); [ASSUMED] steady pressure 0.9 % below set-point
      valve_pressure_drop: 5.0e+5  # Pa; [ASSUMED]
      drain_time_constant: 0.05    # s; [ASSUMED] gradual release
      valve_time_constant: 0.005   # s; [ASSUMED] solenoid lag
    k2:
      valve_type: on_off
      line_pressure: 4.0e+6
      max_pressure: 6.0e+6
      charge_flow: 8.333e-5
      piston_area: 4.101e-3
      spring_stiffness: 1.25e+5
      spring_preload: 0.015658
      stroke: 3.95e-3
      chamber_volume: 3.0e-5
      bulk_modulus: 1.2e+9
      leak_coefficient: 1.5e-12
      valve_pressure_drop: 5.0e+5
      drain_time_constant: 0.05
      valve_time_constant: 0.005

/**/clutch_plant:
  ros__parameters:
    physics_step: 1.0e-4           # s
    # The study's "initial speed of k1 1000 r/min" is the state at the engagement command: the
    # output side is speed-held at its initial speed (input 2200 r/min minus 1000 r/min slip,
    # over the k1 ratio) until k1 first carries a clamp force, so open-pack drag cannot spin it
    # up during the 3 s coast [ASSUMED: the rest of the transmission holds the output speed].
    hold: [output_shaft]
    hold_release: k1
    # The driveline network (README "The bench as a driveline network"): one mapping per
    # element, keyed by its name, with a type:.  truth/joint_states: one joint per inertia,
    # then one per clutch, in this order.
    motor:                         # engine flywheel           } I1 = 0.5 (PHYSICS 3.5)
      type: inertia
      J: 0.3                       # kg·m²
      w0: 230.383                  # rad/s = 2200 r/min (HMCVT study)
    input_shaft:                   # input shaft, pack drums   }
      type: inertia
      J: 0.2                       # kg·m²
      torque: input_coupling       # the input torque sensor measures the coupling's torque
    output_shaft:                  # output side               } I2 = 1.5 at k1 (PHYSICS 3.5):
      type: inertia
      J: 5.7                       # kg·m²                      } 6.0 / ratio² = 1.5
      torque: output_coupling
    brake:                         # powder-brake rotor        }
      type: inertia
      J: 0.3                       # kg·m²
    input_coupling: {type: rigid, a: motor, b: input_shaft}
    output_coupling: {type: rigid, a: output_shaft, b: brake}
    engine: {type: torque, at: motor, input: motor_torque}   # drive_motor's torque
    k1:
      type: wet_pack               # clamp force from solenoid_valve k1
      a: input_shaft
      b: output_shaft
      ratio: 2.0                   # HM1 path, input/output speed when locked [ASSUMED]
      initial_slip: 104.720        # rad/s = 1000 r/min initial slip of k1 (HMCVT study)
      friction_surfaces: 12
      r_outer: 0.06545             # m (130.9 mm OD)
      r_inner: 0.0505              # m (101.0 mm ID)
      friction_law: stribeck
      mu_static: 0.14              # copper-based sintered, 2 MPa, 60 °C (HMCVT study)
      mu_slip: 0.04
      stribeck_velocity: 23.0      # rad/s; [ASSUMED] PHYSICS 2.4a option 2
      stribeck_exponent: 2.0
      peak: 1.0
      drag_coefficient: 0.02       # N·m·s/rad; [ASSUMED] open-pack oil drag
      thermal:
        oil_temperature: 60.0      # °C (the study's friction data are at 60 °C)
        initial_temperature: 60.0
    k2:
      type: wet_pack
      a: input_shaft
      b: output_shaft
      ratio: 1.5                   # HM2 path: upshift [ASSUMED]
      friction_surfaces: 12
      r_outer: 0.06545
      r_inner: 0.0505
      friction_law: stribeck
      mu_static: 0.14
      mu_slip: 0.04
      stribeck_velocity: 23.0
      stribeck_exponent: 2.0
      peak: 1.0
      drag_coefficient: 0.02
      thermal:
        oil_temperature: 60.0
        initial_temperature: 60.0
    load: {type: brake, at: brake, input: brake_torque}       # powder_brake's torque

/**/drive_motor:
  ros__parameters:
    motor_type: diesel
    governed_speed: 230.383        # rad/s = 2200 r/min no-load governor set-point
    governor_droop: 0.03           # [ASSUMED]
    diesel_max_torque: 600.0       # N·m; [ASSUMED] tractor engine full-load torque
    diesel_friction_torque: 50.0   # N·m; [ASSUMED]
    idle_speed: 83.78              # rad/s = 800 r/min [ASSUMED]
    torque_time_constant: 0.01     # s; [ASSUMED] fuel-system lag

/**/powder_brake:
  ros__parameters:
    torque_per_amp: 2500.0         # N·m/A; [ASSUMED] 0.14 A -> 300 N·m with the offset below
    current_offset: 0.02           # A; [ASSUMED]
    rated_current: 2.0             # A; [ASSUMED]
    rated_torque: 5000.0           # N·m
    residual_torque: 0.0           # -; the HMCVT study gives none
    hysteresis: 0.0                # -; the HMCVT study gives none
    time_constant: 0.1             # s; PHYSICS 3.5
    max_slip_power: 1.0e+5         # W; [ASSUMED] the HMCVT bench's absorber has no rating given

/**/torque_speed_sensor:
  ros__parameters:
    torque_range: 2000.0           # N·m; a 2 kN·m sensor (the TR-1C's 1 kN·m saturates at the peak)
    accuracy: 0.001                # fraction of full scale (0.1 %)
    time_constant: 0.002           # s
    rate: 1000.0                   # Hz

/**/pressure_sensor:
  ros__parameters:
    range_max: 1.0e+7              # Pa
    accuracy: 0.0036               # fraction of full scale per internal sample (FS sensor 0.36 %)
    sample_rate: 9600.0            # Hz
    rate: 1000.0                   # Hz

/**/temperature_sensor:
  ros__parameters:
    range_min: -60.0               # °C (D4060A)
    range_max: 380.0
    time_constant: 0.1             # s (300 ms response read as a 95 % rise)
    rate: 10.0                     # Hz

/**/controller:
  ros__parameters:
    rate: 1000.0                   # Hz
    command_rate: 50.0             # Hz heartbeat
    status_rate: 10.0              # Hz
