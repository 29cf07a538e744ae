# Dry-clutch rig (dry-clutch NVH study, PHYSICS 1.3, 2.4c, 2.11, 3.3): engine (droop governor,
# full-load torque) -> flywheel / pressure plate I_e -> dry disc c1 (diaphragm spring + cushion
# clamp load set by its release actuator) -> disc I_c -> torsional damper k_d, c_d -> input
# shaft + reflected vehicle I_t -> flat-road rolling resistance T_r.  Launch from standstill:
# time zero is the kiss point (70 N); programs dry_fast.yaml / dry_slow.yaml close the clutch
# on the study's exponential profile in 1.2 s / 1.8 s.  ROS params-file format, SI units.
#
# Initial flywheel speed: clutch_plant.flywheel.w0 and the governor set-point
# drive_motor.governed_speed (both 209.44 rad/s = 2000 r/min here; 167.55 for 1600 r/min):
#   clutch-twin run --config config/dry_clutch_rig.yaml --program config/programs/dry_fast.yaml \
#     --set clutch_plant.flywheel.w0=167.55 --set drive_motor.governed_speed=167.55 --out DIR
#
# Calibration (the [FITTED] values; pinned in test/test_dry_clutch_rig.py) -- ONLY to the
# fast closure from 2000 r/min, whose published figures are: lock-up 1.1 s after the kiss
# point, clamp load 3.9 kN and friction torque 359 N·m at lock-up, lock-up speed 1053 r/min.
#   * mu: 359 N·m = 2 * mu * 3.9 kN * r_eff (r_eff 93.60 mm from ri/ro 75/110 mm) gives
#     mu_k = 0.4917 at lock-up (slip -> 0, W = 3.9 kN): the bilinear surrogate's mu_0 =
#     0.4917 - a_W * 3900 N = 0.4527 with a_W = 1e-5 1/N and a_v = -0.002 s/m [ASSUMED shape].
#   * Clamp load: the exponential profile with tau_w = closure/3 = 0.4 s [ASSUMED] reaches
#     3.9 kN at 1.1 s for W_max = 3.97 kN, set by the diaphragm/cushion series deflection
#     u_engaged (the actuator's 20 ms travel lag trims it to the value below).
#   * Lock-up time and speed: with T_f(t) fixed by mu and W(t), the engine's full-load torque
#     and the reflected vehicle inertia I_t are the two unknowns of the two targets (engine
#     speed falls 2000 -> 1053 r/min while the vehicle side rises 0 -> 1053 r/min in 1.1 s).
#     I_t is far above PHYSICS 3.3's 0.05 kg·m² default: that value cannot give a 1.1 s
#     slip phase at this torque level.
#   * The three [FITTED] values (u_engaged, I_t, full-load torque) are solved together for
#     lock-up time, clamp load and lock-up speed on the in-process run by
#     clutch_twin.bench.dry_rig.calibrate() (least squares, ~1 min): I_t = 2.28 kg·m²,
#     288.5 N·m, W_max = 3.97 kN.  Result: lock-up 1.100 s, 3.90 kN, 358.9 N·m, 1054.6 r/min.
#   * Everything else keeps PHYSICS 3.3 defaults (I_e 0.2, I_c 0.01 kg·m²) or is [ASSUMED].
/**:
  ros__parameters:
    packs: [c1]                    # the dry disc; its clamp force comes from clutch_actuator c1
    device_period: 1.0e-3          # s
    watchdog_timeout: 0.2          # s

/**/clutch_plant:
  ros__parameters:
    physics_step: 1.0e-4           # s
    flywheel: {type: inertia, J: 0.2, w0: 209.44}      # engine + flywheel + pressure plate + cover (PHYSICS 3.3)
    disc: {type: inertia, J: 0.01, w0: 0.0}            # clutch disc (PHYSICS 3.3)
    shaft: {type: inertia, J: 2.2769, w0: 0.0, torque: damper}  # input shaft + reflected vehicle [FITTED]
    damper: {type: spring, a: disc, b: shaft, c: 700.0, d: 2.0}  # torsional damper k_d N·m/rad, c_d N·m·s/rad [ASSUMED]
    engine: {type: torque, at: flywheel, input: motor_torque}
    c1:
      type: dry_disc
      a: flywheel
      b: disc
      faces: 2
      r_outer: 0.110               # m (PHYSICS 3.3 default)
      r_inner: 0.075               # m (PHYSICS 3.3 default)
      mu_static: 0.50              # after lock-up [ASSUMED]; capacity 2*0.5*W*r_eff
      mu_speeds: [0.0, 2.5, 5.0, 10.0, 15.0, 20.0, 25.0]       # m/s sliding speed at r_eff
      mu_loads: [0.0, 1000.0, 2000.0, 3000.0, 4000.0, 5000.0]  # N clamp load
      # mu_k = 0.4527 - 0.002*v + 1e-5*W sampled on the grid (rows: speeds), [FITTED] mu_0
      mu_table: [0.4527, 0.4627, 0.4727, 0.4827, 0.4927, 0.5027,
                 0.4477, 0.4577, 0.4677, 0.4777, 0.4877, 0.4977,
                 0.4427, 0.4527, 0.4627, 0.4727, 0.4827, 0.4927,
                 0.4327, 0.4427, 0.4527, 0.4627, 0.4727, 0.4827,
                 0.4227, 0.4327, 0.4427, 0.4527, 0.4627, 0.4727,
                 0.4127, 0.4227, 0.4327, 0.4427, 0.4527, 0.4627,
                 0.4027, 0.4127, 0.4227, 0.4327, 0.4427, 0.4527]
    road:
      type: road_load              # flat road, rolling resistance only [ASSUMED mid-size car]
      at: shaft
      vehicle_mass: 1400.0
      rolling_coefficient: 0.012
      wheel_radius: 0.30
      total_ratio: 13.0            # -> T_r = 3.80 N·m at the shaft

