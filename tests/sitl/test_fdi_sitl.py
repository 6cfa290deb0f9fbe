"""FDI on the real firmware in lockstep: a rotor loss found and landed on a zone; fault-free
flight, missing ESC telemetry and IMU dropouts raise no fault."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pytest

from companion.bench import faults_bench
from companion.fdi.status import FdiState
from sitl.lockstep import Lockstep, LockstepConfig

pytestmark = pytest.mark.sitl


def test_total_rotor_loss_in_hover_is_found_and_landed_on_the_zone():
    r = faults_bench.trial("hover", 0, "model")  # seed 0: rotor 4 lost, 1.1 m/s wind
    assert r["thrust_left"] == 0.0 and r["detected"] == 1
    assert r["correct"] == 1 and r["detection_s"] <= 0.1
    assert r["loss_est"] > 0.8
    assert r["motor_loss_mode"] == 1
    # the FC took the command: motor-loss mode within 0.2 s of the fault
    assert 0.0 < r["motor_loss_entered_s"] <= 0.2
    assert r["upright"] == 1 and r["touchdown_vz_m_s"] <= 1.0
    assert r["touchdown_offset_m"] <= 0.3


def test_fault_free_aggressive_flight_and_a_mass_change_raise_no_alarm():
    with tempfile.TemporaryDirectory() as tmp:
        for kind in ("aggressive", "mass_plus_20"):
            seg = faults_bench.false_alarm_segment(kind, 7, 40.0, Path(tmp))
            assert seg["tested_intervals"] > 1500, kind
            assert seg["alarms_model"] == 0, (kind, seg["reports"])


def _fly_with(cfg: LockstepConfig, seconds: float):
    sim = Lockstep(cfg)
    listen = faults_bench._Listener(faults_bench.RotorModel.from_airframe(sim.af), ("model",))
    sim.ticks_hook.append(listen)
    faults_bench._take_off(sim)
    return sim, listen


def test_without_esc_telemetry_the_detector_degrades_and_still_finds_a_loss():
    sim, listen = _fly_with(LockstepConfig(seed=5, esc_telemetry=False), 0)
    sim.stream_target(1.0, 1.0, -1.5, 10.0)
    assert listen.reports == []
    assert listen.model_fdi.status.state == FdiState.DEGRADED
    assert "ESC" in listen.model_fdi.status.degraded_reason
    sim.vehicle.rotors.faults.thrust_scale[1] = 0.0
    t_fault = sim.t_s
    sim.stream_target(1.0, 1.0, -1.5, 0.3)
    assert [r[2].motor for r in listen.reports] == [1]
    assert listen.reports[0][1] - t_fault <= 0.1


def test_imu_dropouts_raise_no_fault():
    sim, listen = _fly_with(LockstepConfig(seed=6), 0)
    for _ in range(5):
        sim.stream_target(0.5, 0.0, -1.5, 1.0)
        sim.imu_ok = False
        sim.stream_target(0.5, 0.0, -1.5, 0.1)
        sim.imu_ok = True
    sim.stream_target(0.0, 0.0, -1.5, 2.0)
    assert listen.reports == []
    assert listen.collator.intervals_skipped >= 5


def _run_component(sim: Lockstep, comp, seconds: float, hz: float = 50.0) -> list:
    """Step the companion component on the sim clock, its output into the FC's UART."""
    sent = []
    seen = len(sim.messages)
    for _ in range(int(seconds * hz)):
        sim.run(1.0 / hz)
        inbox = sim.messages[seen:]
        seen = len(sim.messages)
        for msg in comp.step(sim.t_s, inbox):
            sent.append(msg)
            sim.send(msg)
        if not sim.fw.debug().armed:
            break
    return sent


def test_fdi_component_reports_commands_and_lands_on_the_zone():
    from companion.fdi.component import FdiComponent
    from companion.fdi.emergency import LandingZone

    sim = Lockstep(LockstepConfig(seed=11, wind_m_s=2.0))
    faults_bench._take_off(sim)
    aborted = []
    comp = FdiComponent(faults_bench.RotorModel.from_airframe(sim.af),
                        zones=[LandingZone("pad", 2.0, -1.0), LandingZone("far", 9.0, 9.0)],
                        on_fault=aborted.append)
    _run_component(sim, comp, 2.0)
    assert comp.reports == []
    sim.vehicle.rotors.faults.thrust_scale[0] = 0.0
    sent = _run_component(sim, comp, 30.0)
    kinds = [m.get_type() for m in sent]
    texts = [m.text for m in sent if m.get_type() == "STATUSTEXT"]
    assert [r.motor for r in comp.reports] == [0] and len(aborted) == 1
    assert texts[0].startswith("FDI: rotor 0 fault")
    assert "zone pad" in texts[1] and "% loss" in texts[1]
    assert "VEG_FDI_STATUS" in kinds and "SET_POSITION_TARGET_LOCAL_NED" in kinds
    assert any(m.get_type() == "COMMAND_LONG" and m.command == sim.mav.VEG_CMD_DO_MOTOR_LOSS
               and m.param1 == 0 for m in sent)
    assert not sim.fw.debug().armed  # landed and disarmed (the FC leaves MOTOR_LOSS then)
    p = sim.vehicle.state.pos_m
    assert np.hypot(p[0] - 2.0, p[1] + 1.0) <= 0.3


@pytest.mark.parametrize("planner", [None, lambda start, goal: None],
                         ids=["to the zone", "no route: here"])
