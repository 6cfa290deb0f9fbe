"""The firmware's MAVLink side, through its real UART byte stream (host build)."""

from __future__ import annotations

import math
import os

import numpy as np
import pytest

from sitl.firmware import Firmware
from sitl.lockstep import Lockstep, LockstepConfig


def _msgs(sim: Lockstep, start: int, kind: str):
    return [m for m in sim.messages[start:] if m.get_type() == kind]


def test_streams_of_design_section_4(sim):
    start = len(sim.messages)
    sim.run(2.0)
    counts = {}
    for m in sim.messages[start:]:
        counts[m.get_type()] = counts.get(m.get_type(), 0) + 1
    for kind in ("HEARTBEAT", "SYS_STATUS", "ATTITUDE", "ATTITUDE_QUATERNION",
                 "LOCAL_POSITION_NED", "HIGHRES_IMU", "SERVO_OUTPUT_RAW", "ESC_STATUS",
                 "EXTENDED_SYS_STATE", "BATTERY_STATUS"):
        assert counts.get(kind, 0) > 0, kind
    assert counts["HIGHRES_IMU"] >= 2 * 95  # >= 100 Hz for VIO
    assert counts["ESC_STATUS"] >= 2 * 45 and counts["ATTITUDE"] >= 2 * 45
    hb = _msgs(sim, start, "HEARTBEAT")[-1]
    assert hb.autopilot == sim.mav.MAV_AUTOPILOT_PX4 and hb.type == sim.mav.MAV_TYPE_QUADROTOR


def test_highres_imu_is_the_interval_mean_in_frd(sim):
    start = len(sim.messages)
    sim.run(0.5)
    imu = _msgs(sim, start, "HIGHRES_IMU")
    z = np.mean([m.zacc for m in imu])
    assert z == pytest.approx(-9.81, abs=0.3)  # level at rest: -g on FRD z
    stamps = np.diff([m.time_usec for m in imu])
    assert np.all(stamps > 0) and np.median(stamps) == pytest.approx(10_000, abs=2_000)


def test_param_list_read_set_and_refusals(sim, tmp_path):
    mav = sim.mav
    start = len(sim.messages)
    sim.send(mav.MAVLink_param_request_list_message(1, 1))
    sim.run(1.0)
    values = _msgs(sim, start, "PARAM_VALUE")
    n = values[0].param_count
    assert sorted(v.param_index for v in values) == list(range(n))
    names = [v.param_id for v in values]
    assert len(set(names)) == n and all(0 < len(x) <= 16 for x in names)

    def set_param(name, value):
        i = len(sim.messages)
        sim.send(mav.MAVLink_param_set_message(1, 1, name.encode(), value, 9))
        sim.run(0.05)
        (reply,) = [m for m in _msgs(sim, i, "PARAM_VALUE") if m.param_id == name]
        texts = [m.text for m in _msgs(sim, i, "STATUSTEXT")]
        return reply.param_value, texts

    assert set_param("POS_KP", 2.5) == (2.5, [])
    assert sim.fw.param("POS_KP") == 2.5
    value, texts = set_param("POS_KP", 1000.0)  # max is 20: refused, old value returned
    assert value == 2.5 and any("out of range" in t for t in texts)
    assert set_param("POS_KP", float("nan"))[0] == 2.5
    assert set_param("ATT_CTRL", 1.5)[0] == 0.0  # INT parameter: whole numbers only
    assert set_param("ATT_CTRL", 1.0)[0] == 1.0
    i = len(sim.messages)
    sim.send(mav.MAVLink_param_request_read_message(1, 1, b"ATT_CTRL", -1))
    sim.run(0.05)
    (rd,) = _msgs(sim, i, "PARAM_VALUE")
    assert rd.param_id == "ATT_CTRL" and rd.param_value == 1.0
    assert rd.param_type == mav.MAV_PARAM_TYPE_INT32


def test_params_persist_in_the_host_eeprom_file(tmp_path):
    path = tmp_path / "eeprom.bin"
    sim = Lockstep(LockstepConfig(seed=1, param_path=str(path)))
    sim.send(sim.mav.MAVLink_param_set_message(1, 1, b"LAND_SPEED", 0.7, 9))
    sim.run(0.1)
    assert path.is_file()
    again = Firmware(path)
    assert again.params_loaded and again.param("LAND_SPEED") == pytest.approx(0.7)
    # a damaged file is ignored: defaults, not garbage
    data = bytearray(path.read_bytes())
    data[10] ^= 0xFF
    path.write_bytes(bytes(data))
    broken = Firmware(path)
    assert not broken.params_loaded and broken.param("LAND_SPEED") == pytest.approx(0.5)


