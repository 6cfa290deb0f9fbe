"""FDI pieces without the simulator: model, collation, the CUSUM test, zone choice."""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from companion.airframe import load_airframe
from companion.errors import VegError
from companion.fdi.baseline import ThresholdFdi
from companion.fdi.detector import ModelFdi
from companion.fdi.emergency import (
    EMERGENCY_CLEARANCE_M,
    HERE,
    OBJECT_CLEARANCE_M,
    EmergencyConfig,
    EmergencyLanding,
    LandingZone,
    choose_zone,
    clear_touchdown,
    navigator_planner,
    navigator_spot_check,
    thrust_to_weight,
)
from companion.fdi.model import RPM_TO_RAD_S, RotorModel
from companion.fdi.samples import FcSampleCollator, Interval, MotorSample
from companion.fdi.status import FdiState

MODEL = RotorModel.from_airframe(load_airframe("veg_quad"))


def test_each_rotor_has_its_own_signature():
    g = MODEL.signature(np.full(4, MODEL.hover_thrust_n), 0.02)
    signs = {tuple(np.sign(g[:2, i]).astype(int)) for i in range(4)}
    assert len(signs) == 4  # roll/pitch signs alone tell the rotors apart
    assert np.all(g[3] > 0)  # less thrust: the specific force along z is less negative


def test_thrust_to_weight_after_a_loss():
    twr_total = thrust_to_weight(MODEL, 2, 1.0)
    assert 1.0 < twr_total < thrust_to_weight(MODEL, 2, 0.5) < thrust_to_weight(MODEL, 2, 0.0)
    with pytest.raises(VegError, match="motor 7"):
        thrust_to_weight(MODEL, 7, 1.0)


def _hover_interval(k: int, rng, lost: int = -1, loss: float = 0.0) -> Interval:
    """A 20 ms hover interval made from the model itself, with sensor noise."""
    w = np.full(4, math.sqrt(MODEL.hover_thrust_n / MODEL.kf))
    thrust = MODEL.thrusts_n(w)
    if lost >= 0:
        thrust[lost] *= 1 - loss
    d = MODEL.predict(thrust, np.zeros(3), 0.02)
    g0 = rng.normal(0, 1.2e-3, 3)
    g1 = g0 + d[:3] + rng.normal(0, 1.2e-3, 3)
    u = w / MODEL.w_max_rad_s
    s0 = MotorSample(k * 20_000, u, 1000 + 1000 * u, w)
    s1 = MotorSample((k + 1) * 20_000, u, 1000 + 1000 * u, w)
    return Interval(s0.t_us, s1.t_us, s0, s1, g0, g1, d[3] / 0.02 + rng.normal(0, 0.03), 3,
                    1.5, True)


def test_healthy_hover_raises_nothing_and_a_loss_is_found_and_sized():
    rng = np.random.default_rng(0)
    det = ModelFdi(MODEL)
    for k in range(500):
        assert det.update(_hover_interval(k, rng)) == []
    assert det.status.state == FdiState.NOMINAL
    reports = []
    for k in range(500, 510):
        reports += det.update(_hover_interval(k, rng, lost=2, loss=0.5))
    assert [r.motor for r in reports] == [2]
    assert reports[0].channel == "dynamics"
    assert reports[0].t_us <= 502 * 20_000  # within two intervals
    assert det.loss[2] == pytest.approx(0.5, abs=0.1)  # refined estimate
    assert det.status.state == FdiState.CONFIRMED


def test_no_test_on_the_ground():
    rng = np.random.default_rng(1)
    det = ModelFdi(MODEL)
    for k in range(50):
        iv = _hover_interval(k, rng, lost=1, loss=1.0)
        grounded = Interval(iv.t0_us, iv.t1_us, iv.start, iv.end, iv.gyro0_rad_s,
                            iv.gyro1_rad_s, iv.accel_z_mean_m_s2, 3, 0.05, True)
        assert det.update(grounded) == []
    assert det.samples_tested == 0


