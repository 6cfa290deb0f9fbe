"""Collate the flight controller's telemetry into the intervals the FDI tests.

The FC sends, in one loop step (fc_mavlink.c): HIGHRES_IMU (the IMU reading of that step),
ATTITUDE, LOCAL_POSITION_NED and, at the motor stream rate, SERVO_OUTPUT_RAW (the command
it just computed) and ESC_STATUS (the rotor speeds it read), all stamped with the same FC
time. An :class:`Interval` runs from one motor sample to the next: the rotor speeds at both
ends, the command that was applied from the start, the gyro at both ends and the mean
specific force over it. Intervals across a gap in the IMU stream (a dropout of more than
one reading) are not formed: the test never sees data it cannot trust.
"""

from __future__ import annotations

import itertools
from collections import deque
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.fdi.model import RPM_TO_RAD_S

FC_COMPONENT_ID = 1  # MAV_COMP_ID_AUTOPILOT1
MAX_INTERVAL_S = 0.06  # longer than three motor periods at 50 Hz: a gap, not an interval
MAX_IMU_GAP_US = 25_000  # IMU samples further apart than this inside an interval: a dropout
ARMED_FLAG = 128  # MAV_MODE_FLAG_SAFETY_ARMED


@dataclass(frozen=True)
class MotorSample:
    """One SERVO_OUTPUT_RAW (+ ESC_STATUS when the ESCs report) of the FC."""

    t_us: int
    u: np.ndarray  # commands 0..1
    pwm_us: np.ndarray
    w_rad_s: np.ndarray | None  # measured rotor speeds; None without ESC telemetry


@dataclass(frozen=True)
class Interval:
    """What the FC measured and commanded between two motor samples."""

    t0_us: int
    t1_us: int
    start: MotorSample
    end: MotorSample
    gyro0_rad_s: np.ndarray
    gyro1_rad_s: np.ndarray
    accel_z_mean_m_s2: float
    n_imu: int
    altitude_m: float  # above the FC's origin (-z of LOCAL_POSITION_NED); NaN before the first
    armed: bool

    @property
    def dt_s(self) -> float:
        """Length of the interval [s]."""
        return (self.t1_us - self.t0_us) * 1e-6


def _unwrap32(t32: int, ref64: int) -> int:
    """The 64-bit time nearest ``ref64`` whose low 32 bits are ``t32`` (SERVO_OUTPUT_RAW's
    time_usec is uint32 and wraps every 71.6 minutes)."""
    base = ref64 - (ref64 & 0xFFFFFFFF)
    cands = (base + t32 - (1 << 32), base + t32, base + t32 + (1 << 32))
    return min(cands, key=lambda c: abs(c - ref64))


class FcSampleCollator:
    """Feed it FC messages in arrival order; it returns completed :class:`Interval` s."""

    def __init__(self, motors: int = 4, history: int = 16) -> None:
        self.motors = motors
        self._imu: deque[tuple[int, np.ndarray, float]] = deque(maxlen=history)
        self._pending: MotorSample | None = None
        self._last: MotorSample | None = None
        self.altitude_m = float("nan")
        self.armed = False
        self.attitude: Any = None
        self.last_imu_us = -1
        self.last_esc_us = -1
        self.intervals_skipped = 0

    def feed(self, msg: Any) -> list[Interval]:
        """Take one message; return the intervals it completed (zero or one)."""
        src = getattr(msg, "get_srcComponent", None)
        if src is not None and src() not in (FC_COMPONENT_ID, 0):
            return []
        kind = msg.get_type()
        out: list[Interval] = []
        if kind == "HIGHRES_IMU":
            t = int(msg.time_usec)
            out += self._finalize_before(t)
            gyro = np.array([msg.xgyro, msg.ygyro, msg.zgyro], dtype=float)
            self._imu.append((t, gyro, float(msg.zacc)))
            self.last_imu_us = t
        elif kind == "SERVO_OUTPUT_RAW":
            out += self._finalize_before(1 << 62)
            ref = self.last_imu_us if self.last_imu_us >= 0 else int(msg.time_usec)
            t = _unwrap32(int(msg.time_usec), ref)
            pwm = np.array([getattr(msg, f"servo{i + 1}_raw") for i in range(self.motors)],
                           dtype=float)
            u = np.clip((pwm - 1000.0) / 1000.0, 0.0, 1.0)
            self._pending = MotorSample(t, u, pwm, None)
        elif kind == "ESC_STATUS":
            t = int(msg.time_usec)
            self.last_esc_us = t
            p = self._pending
            if p is not None and p.t_us == t and int(msg.index) == 0:
                w = np.array(list(msg.rpm)[: self.motors], dtype=float) * RPM_TO_RAD_S
                self._pending = MotorSample(p.t_us, p.u, p.pwm_us, w)
                out += self._finalize_before(1 << 62)
        elif kind == "LOCAL_POSITION_NED":
            self.altitude_m = -float(msg.z)
        elif kind == "ATTITUDE":
            self.attitude = msg
        elif kind == "HEARTBEAT" and src is not None and src() == FC_COMPONENT_ID:
            self.armed = bool(msg.base_mode & ARMED_FLAG)
        return out

    def _finalize_before(self, t_us: int) -> list[Interval]:
        """Complete the pending motor sample once a later IMU sample (or the next motor
        sample, or its ESC_STATUS) shows nothing more belongs to it."""
        p = self._pending
        if p is None or p.t_us >= t_us:
            return []
        self._pending = None
        prev, self._last = self._last, p
        if prev is None:
            return []
        dt_s = (p.t_us - prev.t_us) * 1e-6
        imu = {t: (g, a) for t, g, a in self._imu}
        if not 0 < dt_s <= MAX_INTERVAL_S or prev.t_us not in imu or p.t_us not in imu:
            self.intervals_skipped += 1
            return []
        inside = [(t, a) for t, _, a in self._imu if prev.t_us <= t <= p.t_us]
        if max(b[0] - a[0] for a, b in itertools.pairwise(inside)) > MAX_IMU_GAP_US:
            self.intervals_skipped += 1  # IMU samples missing inside: a dropout
            return []
        # trapezoid mean of the specific force over the interval
        ts = np.array([t for t, _ in inside], dtype=float)
        az = np.array([a for _, a in inside])
        az_mean = float(np.trapezoid(az, ts) / (ts[-1] - ts[0]))
        return [Interval(prev.t_us, p.t_us, prev, p, imu[prev.t_us][0], imu[p.t_us][0],
                         az_mean, len(inside), self.altitude_m, self.armed)]
