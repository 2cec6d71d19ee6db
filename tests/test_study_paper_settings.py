"""benchmarks/study_paper_settings.py, the paper's settings study.

Its smallest run gives the expected tables, and its configurations are what they claim (one factor switched
at a time; raw inputs really unstandardized).
"""

from __future__ import annotations

import math
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "benchmarks"))
import study_paper_settings as study  # noqa: E402  (benchmarks/study_paper_settings.py)

QUICK = ["ffnn-paper", "ffnn-sysid", "free:paper", "free:sysid", "free:paper+angles", "free:sysid+angles"]


def _tables(text: str) -> list[dict[str, list[str]]]:
    """The Markdown tables of ``text``: per table, first cell -> the other cells."""
    tables: list[dict[str, list[str]]] = []
    inside = False
    for ln in text.splitlines():
        if ln.startswith("| "):
            if not inside:
                tables.append({})
            tables[-1][ln.split("|")[1].strip()] = [c.strip() for c in ln.split("|")[2:-1]]
        inside = ln.startswith("|")
    return tables


def test_quick_run_prints_the_table(tmp_path, capsys):
    assert study.main(["--quick", "--executor", "serial", "--out", str(tmp_path / "runs.jsonl")]) == 0
    rows, factors = _tables(capsys.readouterr().out)
    assert rows["configuration"] == ["2 swingup", "2 ÷ ffnn-paper"]
    assert set(rows) == {"configuration", *QUICK[:4], "paper Table 1: DeLaN", "paper Table 1: DeLaN (τ2 := 0)",
                         "paper Table 1: FF-NN"}
    assert set(factors) == {"configuration", *QUICK}
    assert factors["configuration"][:4] == ["mean ± std", "median", "÷ its base", "÷ ffnn-paper"]
    for name in QUICK[4:]:
        assert math.isfinite(float(factors[name][2])) and factors[name][5] in ("0/1", "1/1")
    for name in QUICK[:4]:
        mean, std = (float(x) for x in rows[name][0].split(" ± "))
        ratio = float(rows[name][1])
        assert math.isfinite(mean) and mean > 0 and std == 0.0 and math.isfinite(ratio) and ratio > 0
    assert float(rows["ffnn-paper"][1]) == 1.0
    assert rows["paper Table 1: DeLaN"][0] == "85.8 ± 58"          # the paper's figures beside
    assert (tmp_path / "runs.jsonl").is_file()


def test_each_switch_changes_exactly_its_factor():
    paper, sysid = study.CONFIGS["free:paper"][1], study.CONFIGS["free:sysid"][1]
    assert set(paper) == set(sysid) and all(paper[k] != sysid[k] for k in ("activation", "batch_size", "lr"))
    for factor, keys in study.FACTORS.items():
        up = study.CONFIGS[f"free:paper+{factor}"][1]
        down = study.CONFIGS[f"free:sysid+{factor}"][1]
        assert {k for k in paper if up[k] != paper[k]} == {k for k in keys if paper[k] != sysid[k]}
        assert {k: up[k] for k in keys} == {k: sysid[k] for k in keys}
        assert {k for k in sysid if down[k] != sysid[k]} == {k for k in keys if paper[k] != sysid[k]}
    assert study.CONFIGS["zero:paper"][0] == "delan-zero" and study.CONFIGS["free:paper"][0] == "delan-free"


def test_raw_inputs_leave_q_unstandardized(tmp_path):
    import sysid
    from sysid.data import generate_cartpole

    robot = sysid.load_robot("cartpole")
    data = generate_cartpole(robot, kinds=["move_pos"], count=1, seed=0, rate=20.0)
    raw = study.make_model("free:paper", robot, epochs=1, seed=0).fit(data).module.net
    scaled = study.make_model("free:paper+input_scaling", robot, epochs=1, seed=0).fit(data).module.net
    assert raw.q_mean.abs().max() == 0 and (raw.q_std == 1).all()
    assert scaled.q_mean.abs().max() > 0 and (scaled.q_std != 1).all()
