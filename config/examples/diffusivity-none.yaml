# The baseline of config/examples/diffusivity.yaml: the default study's five
# inputs with lam carried by the material (pore_pressure.frame: material) and not drained, so
# that the diffusivity study's indices compare with a study that differs from it only by the
# drainage and by D.  (The default study lays lam over the flow's extent instead.)
#
#   snakemake -j2 --configfile config/examples/diffusivity-none.yaml
#
# N = 256: 256 (2 x 5 + 2) = 3072 runs, and 3 x 64 noise runs; no accuracy study.
study:
  name: diffusivity-none
  scene: usgs-flume-1995
  scene_overrides:
    effects: [bed_friction, pore_pressure, earth_pressure, curvature]
    pore_pressure.frame: material
  samples: 256
  second_order: true
  seed: 42
  parameters:
    material.phi_bed_deg: [24.0, 32.0]     # deg
    material.phi_int_deg: [36.0, 44.0]     # deg
    pore_pressure.head: [0.0, 0.3]         # lambda in the dry front
    pore_pressure.body: [0.5, 0.95]        # lambda in the liquefied body
    release.aspect_ratio: [0.1, 0.4]       # epsilon = H / L of the release
  outputs: [arrival_time, peak_depth]
  noise:
    samples: 64
  accuracy_in_report: false
