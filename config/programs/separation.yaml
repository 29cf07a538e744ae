# Separation study (PHYSICS 1.1, 3.2): the brake holds the output, the pack is pressed
# at 1.0 MPa while the drive turns at the speed difference under test, then the valve
# drains and the pack separates; the plate temperature is recorded through the release.
# For config/separation_bench.yaml (plate stack; `clutch-twin analyze separation`) and
# config/single_clutch.yaml (pack k1).  Units: rad/s, A, s.  The speed difference is the
# first step's motor_speed (brake held): 18.85/37.70/56.55/75.40 rad/s = 180/360/540/720
# r/min; vary it with `clutch-twin sweep --vary program.steps[0].set.motor_speed=...`.
name: separation
description: >-
  Separation test at a 720 r/min speed difference: brake held, pack k1 pressed for
  0.3 s at 1.0 MPa, then released; 2 s of separation recorded.
limits:
  max_plate_temperature: 350.0   # °C; below the IR sensor's 380 °C
steps:
  - name: hold output, spin up
    set:
      brake_current: 2.0         # A; brake held (1800*(2.0-0.1) = 3420 N·m static, well above the pack)
      motor_speed: 75.40         # rad/s = 720 r/min speed difference (tests: 180/360/540/720 r/min)
      valve: {k1: 0.0}
    wait: {time: 1.5}            # s; motor at speed
  - name: press
    set:
      valve: {k1: 1.0}           # -; 1.0 MPa piston load
    wait: {time: 0.5}            # s; fill (~0.2 s) then 0.3 s of slipping contact (FE run: 0.3 s)
  - name: separate
    set:
      valve: {k1: 0.0}           # -; gradual pressure release, return spring separates the plates
    wait: {time: 2.0}            # s
