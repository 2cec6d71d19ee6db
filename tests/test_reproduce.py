"""The paper's reproduction, --quick plan, end to end (data, parallel resumable sweep, figures, page)."""

from __future__ import annotations

import json
import sys
from pathlib import Path

import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import reproduce  # noqa: E402  (benchmarks/reproduce.py)


def test_quick_reproduction(reference_data, tmp_path, capsys):
    out = tmp_path / "results"
    assert reproduce.main(["--quick", "--out", str(out), "--reference", str(reference_data), "--workers", "1"]) == 0
    page = (out / "results.md").read_text()
    for heading in ("Table 1", "Figure 5", "Figure 8", "sensor noise"):
        assert heading in page
    runs = pd.read_csv(out / "results.csv")
    assert (runs["status"] == "ok").all()
    table = pd.read_csv(out / "summary_cartpole_table.csv")
    assert set(table["held_out"]) == {"move_pos", "swingup", "revolution", "move_neg"}
    assert set(table["model"]) == set(reproduce_plan_models())
    structured = runs[runs["model"].str.startswith("delan") | runs["model"].str.startswith("lr-consistent")]
    assert (structured["min_eig_H"] > 0).all()  # every learned H positive definite on the test states
    for png in out.glob("fig*.png"):
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(list(out.glob("fig*.png"))) >= 6
    # a second run resumes: every fit is already in the log, none is redone
    lines = (out / "results.jsonl").read_text().splitlines()
    assert reproduce.main(["--quick", "--out", str(out), "--reference", str(reference_data), "--workers", "1"]) == 0
    assert (out / "results.jsonl").read_text().splitlines() == lines
    assert all(json.loads(l)["status"] == "ok" for l in lines)


def reproduce_plan_models() -> tuple[str, ...]:
    from sysid.experiments.reproduce import QUICK

    return QUICK.table_models


def test_missing_reference_data_is_one_line(tmp_path, capsys):
    assert reproduce.main(["--quick", "--out", str(tmp_path / "o"), "--reference", str(tmp_path / "none")]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "reference data not found" in err[0]
