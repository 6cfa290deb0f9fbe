"""Flights of the real firmware on the reference rigid-body model, written as flight steps
with simulated-time timeouts: take off, hold, step, land; every failsafe."""

from __future__ import annotations

import math

import numpy as np
import pytest

from sitl.firmware import FS_COMPANION_LOST, FS_VISION_LOST, lqr_gains
from sitl.lockstep import Lockstep, LockstepConfig
from sitl.rigid_body import quat_to_euler
from tests.firmware.conftest import flying

pytestmark = pytest.mark.sitl


def _truth(sim):
    return sim.vehicle.state


def test_takeoff_hold_within_5cm_for_10s_and_land(sim):
    flying(sim, 1.0)
    hold = _truth(sim).pos_m.copy()
    assert hold[2] == pytest.approx(-1.0, abs=0.1)
    worst = 0.0
    for _ in range(100):
        sim.run(0.1)
        worst = max(worst, float(np.linalg.norm(_truth(sim).pos_m - hold)))
    assert worst < 0.05
    assert sim.command(sim.mav.MAV_CMD_NAV_LAND) == 0
    assert sim.run_until(lambda: not sim.fw.debug().armed, 10.0)
    assert _truth(sim).pos_m[2] == pytest.approx(0.0, abs=0.01)
    assert sim.vehicle.hard_contacts == 0  # touched down at < 0.5 m/s


def test_position_step_converges(sim):
    flying(sim, 1.0)
    assert sim.set_mode("OFFBOARD") == sim.mav.MAV_RESULT_DENIED  # no setpoint stream yet
    sim.goto(0, 0, -1.0)
    assert sim.set_mode("OFFBOARD") == 0
    north = []
    for _ in range(5 * 20):
        sim.goto(1.0, 0.0, -1.0)
        sim.run(0.05)
        north.append(_truth(sim).pos_m[0])
    north = np.array(north)
    assert north[-1] == pytest.approx(1.0, abs=0.05)
    assert north.max() < 1.15  # overshoot below 15 %
    assert np.argmax(north > 0.9) * 0.05 < 3.0  # 90 % within 3 s
    assert abs(_truth(sim).pos_m[2] + 1.0) < 0.1


def test_touchdown_is_detected_when_the_vision_estimate_drifts_up_after_it(sim):
    """Ground contact from the accelerometer (the floor carries the vehicle while the thrust
    asked for is below hover), not only from the estimate's vertical speed: here vision
    reports the vehicle climbing at 0.3 m/s once it is on the floor, as a drifting VIO did."""
    flying(sim, 1.0)
    assert sim.command(sim.mav.MAV_CMD_NAV_LAND) == 0
    assert sim.run_until(lambda: _truth(sim).pos_m[2] > -0.02, 10.0)  # on the floor
    t_touch = sim.t_s
    while sim.fw.debug().armed and sim.t_s - t_touch < 3.0:
        sim.vision_offset_m[2] -= 0.3 * 0.01  # up, 0.3 m/s
        sim.run(0.01)
    assert not sim.fw.debug().armed, "still armed 3 s after touchdown"
    assert sim.t_s - t_touch < 2.0
    assert _truth(sim).pos_m[2] == pytest.approx(0.0, abs=0.02)  # it stayed down


@pytest.mark.parametrize("how", ["land", "motor_loss"])
def test_no_touchdown_is_detected_in_the_air_with_a_mass_parameter_40_percent_high(how):
    """The accelerometer's ground-contact test must not fire in a descent whose thrust model
    is off: the FC told the vehicle is 40 % heavier than it is, so a steady descent asks for
    0.71 of the hover it believes in while the accelerometer reads ~1 g in the air (a
    ground-contact test at 0.75 of hover, like the velocity test's, disarmed it there)."""
    probe = Lockstep(LockstepConfig(seed=3))
    mass = probe.fw.param("MASS_KG")
    sim = Lockstep(LockstepConfig(seed=3, params={"MASS_KG": 1.4 * mass}))
    assert sim.wait_healthy(5.0)
    flying(sim, 1.5)
    if how == "land":
        assert sim.command(sim.mav.MAV_CMD_NAV_LAND) == 0
    else:
        sim.vehicle.rotors.faults.thrust_scale[0] = 0.0
        assert sim.command(sim.mav.VEG_CMD_DO_MOTOR_LOSS, 0, 0) == 0
    lowest_armed_alt = np.inf
    while sim.fw.debug().armed and sim.t_s < 40.0:
        sim.run(0.02)
        if sim.fw.debug().armed:
            continue
        lowest_armed_alt = -_truth(sim).pos_m[2]  # where it disarmed
    assert not sim.fw.debug().armed
    assert lowest_armed_alt < 0.05, f"disarmed {lowest_armed_alt:.2f} m above the floor"


