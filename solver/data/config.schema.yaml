$schema: "https://json-schema.org/draft/2020-12/schema"
description: >
  The parameter study's configuration (config/config.yaml; docs/interface.md "Study").
  Checked once by workflow/rules/common.smk (snakemake.utils.validate, which also fills
  the defaults below) and again by solver.study.config for use outside Snakemake.
  The values are then checked against the scene's own rules (solver.study.config.check_study).
type: object
additionalProperties: false
required: [study]
properties:
  study:
    type: object
    additionalProperties: false
    required: [name, scene, samples, parameters]
    properties:
      name:
        type: string
        pattern: "^[A-Za-z0-9][A-Za-z0-9._-]*$"
        description: results go to results/<name>/ (letters, digits, '.', '_', '-')
      scene:
        type: string
        minLength: 1
        description: a scene name from `debrisflow scenes` or a YAML file
      scene_overrides:
        type: object
        default: {}
        propertyNames: {type: string, minLength: 1}
        description: >
          dotted scene keys set for every sample (e.g. numerics.cells: 200), applied
          before the study parameters
      samples:
        type: integer
        minimum: 2
        description: >
          Sobol base sample count N, a power of two; runs = N (2D + 2) with second order,
          N (D + 2) without, at most 1,048,576 (N = 65,536 with five parameters;
          solver.study.config.MAX_RUNS)
      second_order:
        type: boolean
        default: true
      seed:
        type: integer
        minimum: 1
        default: 42
        description: >
          seeds SALib's scrambled Sobol sequence and the bootstrap of the confidence
          intervals (at least 1: SALib ignores a seed of 0 in analyze)
      parameters:
        type: object
        minProperties: 1
        propertyNames: {type: string, minLength: 1}
        description: >
          dotted scene keys with [low, high] bounds (uniform), or a mapping with a `dist`
          and its parameters (docs/study.md "Distributions"); null drops a parameter set
          by an earlier config file
        additionalProperties:
          anyOf:
            - type: "null"
            - type: array
              minItems: 2
              maxItems: 2
              items: {type: number}
            - $ref: "#/$defs/distribution"
      outputs:
        type: array
        minItems: 1
        uniqueItems: true
        items:
          type: string
          enum: [arrival_time, peak_depth]
        default: [arrival_time, peak_depth]
      method:
        type: string
        enum: [saltelli, emulator]
        default: saltelli
        description: >
          saltelli: SALib's Saltelli sample of N (2D + 2) runs and its estimators (today's
          study); emulator: a space-filling design of study.emulator.runs runs, one Gaussian
          process per output and gauge, indices over its posterior sample paths
          (solver.study.emulator; docs/study.md "The emulator")
      emulator:
        type: object
        additionalProperties: false
        default: {}
        description: >
          the emulator's settings (used only with study.method emulator); seeded by
          study.seed (the design's scrambling, the fit's restarts, the folds, the paths and
          the bootstrap)
        properties:
          runs:
            type: integer
            minimum: 8
            maximum: 4096
            default: 256
            description: >
              the training budget: solver runs of the design (a power of two for the Sobol
              design, at least 4 D)
          design:
            type: string
            enum: [sobol, lhs]
            default: sobol
            description: >
              sobol: scipy's scrambled Sobol points (nested: its first 2^k points are a
              design too, so the indices against the training size cost no extra run); lhs:
              a Latin hypercube (any runs, not nested)
          kernel:
            type: string
            enum: [matern52, matern32, rbf]
            default: matern52
            description: >
              the Gaussian process's covariance (one length scale per input, plus a fitted
              white-noise term for the solver's numerical noise)
          restarts:
            type: integer
            minimum: 0
            maximum: 20
            default: 3
            description: extra starts of the hyperparameter optimiser (seeded)
          paths:
            type: integer
            minimum: 10
            maximum: 5000
            default: 200
            description: >
              posterior sample paths of each Gaussian process, drawn jointly on the
              pick-freeze design (Le Gratiet, Cannamela & Iooss 2014)
          mc_samples:
            type: integer
            minimum: 16
            maximum: 4096
            default: 256
            description: >
              base size of the Saltelli design the paths are drawn on (a power of two;
              mc_samples (2D + 2) points with second order): its Monte Carlo error is
              bootstrapped (study.bootstrap resamples)
          folds:
            type: integer
            minimum: 2
            maximum: 20
            default: 5
            description: k of the k-fold cross-validation (Q2 and RMSE of each output)
      chunk:
        type: integer
        minimum: 1
        default: 16
        description: >
          runs per zarr chunk along `sample`, the unit of resume; a dask task runs 1 to
          64 / chunk consecutive chunks, large tasks first and small ones at the end
      bootstrap:
        type: integer
        minimum: 10
        default: 200
        description: bootstrap resamples for the confidence intervals
      conf_level:
        type: number
        exclusiveMinimum: 0
        exclusiveMaximum: 1
        default: 0.95
      noise:
        type: object
        additionalProperties: false
        default: {}
        description: >
          the numerical noise of the study's outputs (rule noise, solver.study.noise):
          `samples` study samples rerun as stored and with every input moved by a relative
          `relative_step`; var(difference) / 2 over the study's variance is the numerical
          share of each output's variance, shown in the report
        properties:
          samples:
            type: integer
            minimum: 2
            maximum: 65536
            default: 256
            description: >
              M, the noise pairs: the first M points of the study's Sobol sample (at most
              N of them are used); 2 M runs
          method:
            type: string
            enum: [pair, second_difference]
            default: second_difference
            description: >
              pair: each sample run as stored and moved (2 M runs), share = var(Y+ - Y) / 2
              / var(Y); second_difference: moved both ways (3 M runs), share = var(Y+ - 2 Y +
              Y-) / 6 / var(Y), which cancels the smooth change of a larger step (e.g. 0.005,
              the scale of the grid-alignment noise)
          relative_step:
            type: number
            exclusiveMinimum: 0
            maximum: 0.05
            default: 0.005
            description: >
              each study input moved by this fraction of its value (a seeded random sign,
              inward at a bound; an input of 0 by this fraction of its range)
      accuracy_in_report:
        type: boolean
        default: true
        description: >
          run `debrisflow accuracy` for the flume and dam-break scenes (about a minute) and
          show what accuracy costs in time in the report
  dask:
    type: object
    additionalProperties: false
    default: {}
    properties:
      workers:
        type: integer
        minimum: 1
        default: 2
        description: worker processes of the local cluster (ignored with scheduler_address)
      threads_per_worker:
        type: integer
        minimum: 1
        default: 1
      scheduler_address:
        type: ["string", "null"]
        default: null
        description: >
          e.g. tcp://host:8786 (SCHEME://HOST:PORT, SCHEME tcp, tls, ws or wss) to use an
          existing dask cluster instead of a local one; it must answer a TCP connection
          within 2.5 s before any job runs
      dashboard:
        type: ["string", "null"]
        default: null
        description: >
          where the local cluster serves dask's dashboard (its task stream, progress and
          worker memory), e.g. ":8787" or "127.0.0.1:8787" (":0" picks a free port); the
          simulate log prints its link. null: no dashboard. Needs bokeh (pip
          install 'debrisflow[dashboard]'). With scheduler_address the cluster's own
          scheduler serves it, and the logs print that link.
