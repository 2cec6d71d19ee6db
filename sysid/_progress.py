"""The progress bar of a long loop in any layer (data generation, fitting): one rich bar, on a terminal only.

A library function that takes ``progress=True`` draws it through :func:`task_bar`; off a terminal (a pipe, a
notebook's captured output, CI) the bar is disabled, so it neither leaves blank lines nor slows the loop. The
training loop's own bar (:mod:`sysid.identifiers.training`), with its loss columns, stays there.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any

__all__ = ["TaskBar", "task_bar"]


@dataclass
class TaskBar:
    """A running bar: :meth:`advance` by one item, :meth:`describe` to change its text."""

    _bar: Any
    _task: Any

    def advance(self) -> None:
        """One more item done."""
        self._bar.advance(self._task)

    def describe(self, text: str) -> None:
        """Replace the bar's description (e.g. which item runs and what it is doing)."""
        self._bar.update(self._task, description=text)


@contextmanager
def task_bar(description: str, total: int) -> Iterator[TaskBar]:
    """A transient bar of ``total`` items, drawn while the block runs (on a terminal only).

    Args:
        description: the bar's text.
        total: the number of items.
    """
    from rich.console import Console
    from rich.progress import Progress

    with Progress(transient=True, disable=not Console().is_terminal) as bar:
        yield TaskBar(bar, bar.add_task(description, total=int(total)))
