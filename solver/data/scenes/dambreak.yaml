name: dambreak
description: "Dam break with Coulomb friction, lam = 0.3 and k_a on a 35 deg slope; exact solution by Mangeney et al. (2000), generalised"
effects: [bed_friction, pore_pressure, earth_pressure]
bed:
  slope_deg: 35.0
  length: 40.0
material:
  phi_bed_deg: 30.0
  phi_int_deg: 40.0
  fluid_viscosity: 0.0
pore_pressure:
  frame: flow
  head: 0.3
  body: 0.3
release:
  shape: rectangle
  volume: 20.0
  width: 1.0
  aspect_ratio: 0.05
gauges: [5.0, 15.0]
numerics:
  scheme: hll2
  cells: 1000
  cfl: 0.45
  t_end: 1.5
  early_stop: false
output:
  times: [0.5, 1.0, 1.5]
  depth_threshold: 0.01
