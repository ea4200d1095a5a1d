"""Shared fixtures. Helper functions and the paper's data live in tests/helpers.py."""

from __future__ import annotations

import pytest
from helpers import paper_beam


@pytest.fixture(scope="session")
def beam():
    """The paper's cantilever at 20 elements (:func:`hmenv.paper.beam`)."""
    return paper_beam()
