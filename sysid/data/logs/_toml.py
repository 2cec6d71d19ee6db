"""Read the small TOML files of the importer (drive files, column mappings) with one-line errors."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import tomllib

__all__ = ["read_toml"]


def read_toml(path: str | Path, error: type[Exception], what: str) -> dict[str, Any]:
    """The TOML table in ``path``; ``error("<what> file not found: ...")`` or ``"... is not valid TOML"``."""
    path = Path(path)
    if not path.is_file():
        raise error(f"{what} file not found: {path}")
    try:
        return tomllib.loads(path.read_text())
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise error(f"{what} file {path} is not valid TOML: {exc}") from None
