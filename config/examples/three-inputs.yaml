# An example study (docs/study.md "Example configs"): three of the default study's five inputs,
# N = 64, to results/three-inputs/report.html.
#
#   snakemake -j2 --configfile config/examples/three-inputs.yaml
#
# It is a whole study config (the schema, workflow/schemas/config.schema.yaml, accepts it
# alone); as a --configfile, the keys it does not give (dask, chunk, bootstrap, ...) are
# config/config.yaml's, and its study.parameters replaces the default set.
#
# The three are the inputs with the largest total indices at the 67 m gauge in the default
# study (docs/study.md, "Results of the default study": ST of the 67 m arrival
# 0.54 body, 0.28 phi_bed, 0.23 head); material.phi_int_deg (ST <= 0.023 for every output)
# and release.aspect_ratio (large only at 2 m) stay at the scene's values.
# 64 (2 x 3 + 2) = 512 runs and 3 x 64 noise runs; the accuracy study is left out of the
# report (`snakemake -j1 accuracy_all` makes it), so the study is all that runs.
study:
  name: three-inputs             # its own name: results/three-inputs/, beside the default's
  scene: usgs-flume-1995
  samples: 64                    # N, a power of two
  second_order: true
  seed: 42
  parameters:                    # dotted scene keys: [low, high], as the default study's
    material.phi_bed_deg: [24.0, 32.0]     # deg
    pore_pressure.head: [0.0, 0.3]         # lambda in the dry front
    pore_pressure.body: [0.5, 0.95]        # lambda in the liquefied body
  outputs: [arrival_time, peak_depth]
  noise:
    samples: 64                  # M = N: every A row of the Sobol matrix (at most N are used)
  accuracy_in_report: false
