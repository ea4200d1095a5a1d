"""The search-callback contract shared by the agents and hmenv's recorders.

An agent calls ``callback(generation_index, X (n, d), errors (n,), state)`` after each batch
of evaluated designs. Each row of X is one forward solve, unless ``state`` has an int attribute
``solves``: the solves charged so far (the gradient agents charge 2 for a value-and-gradient).
"""

from __future__ import annotations

from typing import Any


def solves_after(state: Any, before: int, rows: int) -> int:
    """Forward solves used once a callback's batch of ``rows`` designs was evaluated:
    ``state.solves`` where the agent's state counts them, else ``before + rows``."""
    solves = getattr(state, "solves", None)
    return before + rows if solves is None else int(solves)
