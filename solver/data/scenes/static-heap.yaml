name: static-heap
description: "Limit equilibrium: a parabolic heap on a 5 deg slope with surface slopes far below the friction threshold must not move at all"
effects: auto
bed:
  slope_deg: 5.0
  length: 10.0
material:
  phi_bed_deg: 30.0
  phi_int_deg: 35.0
  fluid_viscosity: 0.0
pore_pressure:
  head: 0.0
  body: 0.0
release:
  shape: parabola
  volume: 1.0
  width: 1.0
  aspect_ratio: 0.05
gauges: [1.0]
numerics:
  scheme: hll2
  cells: 400
  t_end: 10.0
  early_stop: false
output:
  times: [0.0, 1.0, 10.0]
  depth_threshold: 0.001
