"""Repository-wide pytest configuration: markers used by the test suite."""

from __future__ import annotations

import pytest


def pytest_configure(config: pytest.Config) -> None:
    # Registered, not deselected: `pytest -m "not slow"` skips them on request.
    config.addinivalue_line(
        "markers", "slow: takes tens of seconds (colcon builds, installed executables); run by default"
    )
