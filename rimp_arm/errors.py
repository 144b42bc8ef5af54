"""The exception every layer raises for input it cannot take (the lowest layer: it imports
nothing of rimp_arm, so plants, the scenario loader and the studies can all raise it)."""

from __future__ import annotations


class ScenarioError(ValueError):
    """A scenario that cannot run; the message names file, key and what is allowed."""
