"""The README's Python examples run as written (the measured log's folder from a fixture; the other shorter)."""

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


def test_the_first_example_runs_with_fewer_trajectories_and_epochs():
    """The "From Python" example on the cartpole, at 2 trajectories per kind and 2 epochs (the README's 5 and 200)."""
    code = _python_blocks()[0]
    assert "generate_cartpole(robot, count=5)" in code and "epochs=200" in code
    namespace: dict = {}
    exec(compile(code.replace("count=5", "count=2").replace("epochs=200", "epochs=2"), "README.md", "exec"),  # noqa: S102
         namespace)
    summary = namespace["diagnostics"].summary_table(namespace["tables"])
    assert list(summary["model"]) == ["delan-principled"]
    assert set(namespace["test"].kinds) == {"revolution"} and "revolution" not in namespace["train"].kinds
