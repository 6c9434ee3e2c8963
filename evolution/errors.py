"""The evolution package's exceptions and warnings."""

from __future__ import annotations

from runtime.errors import MimesysError

__all__ = ["EvolutionError", "EvolutionWarning"]


class EvolutionError(MimesysError):
    """An Active Line, genome, session or target is unusable; the message names it and what was expected."""


class EvolutionWarning(UserWarning):
    """Something works but worse than it should (e.g. Dijkstra distances because potpourri3d is missing)."""
