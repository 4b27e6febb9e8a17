"""Shared fixtures: small scenarios built through the public API."""

from __future__ import annotations

import pytest

from box_scenarios import box_scenario


@pytest.fixture
def make_box():
    return box_scenario
