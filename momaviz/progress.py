"""How long work reports progress without printing: the caller hands in a ``Stage`` factory (the
CLI's makes progress bars) and the library advances what it returns."""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol


class Tracker(Protocol):
    """What a stage advances: ``update(n)`` after n more units; ``total`` may be set late."""

    total: int | float | None

    def update(self, n: int = 1) -> object: ...

    def set_postfix_str(self, s: str) -> object:
        """A short running note beside the bar (the training loss)."""
        ...


Stage = Callable[[str, int], Tracker]  # (stage name, total units or 0 if not known yet) -> tracker


class _Silent:
    total: int | float | None = None

    def update(self, n: int = 1) -> None:
        return None

    def set_postfix_str(self, s: str) -> None:
        return None


def silent(name: str, total: int) -> Tracker:
    """A ``Stage`` that reports nowhere (the default)."""
    return _Silent()
