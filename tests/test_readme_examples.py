"""The README's Python example for a measured log runs as written (its data folder taken from the fixture)."""

from __future__ import annotations

import re

import pandas as pd
from conftest import ROOT


def _python_blocks() -> list[str]:
    return re.findall(r"```python\n(.*?)```", (ROOT / "README.md").read_text(encoding="utf-8"), flags=re.S)


def test_the_measured_log_example_runs_and_scores_against_the_measured_torque(tx40_dir):
    blocks = [b for b in _python_blocks() if "run_measured" in b]
    assert len(blocks) == 1, "the README's measured-log example is gone or doubled"
    code = blocks[0]
    line = 'D = "../shared/data/real/staubli_tx40"'
    assert line in code
    namespace: dict = {}
    exec(compile(code.replace(line, f"D = {str(tx40_dir)!r}"), "README.md", "exec"), namespace)  # noqa: S102
    summary = namespace["diagnostics"].measured_summary_table(namespace["tables"])
    assert isinstance(summary, pd.DataFrame)
    assert {"lr", "lr-consistent"} <= set(summary["model"])
    assert namespace["test"].measured and len(namespace["test"]) < len(namespace["log"])
