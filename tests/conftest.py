"""Shared fixtures."""

import pytest

from sim.layout import get_layout, layout_names


@pytest.fixture(params=layout_names())
def layout(request: pytest.FixtureRequest):
    """Every shipped layout."""
    return get_layout(request.param)
