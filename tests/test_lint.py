"""The code keeps the repository's ruff configuration (``[tool.ruff]`` in pyproject.toml)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_check_is_clean():
    proc = subprocess.run([sys.executable, "-m", "ruff", "check", "--no-cache", "sysid", "tests", "benchmarks"],
                          cwd=ROOT, capture_output=True, text=True)
    assert "No module named ruff" not in proc.stderr, "ruff is not installed: pip install -e '.[dev]'"
    assert proc.returncode == 0, f"ruff check found problems:\n{proc.stdout}{proc.stderr}"
