"""Mission-start requests a ground station sends to the autopilot, answered by the companion."""

from __future__ import annotations

from companion.link import dialect
from companion.link.framing import Codec, FrameScanner
from companion.mission.executor import MISSION_MODE, MissionStartProxy, is_mission_start

MAV = dialect.load()


def _from_gcs(msg):
    """``msg`` as it arrives from a ground station (255, 190): packed and parsed again."""
    return FrameScanner().feed(Codec(255, 190).pack(msg))[0]


class FakeExecutor:
    """Stands in for MissionExecutor: records start() and reports a chosen state."""

    def __init__(self, state_after_start: str):
        self.state = "idle"
        self.starts = 0
        self._after = state_after_start

    def start(self):
        self.starts += 1
        self.state = self._after


def _do_set_mode(main, sub, target=(1, 1)):
    return MAV.MAVLink_command_long_message(*target, 176, 0, 1, main, sub, 0, 0, 0, 0)


def test_the_requests_that_start_a_mission_are_recognised():
    assert is_mission_start(_do_set_mode(4, 4))
    assert is_mission_start(MAV.MAVLink_command_long_message(1, 0, 300, 0, 0, 0, 0, 0, 0, 0, 0))
    assert is_mission_start(MAV.MAVLink_set_mode_message(1, 1, MISSION_MODE))


def test_other_modes_and_other_vehicles_pass_through():
    assert not is_mission_start(_do_set_mode(4, 3))  # AUTO.LOITER
    assert not is_mission_start(_do_set_mode(4, 4, target=(2, 1)))
    assert not is_mission_start(_do_set_mode(4, 4, target=(1, 191)))
    assert not is_mission_start(MAV.MAVLink_set_mode_message(1, 1, (4 << 16) | (6 << 24)))
    assert not is_mission_start(MAV.MAVLink_set_mode_message(2, 1, MISSION_MODE))
    assert not is_mission_start(MAV.MAVLink_heartbeat_message(6, 8, 0, 0, 0, 3))


def test_do_set_mode_is_acked_to_the_requester_once_the_executor_flies():
    executor = FakeExecutor("arming")
    proxy = MissionStartProxy(executor)
    assert proxy.step(0.0, [_from_gcs(_do_set_mode(4, 4))]) == []
    assert executor.starts == 1
    executor.state = "fly"
    (ack,) = proxy.step(0.5, [])
    assert (ack.command, ack.result) == (176, 0)
    assert (ack.target_system, ack.target_component) == (255, 190)
    assert proxy.step(0.6, []) == []  # acked once


def test_a_start_that_does_not_reach_the_mission_mode_is_refused_after_3_s():
    executor = FakeExecutor("arming")
    proxy = MissionStartProxy(executor)
    proxy.step(0.0, [_from_gcs(MAV.MAVLink_command_long_message(1, 1, 300, 0, *[0] * 7))])
    assert proxy.step(2.9, []) == []
    (ack,) = proxy.step(3.1, [])
    assert (ack.command, ack.result) == (300, 4)


def test_no_mission_is_refused_at_once():
    proxy = MissionStartProxy(FakeExecutor("idle"))
    (ack,) = proxy.step(0.0, [_from_gcs(_do_set_mode(4, 4))])
    assert ack.result == 4


def test_legacy_set_mode_starts_the_executor_without_an_ack():
    executor = FakeExecutor("arming")
    proxy = MissionStartProxy(executor)
    assert proxy.step(0.0, [_from_gcs(MAV.MAVLink_set_mode_message(1, 1, MISSION_MODE))]) == []
    executor.state = "fly"
    assert proxy.step(0.5, []) == []
    assert executor.starts == 1
