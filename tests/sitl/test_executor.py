"""The mission executor flies maze_survey.yaml on the real firmware in the pybullet maze."""

from __future__ import annotations

import numpy as np
import pytest

from companion.link.framing import Codec
from companion.mission.convert import mission_items
from companion.mission.executor import MissionExecutor
from companion.mission.protocol import MissionStore
from companion.mission.schema import load_mission
from sitl.lockstep import Lockstep, LockstepConfig

pytestmark = pytest.mark.sitl


def fly_mission(sim: Lockstep, mission, seconds: float):
    store = MissionStore(mission=mission_items(mission))
    ex = MissionExecutor(store, mission.origin, mission.speed_m_s)
    codec = Codec(1, 191)
    start = len(sim.messages)
    ex.start()
    track = []
    for _ in range(int(seconds * 100)):
        for msg in ex.step(sim.t_s, sim.messages[start:]):
            sim.send(msg, codec)
        start = len(sim.messages)
        sim.step()
        if sim.step_count % 50 == 0:
            track.append(sim.vehicle.state.pos_m.copy())
        if ex.state in ("done", "stopped") and not sim.fw.debug().armed:
            break
    return ex, np.array(track)


def test_maze_survey_is_flown_and_landed_on_the_goal_zone():
    mission = load_mission("missions/maze_survey.yaml")
    sim = Lockstep(LockstepConfig(seed=0, backend="pybullet", world="maze"))
    assert sim.wait_healthy(5)
    ex, track = fly_mission(sim, mission, 90.0)
    assert ex.state == "done", ex.reason
    assert ex.reached == list(range(len(mission_items(mission))))
    assert not sim.fw.debug().armed
    end = sim.vehicle.state.pos_m
    goal = mission.landing_zones[0]
    assert np.hypot(end[0] - goal.n, end[1] - goal.e) < 0.3
    assert sim.vehicle.collisions == 0 and sim.vehicle.hard_contacts == 0
    length = np.sum(np.linalg.norm(np.diff(track[:, :2], axis=0), axis=1))
    assert 14.0 < length < 17.0  # 15 m of corridor


def test_a_failsafe_stops_the_executor_and_says_why():
    mission = load_mission("missions/maze_survey.yaml")
    sim = Lockstep(LockstepConfig(seed=0, backend="pybullet", world="maze"))
    assert sim.wait_healthy(5)
    sim.ticks_hook.append(lambda s: setattr(s.battery, "voltage_offset_v", -2.5)
                          if s.t_s > 8 else None)
    ex, _ = fly_mission(sim, mission, 40.0)
    assert ex.state == "stopped" and "left the mission" in ex.reason
