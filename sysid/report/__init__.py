"""The report: figures (matplotlib, Agg) and one self-contained HTML file with the tables as CSV.

Knows nothing of training or of run directories: it draws fitted models and the tables of
:mod:`sysid.diagnostics` (run by the experiment pipeline) and writes ``report.html`` and ``tables/*.csv``.
"""

from sysid.report.curves import learning_curve_figure
from sysid.report.figures import (
                                  eigenvalue_figure,
                                  energy_figure,
                                  make_figures,
                                  rollout_figure,
                                  split_figure,
                                  torque_figure,
)
from sysid.report.html import REPORT_NAME, TABLES_DIR, build_report, figure_to_png, write_report

__all__ = ["write_report", "build_report", "make_figures", "torque_figure", "split_figure",
           "eigenvalue_figure", "energy_figure", "rollout_figure", "learning_curve_figure", "figure_to_png",
           "REPORT_NAME", "TABLES_DIR"]
