# A study over the hydraulic diffusivity (docs/study.md "Distributions"):
# the default study's five inputs and the debris' hydraulic diffusivity D, log-uniform over
# 1e-3 to 0.3 m2/s, with lam carried by the material and relaxing by drainage through the
# flow's surface (effect consolidation; README, the Model, "Consolidation"). Its baseline,
# the same five inputs with lam carried and not drained, is diffusivity-none.yaml.
#
#   snakemake -j2 --configfile config/examples/diffusivity.yaml
#
# Where the range comes from (README, "The flume's diffusivity, from the literature"):
# D = k m (sigma_e + sigma_0) / (a mu), D-Claw's compressibility law with its values for the
# USGS flume's sand-gravel (k = 5e-9 m2, mu = 0.01 Pa s, a = 0.03, m = 0.6; George and
# Iverson 2014, github.com/dlgeorge/flume), is 5.6e-3 to 1.1e-2 m2/s in the liquefied body
# and 3.5e-2 to 0.16 at the base of the 1.9 m release (5.6e-4 to 1.7e-3 in the thin tail);
# the range spans body to release with a margin, log-uniform because it spans decades.
# The effects are listed so that every sample runs the same model (effects: auto would
# leave consolidation out below D = 0.01 H^2 / t_end), and the base scene (the report's
# base run) takes D = 0.01 m2/s.
# N = 256: 256 (2 x 6 + 2) = 3584 runs, and 3 x 64 noise runs; no accuracy study.
study:
  name: diffusivity
  scene: usgs-flume-1995
  scene_overrides:
    effects: [bed_friction, pore_pressure, earth_pressure, curvature, consolidation]
    pore_pressure.frame: material
    material.hydraulic_diffusivity: 0.01   # m2/s: the base scene's (the report's base run)
  samples: 256
  second_order: true
  seed: 42
  parameters:
    material.phi_bed_deg: [24.0, 32.0]     # deg
    material.phi_int_deg: [36.0, 44.0]     # deg
    pore_pressure.head: [0.0, 0.3]         # lambda in the dry front
    pore_pressure.body: [0.5, 0.95]        # lambda in the liquefied body
    release.aspect_ratio: [0.1, 0.4]       # epsilon = H / L of the release
    material.hydraulic_diffusivity: {dist: log_uniform, low: 1.0e-3, high: 0.3}   # m2/s
  outputs: [arrival_time, peak_depth]
  noise:
    samples: 64
  accuracy_in_report: false
