name: usgs-flume-1995-gate
description: "USGS debris-flow flume, 24 July 1995, with the headgate opening as measured: 9.4 m3 behind doors that start to open 0.2 s after release and are fully open at 0.75 s (D-Claw setup, github.com/dlgeorge/flume); otherwise usgs-flume-1995"
effects: auto
bed:
  slope_deg: 31.0
  segments:
    - {length: 78.0, slope_deg: 31.0}
    - {bend_radius: 10.0, slope_deg: 2.5}
    - {length: 26.0, slope_deg: 2.5}
material:
  phi_bed_deg: 28.0
  phi_int_deg: 42.0
  density: 2000.0
  fluid_viscosity: 0.001
  fluid_fraction: 0.3
  profile_m: 1.0
pore_pressure:
  frame: flow
  head: 0.0
  body: 0.9
  head_fraction: 0.05
  ramp_fraction: 0.35
release:
  shape: wedge
  volume: 9.4
  width: 2.0
  aspect_ratio: 0.3
  gate: {start: 0.2, duration: 0.55}   # s: opens linearly from 0.2 s to 0.75 s
gauges: [2.0, 33.0, 67.0]
numerics:
  scheme: hll2
  cells: 600
  cfl: 0.45
  t_end: 20.0
output:
  times: [1.0, 2.0, 5.0, 10.0, 20.0]
  depth_threshold: 0.01
