name: liquefied-viscous
description: "Hunt's (1994) limit: a completely liquefied (lam = 1) viscous mud layer on a 10 deg slope tends to v = rho g sin(th) h^2 / (v_f (m+2) mu)"
effects: auto
bed:
  slope_deg: 10.0
  length: 20.0
material:
  phi_bed_deg: 30.0
  phi_int_deg: 35.0
  density: 1800.0
  fluid_viscosity: 10.0
  fluid_fraction: 0.5
  profile_m: 1.0
pore_pressure:
  frame: flow
  head: 1.0
  body: 1.0
release:
  shape: rectangle
  volume: 1.0
  width: 1.0
  aspect_ratio: 0.0025
gauges: [2.0, 10.0]
numerics:
  scheme: hll2
  cells: 800
  t_end: 6.0
output:
  times: [0.0, 1.0, 4.0, 6.0]
  depth_threshold: 0.01
