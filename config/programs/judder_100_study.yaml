# judder_100.yaml logged as the centrifugal judder study logged it (PHYSICS 3.4: cycle 1, then
# every 4th, 26 sets of 100), on config/centrifugal_dyno.yaml:
# idle 1650 r/min -> ramp to the 4020 r/min test speed (spider ~1600 r/min) -> hold (the drum
# spins up and locks) -> release to idle (shoes retract) -> cool-down (the load motor stops the
# drum).  Temperatures are carried from cycle to cycle by the clutch's thermal model.
# motor_speed is the drive-motor speed [rad/s]; load_motor_torque the absorbed torque [N m].
name: judder_100_study
description: 100 engagement cycles, logged as the study did (cycle 1, then every 4th)
steps:
  - name: idle
    set: {motor_speed: 172.788, load_motor_torque: 2.2}
    wait: {time: 1.0}
  - repeat: 100
    name: cycle
    log_every: 4                 # the study: cycle 1, then every 4th (26 of 100 logged)
    steps:
      - name: ramp
        set: {motor_speed: {ramp_to: 420.97, duration: 1.0}, load_motor_torque: 2.2}
        wait: {time: 1.0}
      - name: hold
        wait: {time: 6.5}
      - name: release
        set: {motor_speed: {ramp_to: 172.788, duration: 1.0}}
        wait: {time: 1.0}
      - name: cool-down
        set: {load_motor_torque: 6.0}
        wait: {time: 6.0}