def test_target_stream_loss_falls_back_to_hold(sim):
    flying(sim, 1.0)
    sim.stream_target(0.5, 0, -1.0, 0.2)
    assert sim.set_mode("OFFBOARD") == 0
    sim.stream_target(0.5, 0, -1.0, 2.0)
    sim.run(1.0)  # executor stops sending
    assert sim.mode() == "HOLD"


def test_five_degree_roll_step_on_the_linear_model_settles():
    """The LQR row compiled into the firmware, on J theta'' = tau with the motor lag."""
    from companion.airframe import load_airframe

    af = load_airframe()
    k = lqr_gains(0, 0)
    j, tau_m, dt = af.inertia_kg_m2.xx, af.motor_time_constant_s, 1 / 250
    theta = omega = tau = tau_est = 0.0
    step = math.radians(5)
    a = math.exp(-dt / tau_m)
    hist = []
    for _ in range(250):
        u = k[0] * (step - theta) - k[1] * omega - k[2] * tau_est
        for _ in range(10):  # plant integrated finer than the controller runs
            tau += (u - tau) * (dt / 10) / tau_m
            omega += tau / j * (dt / 10)
            theta += omega * (dt / 10)
        tau_est = a * tau_est + (1 - a) * u
        hist.append(theta)
    hist = np.array(hist) / step
    assert abs(hist[-1] - 1) < 0.02
    assert hist.max() < 1.05
    settled = np.where(np.abs(hist - 1) > 0.02)[0]
    assert settled[-1] * dt < 0.3


def test_five_degree_roll_step_in_flight(sim):
    """STABILIZED: a stick step from level to 5 deg of roll, nonlinear model with noise."""
    flying(sim, 1.5)
    assert sim.set_mode("STABILIZED") == 0
    tilt_max = sim.fw.param("TILT_MAX_DEG")

    def sticks(roll_deg: float, seconds: float) -> list[float]:
        out = []
        for _ in range(int(seconds / 0.01)):  # one stick message per firmware step
            y = int(roll_deg / tilt_max * 1000)
            sim.send(sim.mav.MAVLink_manual_control_message(1, 0, y, 500, 0, 0))
            sim.run(0.01)
            out.append(sim.truth_euler_deg()[0])
        return out

    level = np.mean(sticks(0.0, 1.0)[-10:])  # the estimator's small tilt bias stays in here
    rolls = np.array(sticks(5.0, 0.4)) - level
    assert rolls[-1] == pytest.approx(5.0, abs=0.5)
    assert rolls.max() < 5.5
    assert np.argmax(rolls > 4.5) * 0.01 < 0.2


def test_companion_lost_holds_then_lands(sim):
    sim.fw.set_param("FS_HOLD_S", 2.0)
    flying(sim, 1.0)
    sim.heartbeat_enabled = False
    assert sim.run_until(lambda: sim.fw.debug().failsafe & FS_COMPANION_LOST, 2.5)
    assert sim.mode() == "HOLD"
    sim.run(1.5)
    assert sim.mode() == "HOLD"
    assert sim.run_until(lambda: sim.mode() == "LAND", 1.5)
    assert sim.run_until(lambda: not sim.fw.debug().armed, 10.0)
    assert _truth(sim).pos_m[2] == pytest.approx(0.0, abs=0.01)


