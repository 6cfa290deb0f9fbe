"""TIMESYNC between a companion component and the real firmware (lockstep, in-process)."""

from __future__ import annotations

import pytest

from companion.link.framing import Codec
from companion.link.timesync import TimeSync
from sitl.lockstep import Lockstep, LockstepConfig


def test_companion_time_converts_to_fc_time():
    sim = Lockstep(LockstepConfig(seed=1))
    ts = TimeSync()
    codec = Codec(1, 191)
    offset_s = 1234.5  # the companion's clock started long before the FC's
    start = len(sim.messages)
    for _ in range(400):  # 4 s
        now = sim.t_s + offset_s
        for msg in ts.step(now, sim.messages[start:]):
            sim.send(msg, codec)
        start = len(sim.messages)
        sim.step()
    assert ts.synced and ts.samples >= 3
    # the FC's clock is the simulation clock: conversion within one FC step (10 ms)
    assert ts.fc_time_us(sim.t_s + offset_s) == pytest.approx(sim.t_us, abs=10_000)
