# Lining library of the centrifugal judder study (PHYSICS 3.4): the 18 specimens of the L18
# array, their measured E and surface parameters, and one friction law per lining.
# Loaded by clutch_twin.physics.linings.load_linings(); select one with the lining code
# (an integer 1-18).
#
# Composition: asbestos-free organic fibre, aramid, phenolic resin, NBR, cashew dust, barites,
# graphite, coke and copper powder, plus the two L18 factors cu (Cu fibre, wt %) and mc
# (methyl-cellulose fibre, wt %).  Moulding: pressure [kgf/cm^2], temperature [degC], time [h].
# E: Young's modulus [GPa] (micro tensile tester).
#
# Delta / lam SCALING.  The source prints both the waviness amplitude Delta and the wavelength
# lam in micrometres, but then Delta (78-179) is 4-20 times lam (7.9-30.8), and the
# isothermal pressure-undulation ratio pi*E_r*Delta/(lam*p) of PHYSICS 2.12 comes out near
# 1e6 at the clutch's contact pressure (~1.7e5 Pa at 1600 r/min), where the study reports
# pn/p "near 1 between the two peaks".  Reading Delta in nanometres and lam in millimetres
# (each printed unit off by 1000, in opposite directions) gives Delta/lam = 3.5e-6 ... 1.2e-5 and
# pn/p = 0.4 ... 3.1 for the 18 linings -- consistent with the study -- and a wavelength of
# 8-31 mm, i.e. one to four waves along the 37 mm lining.  The twin uses
#     Delta [m] = delta * delta_scale,  lam [m] = lam * lam_scale
# with the scales below; the numbers are kept exactly as printed.  With them the critical
# sliding velocity Vc = 4*pi/(c_d*mu*E_r*lam) is 0.23-1.0 m/s at mu = 0.3 (inside the
# 0-11 m/s sliding range of a cycle, as the study's second pn/p peak requires); read as
# printed, Vc would be 230-1000 m/s, far outside it.
#
# FRICTION LAW [ASSUMED].  The study gives no per-lining friction curve, only that mu falls
# with the sliding velocity Vx at low Vx (straight-line fit: mean dmu/dVx negative, the three
# most judder-prone linings near -0.05 s/m) and that the slope's magnitude grows with the
# number of cycles (PHYSICS 2.4d).  Per lining:
#     mu(Vx, T) = mu_high_speed + A(T)*exp(-Vx/decay_velocity)
#     A(T)      = -slope*(1 + slope_temperature_coefficient*(T - reference_temperature))
#                 * decay_velocity/k_fit,   A >= 0
# where k_fit = 0.6218 for fit_velocity = decay_velocity (computed by the loader for any
# window), so that a least-squares straight line of mu over 0 <= Vx <= fit_velocity (uniform
# in Vx) has exactly the lining's `slope` at the reference temperature.
# How `slope` was chosen: proportional to E*Delta/lam, the material factor of the study's own
# isothermal pressure-undulation ratio (the judder indicator pn/p, PHYSICS 2.12), scaled so
# that the three largest (codes 2, 7, 6) average -0.05 s/m.  The mean over the 18 linings is
# then -0.024 s/m (all negative).  This ranks the linings by a property the study measured,
# not by friction data it did not publish.
# mu_high_speed is the same for every lining: 0.28 was chosen so that the first-cycle torque
# at the 1600 r/min spider speed of the study is near the observed 8 N*m (calibration to that
# one observation, PHYSICS 3.4).
# slope_temperature_coefficient [1/K] makes the slope steeper as the lining heats over the
# 100 cycles (the study's trend); 0.004 1/K is [ASSUMED].
scales:
  delta_scale: 1.0e-9    # printed "um" read as nm
  lam_scale: 1.0e-3      # printed "um" read as mm
friction:
  mu_high_speed: 0.28
  decay_velocity: 1.0             # m/s
  fit_velocity: 1.0               # m/s, upper end of the low-Vx straight-line fit window
  reference_temperature: 26.0     # degC (study ambient)
  slope_temperature_coefficient: 0.004
