# Comparison spec for `clutch-twin compare REFERENCE CANDIDATE --signals config/compare/default_spec.yaml`
# (one-pack bench, pack k1).  Without --signals, compare uses built-in defaults of the same
# signals (each only where both bags have it) with `wrms <= 1` as the only limit.
#
# signals[]: name, topic (relative to /bench, or absolute), field, joint (JointState only;
#   required for truth/joint_states), unit (default from the field), optional (skip with a
#   note if a bag lacks the topic), interp (linear | previous; previous = zero-order hold,
#   the default for Float64/Bool command topics), tolerance:
#     nrmse      RMSE / range(reference)                    [-]
#     rmse       root-mean-square error                     [signal unit]
#     max_abs    largest |candidate - reference|            [signal unit]
#     wrms       limit on the FMI cross-check weighted RMS norm
#                sqrt(mean(((c - r) / (abs_tol*range(r) + rel_tol*|r|))**2))   (1 = on the band)
#     abs_tol, rel_tol   weights of that norm (default 1e-3 each); giving one implies wrms: 1
#     peak       |peak_cand - peak_ref| / |peak_ref|        [-]
#     peak_time  |t_peak_cand - t_peak_ref|                 [s]
#     gain       |gain - 1|, gain = least-squares slope of candidate vs reference [-]
#   A limit that is not given is not checked; every metric is reported anyway.
#
# alignment: method none | xcorr | event (--align overrides), signal (for xcorr; default the
#   first signal), max_lag [s] (xcorr search range, default 1), event {signal: NAME | topic,
#   field, joint; kind rising | falling | lockup; threshold}.  The offset found satisfies
#   candidate_time + offset = reference_time.
#
# clutch: packs, lock_threshold [rad/s] (|slip| below it = locked), torque_threshold [N·m]
#   (engagement onset; default 5 % of the reference's peak pack torque), optional, tolerance
#   {lockup_time [s], slip_duration [s], friction_work [-, relative], peak_power [-, relative],
#   max_temperature [K]}.  `clutch: false` switches the clutch metrics off.
#
# time_base: auto (absolute stamps if the bags' spans overlap, else each relative to its own
#   first message) | absolute | relative.   grid_step [s]: resampling step (default: the
#   coarser median sample period of each pair).   namespace: default /bench.

signals:
  - name: torque_k1
    topic: truth/joint_states
    joint: k1
    field: effort
    tolerance: {nrmse: 0.02, peak: 0.05, peak_time: 0.02}
  - name: speed_input
    topic: truth/joint_states
    joint: input_shaft
    field: velocity
    tolerance: {nrmse: 0.01}
  - name: speed_output
    topic: truth/joint_states
    joint: output_shaft
    field: velocity
    tolerance: {nrmse: 0.02}
  - name: pressure_k1
    topic: truth/pressure/k1
    field: fluid_pressure
    tolerance: {nrmse: 0.02, max_abs: 1.0e+5}
  - name: temperature_k1
    topic: truth/temperature/k1
    field: temperature
    optional: true
    tolerance: {max_abs: 2.0}

alignment:
  method: none
  signal: torque_k1
  max_lag: 1.0

clutch:
  packs: [k1]
  lock_threshold: 1.0
  tolerance:
    lockup_time: 0.02
    slip_duration: 0.02
    friction_work: 0.05
    peak_power: 0.05
    max_temperature: 2.0
