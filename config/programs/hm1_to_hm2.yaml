# HM1 -> HM2 clutch-to-clutch power shift of the HMCVT bench (PHYSICS 1.2):
# engage k1 (HM1), then energise k2 first, overlap briefly, de-energise k1.
# Bench: two packs, k1 and k2, each with its own gear ratio.
# Units: rad/s, A, s, Pa, °C; valve 0 (drained) .. 1.
name: hm1_to_hm2
description: >-
  HM1 -> HM2 power shift: k1 on at t = 0.5 s and locked for 1 s; then c2
  energised first, a short overlap until k2 pressure exceeds 2.5 MPa (avoids a
  torque interruption), then c1 de-energised; run until 2 s after k2 locks up.
limits:
  max_plate_temperature: 300.0  # °C; [ASSUMED] margin below the IR sensor's 380 °C top of range (PHYSICS 1.1)
  max_slip_time: 8.0            # s; [ASSUMED] as engage.yaml
  lock_threshold: 1.0           # rad/s; [ASSUMED] |slip| at or below counts as locked for max_slip_time
steps:
  - name: spin up
    set:
      motor_speed: 230.38   # rad/s = 2200 r/min * pi/30, engine output speed (PHYSICS 3.1)
      brake_current: 0.14   # A; 2500 N·m/A * (0.14 - 0.02 A) = 300 N·m load torque (PHYSICS 2.13, 3.1;
                            #    torque_per_amp 2500 N·m/A and offset 0.02 A of the bench's powder_brake)
      valve: {k1: 0.0, k2: 0.0}  # -; both packs drained
    wait: {time: 0.5}       # s; [ASSUMED] k1 command at t = 0.5 s
  - name: engage k1 (HM1)
    set:
      valve: {k1: 1.0}      # -; c1 switched on (PHYSICS 1.2)
    wait:
      until:
        slip_below: {pack: k1, value: 0.5}  # rad/s; [ASSUMED] lock-up criterion
        hold: 1.0           # s; [ASSUMED] settle in HM1 before the shift
      timeout: 10.0         # s; [ASSUMED]
      on_timeout: abort
  - name: energise k2 (overlap)
    set:
      valve: {k2: 1.0}      # -; c2 energised first, oil pushes the k2 piston (PHYSICS 1.2)
    wait:
      until:
        pressure_above: {pack: k2, value: 2.5e6}  # Pa; [ASSUMED] k2 fill over, plates in contact
                                                  #     (usable window 3-6 MPa, PHYSICS 2.1)
      timeout: 1.0          # s; [ASSUMED] the overlap must stay short (PHYSICS 1.2)
      on_timeout: abort
  - name: release k1
    set:
      valve: {k1: 0.0}      # -; c1 de-energised, the return spring opens k1 (PHYSICS 1.2)
    wait:
      until:
        slip_below: {pack: k2, value: 0.5}  # rad/s; [ASSUMED] lock-up criterion
      timeout: 5.0          # s; [ASSUMED]
      on_timeout: abort
  - name: HM2
    wait: {time: 2.0}       # s; record 2 s after k2 lock-up
