"""Fixtures for tests that drive the real firmware (host library) through MAVLink."""

from __future__ import annotations

import pytest

from sitl.lockstep import Lockstep, LockstepConfig


@pytest.fixture
def sim():
    """A vehicle on the ground with mocap, settled and healthy."""
    s = Lockstep(LockstepConfig(seed=3))
    assert s.wait_healthy(5.0)
    return s


def flying(s: Lockstep, alt_m: float = 1.0) -> Lockstep:
    """Arm and take off to ``alt_m``, then let it settle."""
    mav = s.mav
    assert s.arm() == mav.MAV_RESULT_ACCEPTED
    assert s.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, alt_m) == 0
    assert s.run_until(lambda: s.mode() == "HOLD", 10.0)
    s.run(2.0)
    return s