/**/clutch_actuator:
  ros__parameters:
    c1:
      time_constant: 0.02          # s; release-actuator travel lag [ASSUMED]
      command_map: load            # command = clamp-load demand / W_max
      initial_command: 0.017635    # 70 N kiss-point load / W_max 3969 N (the run starts at the kiss point)
      clamp_load:                  # diaphragm (Almen-Laszlo) in series with the cushion [ASSUMED]
        youngs_modulus: 2.06e+11
        poisson: 0.30
        d_outer: 0.215
        d_inner: 0.165
        thickness: 2.8e-3
        cone_height: 3.6e-3
        cushion_bottom_force: 3000.0
        cushion_bottom_deflection: 0.8e-3
        cushion_exponent: 2.0
        cushion_bottom_stiffness: 5.0e+7
        u_engaged: 4.4637e-3       # m; [FITTED] W_max = 3.97 kN
        lever: 4.0
        release_travel: 0.022

/**/drive_motor:
  ros__parameters:
    motor_type: diesel             # engine with a droop governor (the launch holds full load)
    governed_speed: 209.44         # rad/s; set-point = initial flywheel speed (2000 r/min)
    governor_droop: 0.08
    diesel_max_torque: 288.54      # N·m; [FITTED] full-load torque at 1000-2000 r/min
    diesel_friction_torque: 20.0   # N·m [ASSUMED]
    idle_speed: 83.78              # rad/s (800 r/min) [ASSUMED]
    torque_time_constant: 0.01     # s [ASSUMED]

/**/clamp_load_sensor:
  ros__parameters:
    range_max: 1.0e+4              # N [ASSUMED]
    accuracy: 0.002
    time_constant: 0.001
    resolution: 1.0
    rate: 1000.0

/**/torque_speed_sensor:
  ros__parameters:
    input_at: flywheel             # engine side (Hall sensor on the crank trigger wheel)
    output_at: shaft               # gearbox input shaft
    torque_range: 1000.0
    rate: 1000.0
