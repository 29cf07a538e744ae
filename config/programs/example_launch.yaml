# The launch recorded in config/csv_maps/example_bench.csv, replayed on the twin
# (config/single_clutch.yaml): drive at 1000 r/min, 100 N·m brake load on the output,
# valve k1 switched on at t = 0.5 s, 3 s in all.  Used by the README's walk-through
# "Validate against your bench".  Units: rad/s, A, s.
name: example_launch
description: Launch of pack k1 against a 100 N·m brake load at 1000 r/min (example DAQ trace).
limits:
  max_plate_temperature: 350.0   # °C
steps:
  - name: drive at speed, brake loaded
    set:
      motor_speed: 104.72        # rad/s = 1000 r/min
      brake_current: 0.1973      # A; 100 N·m on the rising branch of single_clutch.yaml's brake
      valve: {k1: 0.0}
    wait: {time: 0.5}            # s; valve command at 500 ms, as in the recording
  - name: engage k1
    set:
      valve: {k1: 1.0}
    wait: {time: 2.5}            # s; the recording ends at 3 s
