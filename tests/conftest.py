"""Shared fixtures: the generated dialect and helpers to build messages."""

from __future__ import annotations

import os

os.environ.setdefault("MAVLINK20", "1")

import pytest

from companion.link import dialect


@pytest.fixture(scope="session")
def mav():
    """The generated Veg dialect module (pymavlink)."""
    return dialect.load()