def test_ground_contact_read_from_the_residual_stops_the_test_whatever_the_altitude():
    """A VIO-fed altitude can say 0.3 m while the vehicle hops on the floor: the floor's push
    (more lift than the rotors give) and its torque must not sum into a fault report."""
    rng = np.random.default_rng(2)
    det = ModelFdi(MODEL)
    for k in range(100):
        assert det.update(_hover_interval(k, rng)) == []
    for k in range(100, 110):  # touching: 2 g read, a rotor-2-like torque from the floor
        iv = _hover_interval(k, rng, lost=2, loss=1.0)
        pushed = Interval(iv.t0_us, iv.t1_us, iv.start, iv.end, iv.gyro0_rad_s,
                          iv.gyro1_rad_s, -2.0 * 9.81, 3, 0.35, True)
        assert det.update(pushed) == []
    assert det.contacts == 10
    assert det.status.state == FdiState.NOMINAL
    assert np.all(det.s_dyn == 0.0)
    # in the air again: held off for contact_hold_s, then a real loss is found
    reports = []
    for k in range(110, 160):
        reports += det.update(_hover_interval(k, rng, lost=1, loss=0.6))
    assert [r.motor for r in reports] == [1]
    hold_end_us = 110 * 20_000 + int(det.cfg.contact_hold_s * 1e6)
    assert hold_end_us <= reports[0].t_us <= hold_end_us + 3 * 20_000


def _msg(kind: str, **fields):
    return SimpleNamespace(get_type=lambda: kind, get_srcComponent=lambda: 1, **fields)


def _imu(t_us: int, zacc: float = -9.81):
    return _msg("HIGHRES_IMU", time_usec=t_us, xgyro=0.0, ygyro=0.0, zgyro=0.0, zacc=zacc)


def _servo(t_us: int, pwm: float = 1620):
    return _msg("SERVO_OUTPUT_RAW", time_usec=t_us & 0xFFFFFFFF,
                **{f"servo{i + 1}_raw": pwm for i in range(8)})


def _esc(t_us: int, rpm: float):
    return _msg("ESC_STATUS", time_usec=t_us, index=0, rpm=[int(rpm)] * 4)


