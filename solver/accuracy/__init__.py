"""What accuracy costs in time: error against wall time per scheme and resolution.

``debrisflow accuracy SCENE`` (docs/interface.md) runs one scene with every
scheme at every resolution and measures two things per run:

* the **wall time**: the median of 5-9 repeats of the solver's own
  ``summary["wall_time"]`` (the stepping loop only, the compiled kernel loaded
  and warmed beforehand), so set-up, output and compilation are not counted;
  the repeats run in rounds over all (scheme, cells), so that load from other
  jobs on a shared machine spreads over every run rather than spoiling one;
* the **error**, measured against

  - the exact solution where the scene has one (:func:`exact_solution_for`):
    the generalised Mangeney et al. (2000) dam break; the error is the L1 norm
    of the depth over the part of the bed where the finite reservoir still
    matches the infinite one, divided by the released mass (per unit width);
  - otherwise a much finer reference run (the scene's own scheme at
    :data:`REFERENCE_FACTOR` times the finest resolution asked for), for the
    quantities a study actually uses: the arrival time at each gauge (absolute,
    s) and the peak depth at each gauge (relative to the reference's).

The observed order of convergence between successive resolutions N1 < N2 is
``p = log(e1 / e2) / log(N2 / N1)``.  Whether each output converges at all,
i.e. its error falls at every refinement from :data:`CONVERGENCE_FROM` cells
on, is :func:`convergence`; the table names every output that does not, and a
study's report repeats it beside that output's indices.  Results go to ``accuracy.csv`` (one row
per scheme and resolution), ``accuracy.json`` (units, the reference and its
own estimated error, the settings and the command that repeats the study) and
``accuracy.png`` (a log-log work-precision plot: error against wall time, one line per
scheme, points labelled by cell count, observed orders in the legend).


The package, by concept: :mod:`~solver.accuracy.settings` (resolutions, reference,
timing, verdict thresholds), :mod:`~solver.accuracy.solutions` (exact solutions and the
L1 error), :mod:`~solver.accuracy.convergence` (errors, orders, verdicts),
:mod:`~solver.accuracy.study` (the runs), :mod:`~solver.accuracy.outputs` (CSV, JSON,
plot, table) and :mod:`~solver.accuracy.cli` (the command).
"""

from solver.accuracy.cli import accuracy_cli, parse_cells, parse_schemes
from solver.accuracy.convergence import (
                                         convergence,
                                         describe_column,
                                         format_errors,
                                         gauge_errors,
                                         gauge_label,
                                         nanmax,
                                         not_converging,
                                         observed_orders,
                                         time_step_limited,
)
from solver.accuracy.outputs import format_table, plot, write_csv, write_outputs
from solver.accuracy.settings import (
                                         CONVERGENCE_FROM,
                                         DEFAULT_CELLS,
                                         MAX_CELLS,
                                         MAX_REPEATS,
                                         MIN_CELLS,
                                         MIN_REPEATS,
                                         REFERENCE_FACTOR,
                                         TIME_BUDGET,
                                         TIME_STEP_FACTOR,
                                         TIME_STEP_WARN,
                                         WORKFLOW_CELLS,
                                         WORKFLOW_SCHEMES,
)
from solver.accuracy.solutions import ExactSolution, exact_solution_for, l1_error
from solver.accuracy.study import AccuracyStudy, Row, accuracy_study, reproduce_command, same_result

__all__ = [
    "AccuracyStudy", "CONVERGENCE_FROM", "DEFAULT_CELLS", "ExactSolution", "MAX_CELLS",
    "MAX_REPEATS", "MIN_CELLS", "MIN_REPEATS", "REFERENCE_FACTOR", "Row", "TIME_BUDGET",
    "TIME_STEP_FACTOR", "TIME_STEP_WARN", "accuracy_cli", "accuracy_study", "convergence",
    "describe_column", "exact_solution_for", "format_errors", "format_table", "gauge_errors",
    "gauge_label", "l1_error", "nanmax", "not_converging", "observed_orders", "parse_cells",
    "parse_schemes", "plot", "reproduce_command", "same_result", "time_step_limited",
    "WORKFLOW_CELLS", "WORKFLOW_SCHEMES", "write_csv", "write_outputs",
]
