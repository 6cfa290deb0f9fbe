"""Sans-I/O runtime: components stepped on a simulation clock over an in-process link."""

from __future__ import annotations

import pytest

from companion.link.framing import Codec
from companion.link.link import MavLink
from companion.link.transports import inproc_pair
from companion.runtime.component import Component, SimClock, WallClock
from companion.runtime.heartbeat import Heartbeat
from companion.runtime.runner import Runner


class Echo:
    """Answers every HEARTBEAT it hears from system 255 with a STATUSTEXT."""

    system_id = 1
    component_id = 191

    def __init__(self, mav):
        self.mav = mav
        self.heard: list[float] = []

    def step(self, now_s, inbox):
        out = []
        for msg in inbox:
            if msg.get_type() == "HEARTBEAT" and msg.get_srcSystem() == 255:
                self.heard.append(now_s)
                out.append(self.mav.MAVLink_statustext_message(6, b"pong", 0, 0))
        return out


def test_heartbeat_is_one_hertz_on_sim_clock():
    hb = Heartbeat(1, 197)
    assert isinstance(hb, Component)
    times = [t / 100 for t in range(0, 1001)]
    sent = [t for t in times if hb.step(t, [])]
    assert sent == pytest.approx([float(i) for i in range(11)])


def test_runner_moves_messages_both_ways_through_pack_and_parse(mav):
    a, b = inproc_pair()
    vehicle_side = MavLink(a)
    gcs = MavLink(b, Codec(255, 190))
    clock = SimClock()
    echo = Echo(mav)
    runner = Runner(clock, [vehicle_side], [Heartbeat(1, 197), echo])
    got = []
    for _ in range(250):  # 2.5 s in 10 ms ticks
        runner.tick()
        got += gcs.receive()
        if clock.now_s() == pytest.approx(1.0):
            gcs.send(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
        clock.advance(0.01)
    types = [(m.get_type(), m.get_srcComponent()) for m in got]
    assert types.count(("HEARTBEAT", 197)) == 3  # t = 0, 1, 2
    assert ("STATUSTEXT", 191) in types
    assert echo.heard and 1.0 <= echo.heard[0] <= 1.05


def test_local_components_hear_each_other(mav):
    class Listener:
        system_id, component_id = 1, 100

        def __init__(self):
            self.heard: list[int] = []

        def step(self, now_s, inbox):
            self.heard += [m.get_srcComponent() for m in inbox if m.get_type() == "HEARTBEAT"]
            return []

    listener = Listener()
    runner = Runner(SimClock(), [], [Heartbeat(1, 197), listener])
    runner.tick()
    runner.tick()
    assert listener.heard == [197]


def test_sim_clock_is_explicit_and_monotonic():
    clock = SimClock(5.0)
    assert clock.now_s() == 5.0
    clock.sleep_until(7.5)
    assert clock.now_s() == 7.5
    clock.sleep_until(1.0)
    assert clock.now_s() == 7.5
    with pytest.raises(ValueError, match="dt_s"):
        clock.advance(-1)


def test_wall_clock_starts_near_zero():
    assert 0 <= WallClock().now_s() < 0.5
