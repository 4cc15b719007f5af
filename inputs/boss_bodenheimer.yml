# Boss-Bodenheimer isothermal collapse (Burkert & Bodenheimer 1993; Bate & Burkert 1997):
# M = 1 Msun, R = 5e16 cm, Omega = 7.2e-13 1/s, c_s = 1.66e4 cm/s, rho = rho0 (1 + 0.1 cos 2 phi),
# barotropic EOS stiffening above 1e-14 g/cm^3. Units: Msun, 1e16 cm, 1e4 cm/s, so the time
# unit is 1e12 s ~ one free-fall time (1.07e12 s); G is derived from CODATA.
InternalUnitSystem:
  UnitMass_in_cgs: 1.98840987e33
  UnitLength_in_cgs: 1e16
  UnitVelocity_in_cgs: 1e4
  UnitCurrent_in_cgs: 1
  UnitTemp_in_cgs: 1
Scene:
  dimension: 3
  boundary: open
  hydro: true
  self_gravity: true
TimeIntegration:
  time_end: 1.3
  dt_min: 1e-10
  dt_max: 0.01
Snapshots:
  delta_time: 0.1
Statistics:
  delta_time: 0.01
InitialConditions:
  generator: boss_bodenheimer
  n: 20000
  seed: 1
SPH:
  eos: barotropic
  isothermal_sound_speed: 1.66            # 1.66e4 cm/s
  barotropic_critical_density: 5.0291e0  # 1e-14 g/cm^3 in Msun / (1e16 cm)^3
  gamma: 1.4
Gravity:
  softening: wendland_c2
  softening_length: 0.05                 # 5e14 cm
