"""The pybullet vehicle with the real firmware: physics checks and a mocap flight."""

from __future__ import annotations

import numpy as np
import pytest

from sitl.lockstep import Lockstep, LockstepConfig
from sitl.rigid_body import BodyState
from tests.firmware.conftest import flying

pytestmark = pytest.mark.sitl


def _pb(**kw) -> Lockstep:
    return Lockstep(LockstepConfig(backend="pybullet", **kw))


def test_hover_thrust_equals_weight_within_1_percent():
    sim = _pb(seed=2)
    assert sim.wait_healthy(5)
    flying(sim, 1.0)
    sim.run(3.0)
    thrusts = []
    for _ in range(200):
        sim.run(0.01)
        thrusts.append(sim.vehicle.rotors.thrusts_n().sum())
    weight = sim.af.mass_kg * sim.af.gravity_m_s2
    assert np.mean(thrusts) == pytest.approx(weight, rel=0.01)


def test_free_fall_matches_g():
    sim = _pb(seed=1, initial_state=BodyState(pos_m=np.array([0.0, 0.0, -20.0])), mocap=False)
    z0 = sim.vehicle.state.pos_m[2]
    sim.run(0.2)  # disarmed: the rotors are still
    dz = sim.vehicle.state.pos_m[2] - z0
    # exact fall with linear drag k = D_z / m: z(t) = g t / k - g (1 - exp(-k t)) / k^2
    g, t = sim.af.gravity_m_s2, 0.2
    k = sim.af.linear_drag_kg_s.z / sim.af.mass_kg
    # (1 %: semi-implicit Euler at 1 ms adds dt/t = 0.5 % over 0.2 s)
    assert dz == pytest.approx(g * t / k - g * (1 - np.exp(-k * t)) / k**2, rel=0.01)
    assert dz == pytest.approx(0.5 * g * t**2, rel=0.05)  # and close to the drag-free drop


def test_the_accelerometer_samples_integrate_to_the_velocity_change_touchdown_included():
    """The FC reads the IMU every 10 ms; a touchdown stops the body within 1-2 ms. The
    samples are means over the period (the MPU-9250's low-pass), so they integrate to the
    velocity change: dropped from rest to rest, to ~0 (a point sample of the last 5 ms
    missed the impact and integrated to the free-fall speed, ~2.4 m/s)."""
    from sitl.rigid_body import quat_to_rot

    sim = _pb(seed=3, initial_state=BodyState(pos_m=np.array([0.0, 0.0, -0.3])), mocap=False)
    read = sim.imu.read
    dv = np.zeros(3)

    def integrate(rate, f_body):
        nonlocal dv
        r = quat_to_rot(sim.vehicle.state.q)
        dv += (r @ np.asarray(f_body) + np.array([0.0, 0.0, sim.af.gravity_m_s2])) * 0.01
        return read(rate, f_body)

    sim.imu.read = integrate
    sim.run(1.0)  # falls 0.3 m (0.25 s) and lies still on the ground
    assert abs(sim.vehicle.state.vel_m_s[2]) < 0.05
    assert abs(dv[2]) < 0.15, dv


@pytest.mark.parametrize(("rotor", "sign"), [(0, -1), (1, -1), (2, +1), (3, +1)])
def test_lost_rotor_yaws_the_way_its_missing_drag_torque_implies(rotor, sign):
    """Rotors 0/1 spin CCW and push the body +yaw (FRD); losing one leaves the CW pair's
    -yaw torque unbalanced, and the other way round."""
    sim = _pb(seed=3)
    assert sim.wait_healthy(5)
    flying(sim, 2.0)
    sim.vehicle.rotors.faults.thrust_scale[rotor] = 0.0
    sim.run(0.4)
    assert sign * sim.vehicle.state.rate_rad_s[2] > 0.5


def test_mocap_takeoff_hold_5cm_for_10s_and_land():
    sim = _pb(seed=4, world="maze")
    assert sim.wait_healthy(5)
    flying(sim, 1.0)
    hold = sim.vehicle.state.pos_m.copy()
    worst = 0.0
    for _ in range(100):
        sim.run(0.1)
        worst = max(worst, float(np.linalg.norm(sim.vehicle.state.pos_m - hold)))
    assert worst < 0.05
    assert sim.command(sim.mav.MAV_CMD_NAV_LAND) == 0
    assert sim.run_until(lambda: not sim.fw.debug().armed, 10.0)
    assert sim.vehicle.hard_contacts == 0 and sim.vehicle.collisions == 0


def test_wind_pushes_and_the_firmware_holds():
    sim = _pb(seed=5, wind_m_s=3.0)
    assert sim.wait_healthy(5)
    flying(sim, 1.5)
    sim.run(5.0)
    hold = sim.vehicle.state.pos_m.copy()
    err = []
    for _ in range(50):
        sim.run(0.1)
        err.append(np.linalg.norm(sim.vehicle.state.pos_m[:2] - hold[:2]))
    assert max(err) < 0.5  # gusts move it, the position loop brings it back


def test_a_collision_is_logged_with_where_it_happened_and_what_was_hit():
    """Dropped (rotors off) onto a person of the maze world: one collision, at the person, of
    kind "person"; landing on the floor is not one."""
    from companion.airframe import load_airframe
    from sitl.vehicle import PybulletVehicle
    from sitl.worlds import maze

    world = maze(0)
    person = next(o for o in world.objects if o.cls == "person")
    v = PybulletVehicle(load_airframe(), start_ned_m=(person.center[0], person.center[1], -2.5),
                        world=world)
    try:
        for _ in range(1500):
            v.step(np.zeros(4), 0.001)
        assert v.collisions == 1
        point, body = v.collision_log[0]
        assert world.body_kind(body) == "person"
        assert np.hypot(*(point[:2] - np.array(person.center[:2]))) < 0.4
        assert -2.0 < point[2] < -1.0  # on the head or shoulders (1.7 m tall), not the floor
    finally:
        v.close()
    floor = PybulletVehicle(load_airframe(), start_ned_m=(*world.start[:2], -0.5),
                            world=world)
    try:
        for _ in range(1000):
            floor.step(np.zeros(4), 0.001)
        assert floor.collisions == 0 and floor.collision_log == []
    finally:
        floor.close()
