# Jeans (1902) instability of a periodic, isothermal, self-gravitating gas (TreePM): one density
# mode rho = 1 + A cos(2 pi x), G = rho0 = L = 1. With c_s = 0.39894, c_s^2 k^2 is half of
# 4 pi G rho0 and the mode grows as cosh(gamma t), gamma^2 = 4 pi G rho0 - c_s^2 k^2: gamma = 2.507
# (for c_s = 0.79788 it oscillates at omega = 3.545 instead). tests/gravity/test_jeans.cpp measures
# both within 3 %. Mesh 48: a multiple of the lattice's 24 particles per side (README). The
# quintic spline: on a cubic lattice the cubic spline's pressure gradient is 12 % weak at any
# resolution (tests/gravity/test_jeans.cpp). ~10 s on 2 cores.
Scene:
  dimension: 3
  boundary: periodic
  hydro: true
  self_gravity: true
PhysicalConstants:
  G: 1.0
TimeIntegration:
  time_end: 1.0
Snapshots:
  delta_time: 0.1
InitialConditions:
  generator: jeans
  n: 24
  amplitude: 0.005
SPH:
  eos: isothermal
  isothermal_sound_speed: 0.39894
  kernel: quintic_spline
Gravity:
  mesh_side_length: 48
  softening_length: 0.005
