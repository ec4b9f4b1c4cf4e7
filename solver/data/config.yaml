# The default parameter study (docs/interface.md "Study"; docs/study.md).
# `snakemake -j2` runs it to results/<study.name>/report.html.
# `snakemake -j2 --configfile MY.yaml` overrides keys; a study.parameters given
# there replaces this set (or set one parameter to null to drop it).
study:
  name: flume-sobol              # results go to results/<name>/
  scene: usgs-flume-1995         # a scene name (config/scenes/) or a YAML file
  scene_overrides: {}            # dotted scene keys fixed for every sample
  samples: 512                   # N, a power of two; runs = N (2D + 2) = 6144 here, ~2 min on 2 cores (docs/study.md)
  second_order: true
  method: saltelli               # saltelli (N (2D + 2) runs) or emulator (study.emulator.runs runs and
                                 # a Gaussian process per output and gauge; docs/study.md "The emulator")
  seed: 42                       # >= 1; seeds the Sobol scrambling and the bootstrap
  parameters:                    # dotted scene keys: [low, high]
    material.phi_bed_deg: [24.0, 32.0]     # deg; stays below phi_int's range (eq. 1c)
    material.phi_int_deg: [36.0, 44.0]     # deg
    pore_pressure.head: [0.0, 0.3]         # lambda in the dry front
    pore_pressure.body: [0.5, 0.95]        # lambda in the liquefied body
    release.aspect_ratio: [0.1, 0.4]       # epsilon = H / L of the release
  outputs: [arrival_time, peak_depth]
  chunk: 16                      # runs per zarr chunk; dask tasks take 1-4 chunks (large first)
  bootstrap: 200                 # resamples for the confidence intervals
  conf_level: 0.95
  noise:                         # numerical noise, measured (rule noise; docs/study.md "Noise")
    samples: 256                 # M study samples rerun, moved both ways: 3 M runs (12.5% of the study)
    relative_step: 5.0e-3        # each input moved by this fraction of its value (1/200 of a range:
                                 # the scale at which grid-alignment noise shows)
    method: second_difference    # var(Y+ - 2Y + Y-) / 6 cancels the smooth change; pair: 2 M runs
  accuracy_in_report: true       # the report shows what accuracy costs in time (docs/accuracy.md)
dask:
  workers: 2                     # local worker processes (Snakemake threads match)
  threads_per_worker: 1
  scheduler_address: null        # e.g. tcp://host:8786 to use an existing dask cluster
  dashboard: null                # e.g. ":8787": dask's dashboard, link in the logs (needs bokeh)
