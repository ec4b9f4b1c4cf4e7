"""The accuracy study's settings: resolutions, reference, timing, verdict thresholds."""

#: where ``debrisflow accuracy SCENE`` writes without ``--out`` (``<folder>/<scene name>/``,
#: under the current folder). Not the workflow's ``results/accuracy/`` (workflow/rules/
#: accuracy.smk): a run by hand must not rewrite the files the workflow made and tracks,
#: or the next ``snakemake`` would redo them and the report after them.
DEFAULT_OUT = "results/accuracy-cli"
#: where the workflow's accuracy rule writes (its --out), for the study report
WORKFLOW_OUT = "results/accuracy"
#: resolutions (cells over the whole bed) when ``--cells`` is not given
DEFAULT_CELLS = (100, 200, 400, 800, 1600)
#: the reference run's resolution, as a multiple of the finest one asked for.
#: With the first-order convergence a dry front allows (tests/test_exact.py),
#: its own error would be about 1/8 of the finest run's; the study also runs the
#: reference scheme at half the reference resolution and reports the
#: difference, which estimates the reference's error (see ``reference_check``).
#: Measured on the flume (hll2, each against 25,600 cells; python
#: benchmarks/flume_reference.py), the reference's own error, the largest over
#: the gauges, is 0.028 s in arrival and 3.3 % in peak depth at 3,200 cells,
#: 0.021 s and 2.5 % at 6,400 and 0.016 s and 0.8 % at 12,800.  The largest
#: errors of the table are 0.078 s and 8.4 % at 800 cells (against 6,400) and
#: 0.044 s and 7.7 % at 1,600 (against 12,800): 8 x leaves the reference a third
#: of them or less; 4 x would leave it about half at 1,600 cells (0.021 s and
#: 2.5 % against errors of 0.044 s and 5.7 % measured with it).
REFERENCE_FACTOR = 8
#: the time-step check (reference mode): the reference scheme at the finest
#: resolution asked for, rerun with the Courant number divided by this.  The
#: references above refine dx and dt together, so how much of an output the
#: time step sets shows only here.  The change is not an
#: error against the truth (a smaller step also changes the numerical
#: dissipation of the spatial scheme); it says the output at that resolution
#: depends on the time step by that much.
TIME_STEP_FACTOR = 8
#: an output whose time-step change exceeds this (relative to the output) is
#: named in the table and in a study's report
TIME_STEP_WARN = 0.01
#: timed repeats of each run, as rounds over all (scheme, cells) so that a burst
#: of load from another job on the shared machine spreads over all of them
#: instead of spoiling one: at least MIN_REPEATS rounds, more (up to
#: MAX_REPEATS) while the extra rounds fit in TIME_BUDGET seconds; the median
#: of each run's solver wall times is reported
MIN_REPEATS = 5
MAX_REPEATS = 9
TIME_BUDGET = 30.0
#: the largest cell count the schema allows (solver.schema numerics.cells)
MAX_CELLS = 2_000_000
MIN_CELLS = 10
#: errors must fall with resolution from this many cells on:
#: coarser grids under-resolve the release (the flume's 5.6 m wedge gets 19
#: cells at 400 over its 115 m)
CONVERGENCE_FROM = 400

#: What the workflow's accuracy jobs run (workflow/rules/accuracy.smk; the study
#: report shows them): the default study's scheme at 100-800 cells.  Each scheme
#: is a kernel of its own to compile (tens of seconds on a fresh checkout, for
#: each scene's effects) and a 1,600-cell row needs a 12,800-cell reference (18 s
#: of CPU against 4.7 s for 6,400 cells, measured under load).  With these the
#: flume's job runs a 6,400-cell reference whose own error is a third or less of
#: the largest errors it measures (see REFERENCE_FACTOR), the dam break's none
#: (its exact solution), and each output's verdict from CONVERGENCE_FROM on
#: (400 / 800 cells) is the one that errors against 25,600 cells give.  Every
#: scheme, 100-1,600 cells: ``debrisflow accuracy SCENE`` (its defaults).
WORKFLOW_CELLS = (100, 200, 400, 800)
WORKFLOW_SCHEMES = ("hll2",)
