"""Shared fixtures (keep this file small)."""

from __future__ import annotations

import pytest

from needleplan.robot import Robot


@pytest.fixture(scope="session")
def robot() -> Robot:
    """The seed robot (CONVENTIONS.md): base 290 mm, platform 130 mm, l1 170 mm, l2 130 mm."""
    return Robot.default()
