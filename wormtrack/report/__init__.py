"""Surface-comparison reports: many experiments -> one table of the paper's table 2, with plots.

manifest   load_manifest(): which videos, on which surface, in which direction
batch      Experiment (.to_config()), run_experiment(): one video -> its stride table or
           its error; result cache; local process pool or Dask distributed execution
aggregate  surface_table(): per surface and direction statistics, Welch's t-test and
           bootstrap CI against a reference; the paper's table 2
run        ReportConfig, run_report(): a manifest in, a Report (tables, per-video results) out
style      one colour per surface and direction, labels (the figures are wormtrack.plots')
render     table.md and the self-contained report.html
save       save_report(): a Report into its folder (tables, figures, page, provenance)

References
----------
Ge et al. (2019), section 6 and table 2.
"""

from wormtrack.report.aggregate import (
    PAPER_TABLE2, bootstrap_mean_difference, surface_table, welch_test, with_paper_values,
)
from wormtrack.report.batch import Experiment, ExperimentResult, analyze_experiment, run_experiment
from wormtrack.report.manifest import load_manifest
from wormtrack.report.run import Report, ReportConfig, run_report
from wormtrack.report.save import save_report
from wormtrack.schema import COMPARISON_COLUMNS, EXPERIMENT_COLUMNS, MANIFEST_COLUMNS, PAPER_COLUMNS
from wormtrack.schema import REPORT_TABLE_COLUMNS as TABLE_COLUMNS

__all__ = [
    "load_manifest", "run_report", "save_report", "ReportConfig", "Report", "Experiment", "ExperimentResult",
    "run_experiment", "analyze_experiment", "surface_table", "welch_test", "bootstrap_mean_difference",
    "with_paper_values", "MANIFEST_COLUMNS", "TABLE_COLUMNS", "COMPARISON_COLUMNS", "PAPER_COLUMNS", "PAPER_TABLE2",
    "EXPERIMENT_COLUMNS",
]
