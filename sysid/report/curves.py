"""Figures of sweep results (many fits summarized), as opposed to :mod:`sysid.report.figures`' figures of one run.

Every function returns a new figure on an Agg canvas (:func:`sysid.report.figures.new_figure`) and touches no
global pyplot state and no file.
"""

from __future__ import annotations

import pandas as pd
from matplotlib.figure import Figure

from sysid.report.figures import new_figure

__all__ = ["learning_curve_figure"]


def learning_curve_figure(summary: pd.DataFrame, xlabel: str, title: str,
                          ylabel: str = "test MSE of u (mean, 95% CI)") -> Figure:
    """A learning curve per model: the mean of a metric over seeds against a level, with its 95 % band (log y).

    Args:
        summary: :func:`sysid.experiments.sweep.summarize` rows with ``model``, ``level``, ``mean``, ``ci_low``
            and ``ci_high`` (a lower bound below ``mean / 1000`` is drawn at ``mean / 1000``).
        xlabel: the x axis's label (the level swept).
        title: the figure's title.
        ylabel: the y axis's label.
    """
    fig, axes = new_figure(1, 1, width=6.0, height=3.6)
    ax = axes[0, 0]
    for model, g in summary.groupby("model", sort=False):
        g = g.sort_values("level")
        ax.plot(g["level"], g["mean"], marker="o", label=model)
        ax.fill_between(g["level"], g["ci_low"].clip(lower=g["mean"] * 1e-3), g["ci_high"], alpha=0.2)
    ax.set_yscale("log")
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(title, fontsize=10)
    return fig
