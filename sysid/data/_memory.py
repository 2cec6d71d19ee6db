"""How much memory the machine has free, to refuse a request that cannot fit before allocating it."""

from __future__ import annotations

import os

from sysid.errors import DatasetError

__all__ = ["available_memory", "check_fits"]


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (``MemAvailable`` of ``/proc/meminfo``), or ``None``."""
    try:
        with open("/proc/meminfo", encoding="ascii") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def check_fits(n_bytes: float, what: str, hint: str) -> None:
    """Refuse ``what`` if its estimated ``n_bytes`` exceed the memory available now.

    Raises:
        DatasetError: ``"<what> would need about X GiB, more than the Y GiB of memory available; <hint>"``.
    """
    free = available_memory()
    if free is not None and n_bytes > free:
        raise DatasetError(f"{what} would need about {n_bytes / 2**30:.3g} GiB, more than the "
                           f"{free / 2**30:.3g} GiB of memory available; {hint}")
