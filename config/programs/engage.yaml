# HMCVT engagement study (PHYSICS 1.2, 2.1, 2.5, 3.1): a single engagement of
# pack k1 against the powder-brake load, run until 2 s after lock-up.
# Bench: one pack, k1.  Units: rad/s, A, s, Pa, °C; valve 0 (drained) .. 1.
name: engage
description: >-
  HMCVT engagement study: drive at 2200 r/min, 300 N·m brake load, valve k1
  switched on at t = 3 s, run until 2 s after k1 locks up.
limits:
  max_plate_temperature: 300.0  # °C; [ASSUMED] margin below the IR sensor's 380 °C top of range (PHYSICS 1.1)
  max_slip_time: 8.0            # s; [ASSUMED] a healthy engagement slips well under 1 s (PHYSICS 2.5)
  lock_threshold: 1.0           # rad/s; [ASSUMED] |slip| at or below counts as locked for max_slip_time
steps:
  - name: spin up
    set:
      motor_speed: 230.38   # rad/s = 2200 r/min * pi/30, engine output speed (PHYSICS 3.1)
      brake_current: 0.0    # A; load off while the output coasts at 1200 r/min (a held brake would
                            #    stop it: the study's initial slip of 1000 r/min is at the command)
      valve: {k1: 0.0}      # -; k1 drained (open) while the bench comes up to speed
    wait: {time: 3.0}       # s; the engagement command is issued at t = 3 s (PHYSICS 2.1, 3.1)
  - name: engage k1
    set:
      valve: {k1: 1.0}      # -; on/off solenoid valve switched on (step) at t = 3 s (PHYSICS 1.2)
      brake_current: 0.14   # A; 2500 N·m/A * (0.14 - 0.02 A) = 300 N·m load torque (PHYSICS 2.13, 3.1;
                            #    torque_per_amp 2500 N·m/A and offset 0.02 A of the bench's powder_brake)
    wait:
      until:
        slip_below: {pack: k1, value: 0.5}  # rad/s; [ASSUMED] lock-up criterion
      timeout: 10.0         # s; [ASSUMED] far above the ~0.2 s fill plus the slip phase (PHYSICS 2.1)
      on_timeout: abort     # no lock-up in 10 s means the bench or the model is wrong
  - name: locked
    wait: {time: 2.0}       # s; record 2 s after lock-up (torque peak at lock-up, PHYSICS 2.5)
