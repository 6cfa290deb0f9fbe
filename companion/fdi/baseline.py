"""The paper's threshold FDI (section 6), kept as the baseline ``veg bench faults`` compares.

Checked at 10 Hz on the latest telemetry, as the paper does:

* "ESC rpm ~ 0 while PWM active": a motor above ``pwm_active_us`` whose reported speed is
  below ``rpm_zero_fraction`` of what its command asks;
* "PWM high but attitude not responding": a motor at or above ``pwm_high_us`` while the
  tilt stays above ``tilt_deg``.

The paper gives neither the thresholds nor a debounce; these are ours: a candidate must hold
for ``persist`` consecutive checks. It estimates no thrust loss. It runs under the same
in-air condition as the model-based detector, so the comparison is of the tests alone.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.fdi.model import RPM_TO_RAD_S, RotorModel
from companion.fdi.samples import FcSampleCollator
from companion.fdi.status import FaultReport, FdiDetectorKind, FdiState, FdiStatus


@dataclass(frozen=True)
class ThresholdFdiConfig:
    """Thresholds of :class:`ThresholdFdi`."""

    rate_hz: float = 10.0
    pwm_high_us: float = 1850.0
    pwm_active_us: float = 1150.0
    tilt_deg: float = 10.0
    rpm_zero_fraction: float = 0.1
    persist: int = 3
    min_altitude_m: float = 0.3


class ThresholdFdi:
    """Feed it every FC message (:meth:`feed`); it decides at ``rate_hz``."""

    def __init__(self, model: RotorModel, config: ThresholdFdiConfig | None = None) -> None:
        self.model = model
        self.cfg = config or ThresholdFdiConfig()
        self.state = FcSampleCollator()  # for altitude, armed and attitude
        self.status = FdiStatus(detector=FdiDetectorKind.THRESHOLD)
        self.reported: list[int] = []
        self._pwm: np.ndarray | None = None
        self._rpm: np.ndarray | None = None
        self._next_us = -1
        self._candidate = (-1, "", 0, -1)  # motor, rule, count, first t_us

    def feed(self, msg: Any) -> list[FaultReport]:
        """Take one FC message; return a fault when the rule confirms one."""
        self.state.feed(msg)
        kind = msg.get_type()
        if kind == "SERVO_OUTPUT_RAW":
            self._pwm = np.array([msg.servo1_raw, msg.servo2_raw, msg.servo3_raw,
                                  msg.servo4_raw], dtype=float)
        elif kind == "ESC_STATUS":
            self._rpm = np.array(list(msg.rpm)[:4], dtype=float)
        elif kind == "HIGHRES_IMU":
            t = int(msg.time_usec)
            if t >= self._next_us:
                self._next_us = t + int(1e6 / self.cfg.rate_hz)
                return self._check(t)
        return []

    def _check(self, t_us: int) -> list[FaultReport]:
        cfg, st = self.cfg, self.state
        self.status.t_us = t_us
        att = st.attitude
        in_air = st.armed and st.altitude_m == st.altitude_m and st.altitude_m > cfg.min_altitude_m
        if self._pwm is None or att is None or not in_air:
            self._candidate = (-1, "", 0, -1)
            return []
        cos_tilt = math.cos(att.roll) * math.cos(att.pitch)
        tilt = math.degrees(math.acos(max(-1.0, min(1.0, cos_tilt))))
        found = (-1, "")
        if self._rpm is not None:
            u = np.clip((self._pwm - 1000) / 1000, 0, 1)
            want_rpm = u * self.model.w_max_rad_s / RPM_TO_RAD_S
            dead = (self._pwm > cfg.pwm_active_us) & (self._rpm < cfg.rpm_zero_fraction * want_rpm)
            dead[self.reported] = False
            if dead.any():
                found = (int(np.argmax(dead)), "rpm ~ 0 while PWM active")
        if found[0] < 0 and tilt > cfg.tilt_deg:
            high = self._pwm >= cfg.pwm_high_us
            high[self.reported] = False
            if high.any():
                found = (int(np.argmax(np.where(high, self._pwm, 0))),
                         "PWM high, attitude not responding")
        motor, rule, count, first = self._candidate
        if found[0] < 0:
            self._candidate = (-1, "", 0, -1)
            if not self.reported:
                self.status.state = FdiState.NOMINAL
            return []
        if found[0] == motor:
            count += 1
        else:
            motor, rule, count, first = found[0], found[1], 1, t_us
        self._candidate = (motor, rule, count, first)
        if count < cfg.persist:
            self.status.state = FdiState.SUSPECT
            return []
        self.reported.append(motor)
        self._candidate = (-1, "", 0, -1)
        delay = (t_us - first) * 1e-6
        s = self.status
        s.state, s.motor, s.confidence, s.detection_delay_s = FdiState.CONFIRMED, motor, 1.0, delay
        return [FaultReport(t_us, motor, math.nan, rule, 1.0, delay)]