def test_a_partial_loss_is_flown_to_the_zone_on_four_rotors_and_landed_by_the_fc(planner):
    """A loss below motor_loss_from keeps four-rotor control: the route in offboard mode,
    then the FC's own LAND mode for the descent, whose touchdown detector disarms (in
    offboard nothing would: the demo hovered on the ground until its timeout). With no
    route the descent starts at once: LAND must still come after the offboard switch (sent
    before it, the switch undid it and the vehicle hovered in HOLD)."""
    from companion.fdi.component import FdiComponent
    from companion.fdi.emergency import LandingZone

    sim = Lockstep(LockstepConfig(seed=12, wind_m_s=1.0))
    faults_bench._take_off(sim)
    comp = FdiComponent(faults_bench.RotorModel.from_airframe(sim.af),
                        zones=[LandingZone("pad", 1.5, 1.0)],
                        planner=planner or faults_bench.straight_route)
    _run_component(sim, comp, 2.0)
    here = sim.vehicle.state.pos_m.copy()
    sim.vehicle.rotors.faults.thrust_scale[2] = 0.7
    sent = _run_component(sim, comp, 40.0)
    assert [r.motor for r in comp.reports] == [2]
    commands = [m.command for m in sent if m.get_type() == "COMMAND_LONG"]
    assert sim.mav.VEG_CMD_DO_MOTOR_LOSS not in commands  # four rotors kept
    assert sim.mav.MAV_CMD_DO_SET_MODE in commands and sim.mav.MAV_CMD_NAV_LAND in commands
    assert not sim.fw.debug().armed  # touched down and disarmed
    p = sim.vehicle.state.pos_m
    zone = (1.5, 1.0) if planner is None else here[:2]  # no route: where it was
    assert np.hypot(p[0] - zone[0], p[1] - zone[1]) <= 0.3 and p[2] > -0.05


def _flight_with_faults(sim: Lockstep, comp, faults: list[tuple], seconds: float) -> dict:
    """Step ``comp`` at 50 Hz; inject each (predicate, rotor, thrust left) when its predicate
    on the sim first holds; stop at disarm. Returns touchdown speed and tilt."""
    seen, pending, out = len(sim.messages), list(faults), {"vz": np.nan, "sent": []}
    for _ in range(int(seconds * 50)):
        sim.run(0.02)
        st = sim.vehicle.state
        if pending and pending[0][0](sim):
            _, rotor, left = pending.pop(0)
            sim.vehicle.rotors.faults.thrust_scale[rotor] = left
            out.setdefault("t_faults", []).append(sim.t_s)
        if st.pos_m[2] < -0.05:
            out["vz"] = float(st.vel_m_s[2])
        inbox = sim.messages[seen:]
        seen = len(sim.messages)
        for msg in comp.step(sim.t_s, inbox):
            out["sent"].append(msg)
            sim.send(msg)
        if out.get("t_faults") and not sim.fw.debug().armed:
            break
    sim.run(1.0)
    out["tilt_deg"] = faults_bench._tilt_deg(sim.vehicle.state.q)
    out["armed"] = sim.fw.debug().armed
    return out


def _component(sim: Lockstep):
    from companion.fdi.component import FdiComponent
    from companion.fdi.emergency import LandingZone

    return FdiComponent(faults_bench.RotorModel.from_airframe(sim.af),
                        zones=[LandingZone("pad", 1.0, 0.5)])


def _climbing_through(alt_m: float):
    return lambda sim: -sim.vehicle.state.pos_m[2] > alt_m and sim.vehicle.state.vel_m_s[2] < 0


def _descending_through(alt_m: float):
    return lambda sim: -sim.vehicle.state.pos_m[2] < alt_m and sim.vehicle.state.vel_m_s[2] > 0


def _taking_off(sim: Lockstep):
    assert sim.wait_healthy(5.0)
    sim.arm()
    sim.command(sim.mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, 1.5)
    return _climbing_through(0.7)


def _landing(sim: Lockstep):
    faults_bench._take_off(sim)
    sim.stream_target(0.0, 0.0, -1.5, 2.0)
    sim.command(sim.mav.MAV_CMD_NAV_LAND)
    return _descending_through(0.8)


@pytest.mark.parametrize(("phase", "seed", "rotor"), [(_taking_off, 21, 2), (_landing, 22, 1)],
                         ids=["take-off", "landing"])
def test_a_rotor_lost_in_take_off_or_landing_is_found_and_landed_upright(phase, seed, rotor):
    sim = Lockstep(LockstepConfig(seed=seed, wind_m_s=1.0))
    when = phase(sim)
    comp = _component(sim)
    out = _flight_with_faults(sim, comp, [(when, rotor, 0.0)], 30.0)
    assert [r.motor for r in comp.reports] == [rotor]
    assert comp.report_times_s[0] - out["t_faults"][0] <= 0.1
    assert not out["armed"] and out["tilt_deg"] < 30 and out["vz"] <= 1.0


def test_a_second_fault_is_reported_even_when_not_survivable():
    sim = Lockstep(LockstepConfig(seed=23, wind_m_s=1.0))
    faults_bench._take_off(sim)
    sim.stream_target(0.0, 0.0, -2.5, 3.0)  # high, so that the second loss is seen falling
    comp = _component(sim)
    t0 = sim.t_s
    out = _flight_with_faults(sim, comp, [(lambda s: s.t_s > t0 + 0.5, 0, 0.0),
                                          (lambda s: s.t_s > t0 + 2.5, 3, 0.5)], 20.0)
    assert [r.motor for r in comp.reports] == [0, 3]
    texts = [m.text for m in out["sent"] if m.get_type() == "STATUSTEXT"]
    assert any(t.startswith("second fault: FDI: rotor 3") for t in texts), texts
    losses = [m for m in out["sent"] if m.get_type() == "COMMAND_LONG"
              and m.command == sim.mav.VEG_CMD_DO_MOTOR_LOSS]
    assert losses and all(m.param1 == 0 for m in losses)  # the FC keeps rotor 0 given up
