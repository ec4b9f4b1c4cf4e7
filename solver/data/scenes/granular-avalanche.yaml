name: granular-avalanche
description: "Savage-Hutter limit: a dry (lam = 0, mu = 0) parabolic cap down a 40 deg chute, through a bend onto a horizontal runout where it stops"
effects: auto
bed:
  slope_deg: 40.0
  segments:
    - {length: 6.0, slope_deg: 40.0}
    - {bend_radius: 2.0, slope_deg: 0.0}
    - {length: 6.0, slope_deg: 0.0}
material:
  phi_bed_deg: 30.0
  phi_int_deg: 37.0
  density: 1600.0
  fluid_viscosity: 0.0
pore_pressure:
  head: 0.0
  body: 0.0
release:
  shape: parabola
  volume: 0.12
  width: 0.5
  aspect_ratio: 0.1
gauges: [3.0, 8.0]
numerics:
  scheme: hll2
  cells: 800
  t_end: 6.0
output:
  times: [0.5, 1.0, 1.5, 2.0, 3.0, 6.0]
  depth_threshold: 0.005