def test_commands_are_acked_and_refused_with_reasons():
    sim = Lockstep(LockstepConfig(seed=2))
    mav = sim.mav
    start = len(sim.messages)
    # before the attitude filter settles: arming is refused, with the reason
    assert sim.arm() == mav.MAV_RESULT_DENIED
    assert any("attitude not settled" in m.text for m in _msgs(sim, start, "STATUSTEXT"))
    assert sim.wait_healthy(5)
    assert sim.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, 0, 0, 0, 1.0) == mav.MAV_RESULT_DENIED
    assert sim.command(mav.VEG_CMD_DO_MOTOR_LOSS, 1, 0) == mav.MAV_RESULT_DENIED
    assert sim.command(mav.MAV_CMD_NAV_LAND) == mav.MAV_RESULT_DENIED
    assert sim.command(mav.MAV_CMD_DO_SET_MODE, 1, 99, 0) == mav.MAV_RESULT_UNSUPPORTED
    assert sim.command(31337) == mav.MAV_RESULT_UNSUPPORTED
    assert sim.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, float("nan")) == mav.MAV_RESULT_DENIED
    assert sim.fw.debug().armed == 0
    assert sim.set_mode("POSCTL") == mav.MAV_RESULT_ACCEPTED  # selecting a mode on the ground
    assert sim.mode() == "POSCTL"


def test_arming_refused_without_position_in_a_position_mode():
    sim = Lockstep(LockstepConfig(seed=2, mocap=False))
    assert sim.wait_healthy(5)
    assert sim.arm() == sim.mav.MAV_RESULT_DENIED  # boots in HOLD, which needs a position
    assert sim.set_mode("STABILIZED") == 0
    assert sim.arm() == 0


def test_bad_targets_are_ignored_and_counted(sim):
    from tests.firmware.conftest import flying

    flying(sim)
    mav = sim.mav
    before = np.array(list(sim.fw.debug().target_pos))
    bad = [
        (float("nan"), 0.0, -1.0),
        (1e6, 0.0, -1.0),
        (0.0, float("inf"), -1.0),
    ]
    for x, y, z in bad:
        sim.send(mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, 0b0000_1001_1111_1000, x, y, z, 0, 0, 0, 0, 0, 0,
            0, 0))
    sim.send(mav.MAVLink_set_position_target_local_ned_message(  # unsupported frame
        0, 1, 1, mav.MAV_FRAME_GLOBAL_INT, 0b0000_1001_1111_1000, 1, 1, -1, 0, 0, 0, 0, 0, 0, 0, 0))
    sim.run(0.1)
    d = sim.fw.debug()
    assert d.bad_targets == 4
    assert np.allclose(list(d.target_pos), before)
    u = sim.u.copy()
    assert np.all(np.abs(u - 0.62) < 0.1)  # no motor jump


def test_garbage_on_the_uart_never_stops_the_fc(sim):
    rng = np.random.default_rng(7)
    sim.rx_pending += rng.integers(0, 256, 20_000, dtype=np.uint8).tobytes()
    frame = sim.codec.pack(sim.mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
    sim.rx_pending += frame[:9] + frame[:14] + bytes([0xFD, 250]) + os.urandom(40)
    sim.run(0.1)
    d = sim.fw.debug()
    assert d.rx_errors > 0
    assert sim.command(sim.mav.MAV_CMD_REQUEST_MESSAGE, 148) == sim.mav.MAV_RESULT_ACCEPTED
    assert any(m.get_type() == "AUTOPILOT_VERSION" for m in sim.messages[-20:])


def test_timesync_is_answered_with_fc_time(sim):
    start = len(sim.messages)
    t_send_ns = sim.t_us * 1000
    sim.send(sim.mav.MAVLink_timesync_message(0, 123456789))
    sim.run(0.01)
    (ts,) = [m for m in _msgs(sim, start, "TIMESYNC")]
    assert ts.ts1 == 123456789
    assert t_send_ns <= ts.tc1 <= sim.t_us * 1000


def test_set_message_interval_changes_a_stream_rate(sim):
    mav = sim.mav
    assert sim.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HIGHRES_IMU, 20000) == 0
    start = len(sim.messages)
    sim.run(1.0)
    assert len(_msgs(sim, start, "HIGHRES_IMU")) == pytest.approx(50, abs=3)
    assert math.isclose(sim.fw.param("SR_IMU_HZ"), 50.0)
    # faster than the loop is refused
    assert sim.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HIGHRES_IMU, 2000) != 0
    # -1 stops the stream, 0 puts back the default rate (MAVLink's SET_MESSAGE_INTERVAL)
    assert sim.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HIGHRES_IMU, -1) == 0
    assert sim.fw.param("SR_IMU_HZ") == 0.0
    assert sim.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HIGHRES_IMU, 0) == 0
    assert math.isclose(sim.fw.param("SR_IMU_HZ"), 100.0)
    assert sim.command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, mav.MAVLINK_MSG_ID_HIGHRES_IMU,
                       float("inf")) != 0  # a non-finite interval is refused