materials:                       # PHYSICS 3.4 Table 5 and the [ASSUMED] values listed there
  lining: {density: 2300.0, specific_heat: 130.6, conductivity: 8.5, diffusivity: 2.83e-5,
           poisson: 0.3, expansion: 3.0e-5}
  drum: {density: 7872.0, specific_heat: 481.0, conductivity: 60.2, diffusivity: 1.59e-5,
         E: 200.0, poisson: 0.3, expansion: 1.2e-5}
linings:
  1: {cu: 0, mc: 3, moulding_pressure: 50, moulding_temperature: 80, moulding_time: 0.5, E: 10.40, delta: 106, lam: 16.56, slope: -0.0257}
  2: {cu: 0, mc: 6, moulding_pressure: 80, moulding_temperature: 100, moulding_time: 1, E: 15.10, delta: 179, lam: 17.77, slope: -0.0588}
  3: {cu: 0, mc: 9, moulding_pressure: 110, moulding_temperature: 120, moulding_time: 2, E: 11.40, delta: 164, lam: 19.57, slope: -0.0369}
  4: {cu: 3, mc: 3, moulding_pressure: 50, moulding_temperature: 100, moulding_time: 1, E: 4.89, delta: 94, lam: 21.83, slope: -0.0081}
  5: {cu: 3, mc: 6, moulding_pressure: 80, moulding_temperature: 120, moulding_time: 2, E: 6.80, delta: 93, lam: 13.36, slope: -0.0183}
  6: {cu: 3, mc: 9, moulding_pressure: 110, moulding_temperature: 80, moulding_time: 0.5, E: 11.30, delta: 110, lam: 11.10, slope: -0.0433}
  7: {cu: 6, mc: 3, moulding_pressure: 80, moulding_temperature: 80, moulding_time: 2, E: 10.80, delta: 91, lam: 7.92, slope: -0.0480}
  8: {cu: 6, mc: 6, moulding_pressure: 110, moulding_temperature: 100, moulding_time: 0.5, E: 4.92, delta: 78, lam: 12.54, slope: -0.0118}
  9: {cu: 6, mc: 9, moulding_pressure: 50, moulding_temperature: 120, moulding_time: 1, E: 4.58, delta: 119, lam: 13.60, slope: -0.0155}
  10: {cu: 0, mc: 3, moulding_pressure: 110, moulding_temperature: 120, moulding_time: 1, E: 5.29, delta: 90, lam: 25.70, slope: -0.0072}
  11: {cu: 0, mc: 6, moulding_pressure: 50, moulding_temperature: 80, moulding_time: 2, E: 8.83, delta: 98, lam: 11.08, slope: -0.0302}
  12: {cu: 0, mc: 9, moulding_pressure: 80, moulding_temperature: 100, moulding_time: 0.5, E: 9.49, delta: 164, lam: 23.01, slope: -0.0261}
  13: {cu: 3, mc: 3, moulding_pressure: 80, moulding_temperature: 120, moulding_time: 0.5, E: 7.04, delta: 90, lam: 9.42, slope: -0.0260}
  14: {cu: 3, mc: 6, moulding_pressure: 110, moulding_temperature: 80, moulding_time: 1, E: 6.76, delta: 111, lam: 16.59, slope: -0.0175}
  15: {cu: 3, mc: 9, moulding_pressure: 50, moulding_temperature: 100, moulding_time: 2, E: 5.16, delta: 117, lam: 11.06, slope: -0.0211}
  16: {cu: 6, mc: 3, moulding_pressure: 110, moulding_temperature: 100, moulding_time: 2, E: 5.24, delta: 140, lam: 19.70, slope: -0.0144}
  17: {cu: 6, mc: 6, moulding_pressure: 50, moulding_temperature: 120, moulding_time: 0.5, E: 4.21, delta: 128, lam: 30.78, slope: -0.0068}
  18: {cu: 6, mc: 9, moulding_pressure: 80, moulding_temperature: 80, moulding_time: 1, E: 5.35, delta: 115, lam: 18.30, slope: -0.0130}
