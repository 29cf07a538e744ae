# Fast launch of the dry-clutch rig (dry-clutch NVH study): from the kiss point (70 N, the
# actuator's initial command) the clamp load follows the study's exponential profile to
# W_max in 1.2 s (closure = maximum cushion deflection), tau_w = 0.4 s [ASSUMED]; the engine
# governor holds its set-point (full load while the speed is below it).
name: dry_fast
description: fast dry-clutch engagement, closure 1.2 s
limits: {max_slip_time: 5.0, lock_threshold: 1.0}
steps:
  - name: engage
    set:
      motor_speed: 1000.0          # rad/s: above the governed speed -> the governor set-point
      actuator: {c1: {profile: exponential, closure: 1.2, tau: 0.4}}
    wait: {time: 2.0}
