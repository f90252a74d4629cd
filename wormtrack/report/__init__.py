"""Surface-comparison reports: many experiments -> one table of the paper's table 2, with plots.

manifest   load_manifest(): which videos, on which surface, in which direction
batch      Experiment, run_experiment(): one video -> its stride table or its error;
           result cache; local process pool or Dask distributed execution
aggregate  surface_table(): per surface and direction statistics, Welch's t-test and
           bootstrap CI against a reference; the paper's table 2
figures    bar charts, trajectory grid, speed-vs-length scatter
render     table.md and the self-contained report.html
run        run_report(): all of the above into one folder

References
----------
Ge et al. (2019), section 6 and table 2.
"""

from wormtrack.report.aggregate import (
    COMPARISON_COLUMNS, PAPER_COLUMNS, PAPER_TABLE2, TABLE_COLUMNS, bootstrap_mean_difference, surface_table,
    welch_test, with_paper_values,
)
from wormtrack.report.batch import Experiment, ExperimentResult, analyze_experiment, run_experiment
from wormtrack.report.manifest import MANIFEST_COLUMNS, load_manifest
from wormtrack.report.run import EXPERIMENT_COLUMNS, Report, run_report

__all__ = [
    "load_manifest", "run_report", "Report", "Experiment", "ExperimentResult", "run_experiment", "analyze_experiment",
    "surface_table", "welch_test", "bootstrap_mean_difference", "with_paper_values",
    "MANIFEST_COLUMNS", "TABLE_COLUMNS", "COMPARISON_COLUMNS", "PAPER_COLUMNS", "PAPER_TABLE2", "EXPERIMENT_COLUMNS",
]
