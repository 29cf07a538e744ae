# Map for config/csv_maps/example_bench.csv: a DAQ export of one engagement of pack k1.
#
#   clutch-twin import-csv config/csv_maps/example_bench.csv \
#       --map config/csv_maps/example_map.yaml --out bags/example_measured
#
# Each entry under `columns` maps one CSV column (by its header name) to a field of a
# DESIGN §3 topic (relative to /bench).  value_SI = raw * scale + offset.
# Columns mapped to the same topic become one message per CSV row; JointState joints or
# fields that no column fills are NaN (position here).

packs: [k1]

csv:
  delimiter: ";"       # ",", ";", "\t" or auto (the most frequent of them in the header line)
  decimal: "."         # "," for decimal-comma exports (then the delimiter must not be ",")
  skip_lines: 1        # the "DAQ export;…" preamble line (not a comment)
  comment: "#"         # comment lines are skipped before the header and among the data

time:
  column: time_ms
  unit: ms             # s | ms | us | ns
  offset: 0.0          # [s], added after the unit conversion (stamps must be >= 0)

frame_id: ""

columns:
  n_in_rpm:  {topic: sensors/torque_speed/input,  field: velocity, scale: 0.10471975511965977}  # r/min -> rad/s
  T_in_Nm:   {topic: sensors/torque_speed/input,  field: effort}                                # N·m
  n_out_rpm: {topic: sensors/torque_speed/output, field: velocity, scale: 0.10471975511965977}
  T_out_Nm:  {topic: sensors/torque_speed/output, field: effort}
  p_k1_bar:  {topic: sensors/pressure/k1, field: fluid_pressure, scale: 1.0e5}                  # bar -> Pa
  temp_k1_C: {topic: sensors/temperature/k1, field: temperature}                                # °C
  valve_k1:  {topic: valve/k1/command, field: data}                                             # 0..1
  # Channels the DAQ computes (slip = n_in - n_out for ratio 1, clutch torque from the
  # reaction arm) go to the pack joint of truth/joint_states, so that `clutch-twin compare`
  # can compute lock-up, slip duration, friction work and peak power from the measurement.
  slip_k1_rpm: {topic: truth/joint_states, joint: k1, field: velocity, scale: 0.10471975511965977}
  T_k1_kNm:    {topic: truth/joint_states, joint: k1, field: effort, scale: 1000.0}             # kN·m -> N·m
