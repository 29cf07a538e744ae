# Centrifugal-clutch dynamometer of the centrifugal judder study (PHYSICS 1.3, 2.12, 3.4):
# speed-controlled drive motor -> CVT reduction -> spider with three shoes (shoe_clutch) ->
# drum -> torsional compliance -> torque-controlled load motor; torque meter and tachometers,
# IR thermometer on the drum, two housing accelerometers (vertical, horizontal) at 5120 Hz.
# Run:  clutch-twin run --config config/centrifugal_dyno.yaml \
#         --program config/programs/judder_100.yaml --out bags/judder [--set clutch_plant.clutch.lining=2]
# ROS params-file format, SI units (temperatures degC).  [ASSUMED]: from no source.
# Calibrated (README "Centrifugal-clutch dynamometer"): shaft.c from the 7 ms judder period;
# linings.yaml mu_high_speed from the ~8 N*m first-cycle torque.  Everything else is either
# from the study or assumed, and the other observations are predictions.
/**:
  ros__parameters:
    bench: centrifugal_dyno
    device_period: 1.0e-3          # s
    record_accelerometers: true    # false: no sensors/acceleration/* (the 100-cycle run)

/**/clutch_plant:
  ros__parameters:
    physics_step: 1.0e-4
    interlock_speed: 900.0         # rad/s
    # drive motor rotor and CVT drive pulley [ASSUMED]; idle 1650 r/min (PHYSICS 3.4)
    drive: {type: inertia, J: 0.02, w0: 172.788}
    # CVT as a fixed reduction 2.5 = 67 Hz / 27 Hz (drive 4020 r/min, clutch ~1600 r/min) [ASSUMED]
    belt: {type: gear, a: drive, b: spider, ratio: 2.5}
    spider: {type: inertia, J: 0.003, w0: 69.115}    # spider + 3 shoes of 0.223 kg [ASSUMED J]
    drum: {type: inertia, J: 0.004, w0: 0.0}         # SPCC drum, r = 65 mm, ~0.6 kg [ASSUMED]
    load: {type: inertia, J: 0.2, w0: 0.0, torque: shaft}   # load-motor rotor + hub [ASSUMED]
    clutch:
      type: shoe_clutch            # Table 2 geometry by default (PHYSICS 3.4)
      a: spider
      b: drum
      lining: 7                    # config/linings.yaml code (1-18)
      thermal:
        drum_mass: 0.6             # kg [ASSUMED]
        heat_transfer: 40.0        # W/(m^2 K), air [ASSUMED]
        ambient_temperature: 26.0  # degC (the study)
        initial_temperature: 26.0
    # drum-to-load-motor shaft: c CALIBRATED so that the drum on the shaft against the load
    # rings at 144 Hz (the study's 7 ms judder period); d [ASSUMED], light damping
    shaft: {type: spring, a: drum, b: load, c: 3230.0, d: 0.05}
    motor: {type: torque, at: drive, input: motor_torque}
    dyno: {type: torque, at: load, input: load_torque}

/**/drive_motor:
  ros__parameters:
    motor_type: electric
    rated_power: 7.5e+3            # W [ASSUMED]
    max_speed: 838.0               # rad/s (8000 r/min) [ASSUMED]
    max_torque: 40.0               # N m [ASSUMED]
    speed_kp: 2.0                  # N m s/rad [ASSUMED]
    speed_ki: 40.0                 # N m/rad [ASSUMED]
    torque_time_constant: 0.005

/**/load_motor:
  ros__parameters:
    max_torque: 50.0               # N m [ASSUMED]
    torque_time_constant: 0.005    # s [ASSUMED]
    speed_band: 1.0                # rad/s
    torque_command: 2.2            # N m absorbed until a program sets it

/**/torque_speed_sensor:
  ros__parameters:
    output_at: load                # torque meter and load tachometer on the load shaft
    drive_at: drive
    spider_at: spider
    drum_at: drum
    clutch: clutch
    torque_range: 50.0             # N m [ASSUMED]
    accuracy: 0.001
    time_constant: 0.001
    rate: 1000.0
    torque_resolution: 0.01

/**/temperature_sensor:
  ros__parameters:
    at: clutch                     # the IR reads the drum temperature of this element
    label: drum                    # -> sensors/temperature/drum
    range_min: -60.0
    range_max: 380.0
    time_constant: 0.1
    rate: 10.0

/**/accelerometer:
  ros__parameters:
    vertical:                      # PCB 352C68, +-50 g
      axis: vertical
      natural_frequency: 320.0     # Hz [ASSUMED]
      range: 490.0
    horizontal:                    # PCB 352C22, +-500 g
      axis: horizontal
      natural_frequency: 240.0     # Hz [ASSUMED]
      range: 4900.0

/**/controller:
  ros__parameters:
    rate: 1000.0
