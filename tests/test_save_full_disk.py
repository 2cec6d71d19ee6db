"""A model saved onto a full disk fails with the OSError that says so (the CLI's one line), not a RuntimeError."""

from __future__ import annotations

import contextlib
import errno
from pathlib import Path

import pytest
import torch

import sysid.identifiers.training as training


@pytest.mark.skipif(not Path("/dev/full").exists(), reason="needs /dev/full (Linux) to simulate a full disk")
def test_save_atomic_on_a_full_disk_raises_oserror(monkeypatch, tmp_path):
    @contextlib.contextmanager
    def onto_full_disk(path):
        yield Path("/dev/full")                      # every write there fails with ENOSPC

    monkeypatch.setattr(training, "atomic_path", onto_full_disk)
    with pytest.raises(OSError) as info:
        training.save_atomic({"w": torch.zeros(1000)}, tmp_path / "weights.pt")
    assert info.value.errno == errno.ENOSPC
