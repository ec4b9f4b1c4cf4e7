name: surge-runout
description: "A partly liquefied surge (lam carried by the material) down a 30 deg chute that runs out onto a 3 deg pad and stops"
effects: auto
bed:
  slope_deg: 30.0
  segments:
    - {length: 20.0, slope_deg: 30.0}
    - {bend_radius: 5.0, slope_deg: 3.0}
    - {length: 40.0, slope_deg: 3.0}
material:
  phi_bed_deg: 29.0
  phi_int_deg: 38.0
  fluid_viscosity: 0.001
pore_pressure:
  frame: material
  head: 0.0
  body: 0.4
  head_fraction: 0.1
  ramp_fraction: 0.3
release:
  shape: wedge
  volume: 4.0
  width: 2.0
  aspect_ratio: 0.3
gauges: [10.0, 30.0]
numerics:
  scheme: hll2
  cells: 700
  t_end: 40.0
output:
  times: [2.0, 5.0, 10.0, 20.0, 40.0]
  depth_threshold: 0.01