def test_vision_lost_lands_on_baro(sim):
    flying(sim, 1.0)
    sim.vision_enabled = False
    assert sim.run_until(lambda: sim.fw.debug().failsafe & FS_VISION_LOST, 1.0)
    assert sim.mode() == "LAND"
    assert sim.run_until(lambda: not sim.fw.debug().armed, 12.0)
    assert np.linalg.norm(_truth(sim).pos_m[:2]) < 1.0  # drifts, but not far, on IMU alone


def test_low_battery_lands(sim):
    flying(sim, 1.0)
    sim.battery.voltage_offset_v = -2.5
    assert sim.run_until(lambda: sim.mode() == "LAND", 1.0)
    assert any("battery low" in m.text for m in sim.messages if m.get_type() == "STATUSTEXT")
    assert sim.run_until(lambda: not sim.fw.debug().armed, 10.0)


def test_fdi_emergency_enters_motor_loss_mode(sim):
    flying(sim, 1.5)
    lost = 0
    sim.vehicle.rotors.faults.thrust_scale[lost] = 0.0
    assert sim.command(sim.mav.VEG_CMD_DO_MOTOR_LOSS, lost, 0) == 0
    assert sim.mode() == "MOTOR_LOSS"
    sim.run(0.5)
    d = sim.fw.debug()
    assert d.motor_u[lost] == 0.0  # the lost motor is clipped to 0
    assert d.torque_cmd[2] == 0.0  # yaw is left free
    assert sim.set_mode("HOLD") == sim.mav.MAV_RESULT_DENIED  # latched while armed
    # controlled descent to the ground, not a fall
    assert sim.run_until(lambda: _truth(sim).pos_m[2] > -0.05, 8.0)
    vz = _truth(sim).vel_m_s[2]
    tilt = np.degrees(np.arccos(np.clip(1 - 2 * (sim.vehicle.state.q[1] ** 2 +
                                                  sim.vehicle.state.q[2] ** 2), -1, 1)))
    assert vz < 1.0, f"touchdown at {vz:.2f} m/s"
    assert tilt < 15.0, f"touchdown tilted {tilt:.0f} deg"


def test_motor_loss_spin_keeps_the_heading_with_late_vision():
    """Vision attitude is carried to now with the gyro before it corrects the estimate: in a
    motor-loss spin (~15-20 rad/s) VIO's estimates, 50 ms old at 5 Hz, otherwise pull the
    heading behind the truth by rate x age (0.87 rad in the VIO fault demo) and the position
    loop steers the three-rotor descent in turned axes."""
    sim = Lockstep(LockstepConfig(seed=3, mocap_hz=5.0, mocap_latency_s=0.05))
    assert sim.wait_healthy(5.0)
    flying(sim, 2.0)
    hold = _truth(sim).pos_m.copy()
    sim.vehicle.rotors.faults.thrust_scale[0] = 0.0
    assert sim.command(sim.mav.VEG_CMD_DO_MOTOR_LOSS, 0, 0) == 0
    worst_heading, worst_rate, worst_xy = 0.0, 0.0, 0.0
    while _truth(sim).pos_m[2] < -0.15 and sim.t_s < 60.0:
        sim.run(0.02)
        d, s = sim.fw.debug(), _truth(sim)
        est_yaw = quat_to_euler(np.array(d.q))[2]
        err = (est_yaw - quat_to_euler(s.q)[2] + math.pi) % (2 * math.pi) - math.pi
        worst_heading = max(worst_heading, abs(err))
        worst_rate = max(worst_rate, abs(s.rate_rad_s[2]))
        worst_xy = max(worst_xy, float(np.linalg.norm(s.pos_m[:2] - hold[:2])))
    assert worst_rate > 10.0  # it did spin
    assert worst_heading < 0.2, f"heading {worst_heading:.2f} rad off at {worst_rate:.0f} rad/s"
    assert worst_xy < 0.4, f"descent strayed {worst_xy:.2f} m"


def test_each_controller_flies(sim):
    for ctrl in (1, 2, 0):
        s = Lockstep(LockstepConfig(seed=4, params={"ATT_CTRL": ctrl}))
        assert s.wait_healthy(5)
        flying(s, 1.0)
        assert abs(_truth(s).pos_m[2] + 1.0) < 0.15, f"ATT_CTRL={ctrl}"