def test_collator_forms_intervals_and_skips_imu_gaps():
    col = FcSampleCollator()
    col.feed(_msg("LOCAL_POSITION_NED", z=-1.5))
    out = []
    t = 5_000_000_000  # past the uint32 wrap of SERVO_OUTPUT_RAW.time_usec
    for k in range(11):
        tk = t + k * 10_000
        if k not in (1, 5, 6):  # one reading lost at 1, a 20 ms IMU dropout at 5-6
            out += col.feed(_imu(tk))
        if k % 2 == 0:
            out += col.feed(_servo(tk))
            out += col.feed(_esc(tk, 6000))
    # 0->2 (one reading lost inside: kept), 2->4; not 4->6 and 6->8 (no IMU at 6); 8->10
    assert [(iv.t0_us - t) // 10_000 for iv in out] == [0, 2, 8]
    assert col.intervals_skipped == 2
    iv = out[0]
    assert iv.t1_us - iv.t0_us == 20_000 and iv.n_imu == 2
    assert iv.end.w_rad_s == pytest.approx(np.full(4, 6000 * RPM_TO_RAD_S))
    assert iv.altitude_m == 1.5


def test_missing_esc_telemetry_degrades_and_says_so():
    col = FcSampleCollator()
    col.feed(_msg("LOCAL_POSITION_NED", z=-1.5))
    col.feed(_msg("HEARTBEAT", base_mode=128))
    det = ModelFdi(MODEL)
    for k in range(20):
        tk = k * 10_000
        for iv in col.feed(_imu(tk)):
            det.update(iv)
        if k % 2 == 0:
            col.feed(_servo(tk))
    assert det.status.state == FdiState.DEGRADED
    assert "ESC" in det.status.degraded_reason


def test_threshold_baseline_flags_a_dead_esc_after_its_debounce():
    base = ThresholdFdi(MODEL)
    base.feed(_msg("LOCAL_POSITION_NED", z=-1.5))
    base.feed(_msg("HEARTBEAT", base_mode=128))
    base.feed(_msg("ATTITUDE", roll=0.0, pitch=0.0))
    reports = []
    for k in range(10):
        t = k * 100_000
        base.feed(_servo(t, 1600))
        base.feed(_msg("ESC_STATUS", time_usec=t, index=0, rpm=[5700, 5700, 0, 5700]))
        reports += base.feed(_imu(t))
    assert [r.motor for r in reports] == [2]
    assert reports[0].t_us == 200_000  # the third 10 Hz check


def test_zone_choice_nearest_vs_reachable():
    zones = [LandingZone("wall side", 2.0, 0.0), LandingZone("open", -4.0, 0.0)]

    def planner(start, goal):  # a wall between the vehicle and the first zone
        if goal[0] > 0:
            return np.array([start, [0.0, 5.0], [2.0, 5.0], goal])
        return np.array([start, goal])

    pos = np.array([0.0, 0.0, -1.5])
    near = choose_zone(zones, pos, 1.3, EmergencyConfig(policy="nearest"), planner)
    best = choose_zone(zones, pos, 1.3, EmergencyConfig(), planner)
    assert near.zone.name == "wall side"
    assert best.zone.name == "open" and best.route_m == pytest.approx(4.0)
    with pytest.raises(VegError, match="unknown policy 'closest'"):
        choose_zone(zones, pos, 1.3, EmergencyConfig(policy="closest"))
    with pytest.raises(VegError, match="no landing zones"):
        choose_zone([], pos, 1.3, EmergencyConfig())


def test_emergency_profile_cruises_then_descends_on_the_zone():
    zone = LandingZone("A", 3.0, 4.0)
    start = np.array([0.0, 0.0, -1.5])
    choice = choose_zone([zone], start, 1.3, EmergencyConfig())
    em = EmergencyLanding(choice, start, 10.0, 1.3)
    p, v = em.target(10.0)
    assert np.allclose(p, start) and np.allclose(v, 0)
    mid, vmid = em.target(10.0 + em.t_cruise_end / 2)
    assert mid[2] == -1.5 and np.linalg.norm(vmid[:2]) == pytest.approx(0.5)
    end, vend = em.target(10.0 + em.t_cruise_end + 1.0)
    assert np.allclose(end[:2], [3.0, 4.0]) and end[2] == pytest.approx(-1.0)
    assert vend[2] == pytest.approx(0.5)


def test_no_reachable_zone_means_landing_where_the_vehicle_is():
    pos = np.array([1.0, 2.0, -1.2])
    choice = choose_zone([LandingZone("behind walls", 5.0, 5.0)], pos, 1.3, EmergencyConfig(),
                         lambda start, goal: None)
    assert choice.zone.name == HERE and not choice.feasible
    assert (choice.zone.north_m, choice.zone.east_m) == (1.0, 2.0)
    landing = EmergencyLanding(choice, pos, 10.0, 1.3)
    assert landing.t_cruise_end == 0.0  # no cruise: straight down at the descent speed
    p, v = landing.target(12.0)
    assert p[:2].tolist() == [1.0, 2.0] and p[2] == pytest.approx(-0.2) and v[2] == 0.5


def test_a_fault_over_the_zone_descends_there():
    """A planner's route of one point (the vehicle already over the zone, seen in a VIO
    demo's landing) is a descent in place, not an index error."""
    pos = np.array([8.25, 8.25, -0.6])
    choice = choose_zone([LandingZone("goal", 8.25, 8.25)], pos, 1.3, EmergencyConfig(),
                         lambda start, goal: np.array([goal]))
    landing = EmergencyLanding(choice, pos, 10.0, 1.3)
    p, v = landing.target(11.0)
    assert p[:2].tolist() == [8.25, 8.25] and v[:2].tolist() == [0.0, 0.0]
    assert landing.target(20.0)[0][2] > pos[2]  # going down


def test_emergency_routes_keep_clear_of_walls_and_out_of_unseen_space():
    from companion.mapping.grid import GridSpec, OccupancyGrid
    from companion.mapping.navigator import Navigator

    grid = OccupancyGrid(GridSpec(origin_ne=(0.0, 0.0), size_m=(6.0, 6.0)))
    grid.logodds[:, :45] = -1.0  # seen free up to 4.5 m east, never seen beyond
    grid.logodds[29:31, 0:20] = 3.0  # a wall from the west edge to 2 m east at n = 3 m
    nav = Navigator(grid, require_seen=False)
    start, goal = np.array([1.0, 1.0]), np.array([5.0, 1.0])
    plan = navigator_planner(nav)
    # normal: the shortest route at the navigator's radius (no preferred clearance)
    wide, normal = plan(start, goal), nav.route(start, goal, prefer_m=nav.radius_m)
    assert wide is not None and normal is not None
    assert nav.blocked().sum() == grid.blocked(nav.radius_m).sum()  # its cache is restored

    def clearance(route):  # least distance from the route's vertices to the wall's end
        return min(math.hypot(n - 3.0, e - 2.0) for n, e in route)

    assert clearance(wide) >= EMERGENCY_CLEARANCE_M - 0.1 > clearance(normal)
    # a zone in space nobody has seen is no emergency target, even on an open map
    assert nav.route(start, np.array([1.0, 5.5])) is not None
    assert plan(start, np.array([1.0, 5.5])) is None


def test_a_touchdown_in_place_moves_off_the_objects_seen_and_only_where_it_may():
    here = np.array([2.0, 2.0])
    assert clear_touchdown(here, np.zeros((0, 2)), 1.0).tolist() == here.tolist()  # stays
    assert clear_touchdown(here, [[5.0, 5.0]], 1.0).tolist() == here.tolist()  # far: stays
    bag = np.array([[2.1, 2.0]])  # just north of the touchdown
    spot = clear_touchdown(here, bag, 2.0)
    assert np.linalg.norm(spot - bag[0]) >= OBJECT_CLEARANCE_M - 1e-9
    assert np.linalg.norm(spot - here) < OBJECT_CLEARANCE_M  # the nearest clear ring
    assert spot[0] < here[0]  # away from the bag, not round it
    # a check that refuses the south (a wall there): the spot moves to where it may
    east_only = clear_touchdown(here, bag, 2.0, spot_ok=lambda start, p: p[1] > 2.5)
    assert east_only[1] > 2.5 and np.linalg.norm(east_only - bag[0]) >= OBJECT_CLEARANCE_M
    assert clear_touchdown(here, bag, 0.5) is None  # nothing clear within reach
    assert clear_touchdown(here, bag, 2.0, spot_ok=lambda start, p: False) is None


def test_the_spot_check_wants_seen_free_ground_clear_of_walls_on_a_free_line():
    from companion.mapping.grid import GridSpec, OccupancyGrid
    from companion.mapping.navigator import Navigator

    grid = OccupancyGrid(GridSpec(origin_ne=(0.0, 0.0), size_m=(6.0, 6.0)))
    grid.logodds[:, :45] = -1.0  # seen free up to 4.5 m east, never seen beyond
    grid.logodds[29:31, 0:30] = 3.0  # a wall at n = 3 m from the west edge to 3 m east
    ok = navigator_spot_check(Navigator(grid, require_seen=False))
    here = np.array([2.0, 1.0])
    assert ok(here, np.array([1.5, 1.5]))
    assert not ok(here, np.array([2.7, 1.0]))  # 0.3 m from the wall
    assert not ok(here, np.array([2.0, 4.3]))  # 0.2 m from space nobody has seen
    assert not ok(here, np.array([4.0, 1.0]))  # free and clear, but behind the wall
    assert not ok(here, np.array([9.0, 1.0]))  # off the map


def _detection(mav, n, e, track):
    msg = mav.MAVLink_veg_detection_message(0, 1, 2, track, 0.9, 0, 0, 0.1, 0.1, n, e, 0.0)
    msg.pack(mav.MAVLink(None, 1, 100))  # as the vision component sends it
    return msg


def test_the_fdi_lands_in_place_off_the_objects_the_camera_placed():
    from companion.fdi.component import FdiComponent
    from companion.fdi.emergency import ZoneChoice

    fdi = FdiComponent(MODEL, object_memory_s=60.0)
    mav = fdi._mav
    fdi.step(1.0, [_detection(mav, 3.1, 2.0, 7), _detection(mav, 3.2, 2.0, 7),  # one track
                   _detection(mav, math.nan, 0.0, 8),  # no ground position: ignored
                   _detection(mav, 9.0, 9.0, 0)])  # untracked: kept by place
    assert sorted(map(tuple, fdi.objects_ne(1.0).tolist())) == [(3.2, 2.0), (9.0, 9.0)]
    assert fdi.objects_ne(70.0).shape == (0, 2)  # forgotten after object_memory_s
    many = FdiComponent(MODEL, object_memory_s=10.0)
    for k in range(1, 400):  # a long flight: one new track a second
        many.note_detection(float(k), _detection(mav, 0.0, float(k), k))
    assert len(many.objects) <= 256 and len(many.objects_ne(399.0)) == 11
    here = np.array([3.0, 2.0, -1.2])
    in_place = ZoneChoice(LandingZone(HERE, 3.0, 2.0), np.array([here[:2]] * 2), 0.0, 0.0,
                          False, [])
    moved = fdi._clear_of_objects(2.0, in_place, here, 1.3)  # can hold: a sidestep
    assert moved.zone.name == HERE and moved.route_m > 0.0
    spot = np.array([moved.zone.north_m, moved.zone.east_m])
    assert np.linalg.norm(spot - [3.2, 2.0]) >= OBJECT_CLEARANCE_M - 1e-9
    assert moved.route[0].tolist() == [3.0, 2.0] and moved.route[-1].tolist() == spot.tolist()
    # sinking (thrust/weight under the hold margin) from 0.2 m: no reach, stays in place
    low = np.array([3.0, 2.0, -0.2])
    assert fdi._clear_of_objects(2.0, in_place, low, 1.0) is in_place
    zone = ZoneChoice(LandingZone("pad", 0.0, 0.0), np.array([here[:2], [0.0, 0.0]]), 3.6,
                      3.6, True, [])
    assert fdi._clear_of_objects(2.0, zone, here, 1.3) is zone  # a zone: its own business
