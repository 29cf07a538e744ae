# Tolerances for the README walk-through "Validate against your bench": the twin
# (config/single_clutch.yaml, program example_launch.yaml) against the DAQ export
# config/csv_maps/example_bench.csv imported with example_map.yaml.  The measured bag has
# the sensor topics and the DAQ's slip/clutch-torque channels on truth/joint_states (k1).
# Keys: see config/compare/default_spec.yaml.
signals:
  - name: torque_k1
    topic: truth/joint_states
    joint: k1
    field: effort
    tolerance: {nrmse: 0.2, peak: 0.15}
  - name: speed_output
    topic: sensors/torque_speed/output
    field: velocity
    tolerance: {nrmse: 0.1}
  - name: pressure_k1
    topic: sensors/pressure/k1
    field: fluid_pressure
    tolerance: {nrmse: 0.05}
  - name: temperature_k1
    topic: sensors/temperature/k1
    field: temperature
    tolerance: {max_abs: 3.0}

alignment:
  method: event
  event: {topic: valve/k1/command, field: data, kind: rising, threshold: 0.5}

clutch:
  packs: [k1]
  lock_threshold: 1.0
  tolerance:
    lockup_time: 0.2        # s
    slip_duration: 0.2      # s
    friction_work: 0.1      # relative
    peak_power: 0.25        # relative
    max_temperature: 3.0    # K