$defs:
  # A study parameter's distribution, in the units of its scene key. Every distribution
  # is bounded by [low, high] (a normal is truncated to them), so every sample lies in
  # the box whose corners solver.study.config.check_study loads as scenes. What the
  # schema cannot say (low < high, a log-uniform's low > 0, the mode or mean inside the
  # bounds, finite numbers) solver.study.config.check_distribution checks, before any job.
  # Each `then` lists its distribution's keys in full (and only it refuses other keys), so
  # a missing or extra key is named with what that distribution allows.
  distribution:
    title: >-
      a mapping of dist (uniform, log_uniform, normal or triangular) and its parameters
      (low, high; a normal also mean and sd, a triangular mode)
    type: object
    required: [dist]
    properties:
      dist:
        type: string
        enum: [uniform, log_uniform, normal, triangular]
        description: the parameter's distribution
      low: {$ref: "#/$defs/low"}
      high: {$ref: "#/$defs/high"}
      mean: {$ref: "#/$defs/mean"}
      sd: {$ref: "#/$defs/sd"}
      mode: {$ref: "#/$defs/mode"}
    allOf:
      - if: {properties: {dist: {const: uniform}}, required: [dist]}
        then:
          title: a uniform distribution
          required: [low, high]
          additionalProperties: false
          properties:
            dist: {const: uniform}
            low: {$ref: "#/$defs/low"}
            high: {$ref: "#/$defs/high"}
      - if: {properties: {dist: {const: log_uniform}}, required: [dist]}
        then:
          title: a log-uniform distribution
          required: [low, high]
          additionalProperties: false
          properties:
            dist: {const: log_uniform}
            low:
              type: number
              exclusiveMinimum: 0
              description: the lower bound; the logarithm of the value is uniform, so low > 0
            high: {$ref: "#/$defs/high"}
      - if: {properties: {dist: {const: normal}}, required: [dist]}
        then:
          title: a normal distribution (truncated to [low, high])
          required: [mean, sd, low, high]
          additionalProperties: false
          properties:
            dist: {const: normal}
            mean: {$ref: "#/$defs/mean"}
            sd: {$ref: "#/$defs/sd"}
            low: {$ref: "#/$defs/low"}
            high: {$ref: "#/$defs/high"}
      - if: {properties: {dist: {const: triangular}}, required: [dist]}
        then:
          title: a triangular distribution
          required: [low, mode, high]
          additionalProperties: false
          properties:
            dist: {const: triangular}
            low: {$ref: "#/$defs/low"}
            mode: {$ref: "#/$defs/mode"}
            high: {$ref: "#/$defs/high"}
  low:
    type: number
    description: the lower bound, in the scene key's units
  high:
    type: number
    description: the upper bound, in the scene key's units (low < high)
  mean:
    type: number
    description: >
      the mean of the normal before it is truncated to [low, high], within them
  sd:
    type: number
    exclusiveMinimum: 0
    description: the standard deviation of the normal before it is truncated, > 0
  mode:
    type: number
    description: the peak of the triangle, low <= mode < high
