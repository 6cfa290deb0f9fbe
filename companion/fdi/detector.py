"""Model-based rotor fault detection and identification (FDI).

Two residuals per motor interval (``samples.Interval``, 50 Hz at the default stream rate):

* **Dynamics.** The rotor speeds the ESCs report (or, without ESC telemetry, the motor-lag
  model run on the commands) give the thrusts and, through the rigid body (``model``), the
  expected change of body rates and of the specific force along z. The measured change minus
  the expected one, less a slowly tracked bias (a Kalman filter from filterpy: CG offset,
  payload mass, steady wind torque), is the residual ``r``. A loss of a fraction ``lambda``
  of rotor i's thrust adds ``lambda g_i`` (``RotorModel.signature``), a direction that
  differs for every rotor.
* **ESC.** The measured rotor speed against the motor-lag model run from the previous
  measured speed under the command: a dead or stuck ESC shows here (a dead ESC reports no
  speed, so its rotor's missing thrust is *predicted* and the dynamics residual stays quiet).

Test: one CUSUM per rotor and channel (Page 1954; the log-likelihood ratio of "rotor i lost
``lambda_min`` of its thrust" against "healthy" for Gaussian residuals with the covariance
below). With threshold ``h``, the mean time between false alarms of one CUSUM is at least
``e^h`` samples under that noise model (Lorden 1971): h = 20 at 50 Hz is >= 4.8e8 samples,
about 112 days per rotor, 28 days for four. Model errors, not sensor noise, set the real
rate, so the covariance carries a model-error term (a floor, a fraction of the predicted
change for inertia/thrust-coefficient errors, and the trapezoid's error while the rotors
change speed) sized on fault-free flights; ``veg bench faults`` measures the false alarms.

On an alarm the rotor is the one whose CUSUM crossed; the thrust-loss fraction is the
maximum-likelihood ``lambda`` over the samples since that CUSUM last left zero (the
change point), and the confidence is the posterior of that rotor against the other three
over the same samples (equal priors). The test runs only while armed, above
``min_altitude_m`` and with the motors above idle: on the ground the contact forces are not
in the model (hard landings would alarm).

Ground contact is also read from the residual itself, since the altitude can be wrong (a
VIO-fed altitude climbed 0.6 m while the vehicle slid on the floor): an interval whose
vertical residual shows *more* lift than the rotors give, by more than ``contact_sigma``,
has something pushing the vehicle up (the floor, a hand). A rotor fault only ever takes
lift away (``RotorModel.signature``: the z row is positive), so this never hides one. Such
an interval resets the tests and stops them for ``contact_hold_s``; a touchdown comes in
hops and slides (PX4's land detector uses the same cue: thrust low, specific force high).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter

from companion.fdi.model import RotorModel
from companion.fdi.samples import Interval
from companion.fdi.status import FaultReport, FdiDetectorKind, FdiState, FdiStatus


@dataclass(frozen=True)
class ModelFdiConfig:
    """Settings of :class:`ModelFdi` (defaults: the MPU-9250 and the SITL airframe)."""

    lambda_min: float = 0.25  # thrust-loss fraction the CUSUM is tuned to (smaller: slower)
    cusum_h: float = 20.0  # threshold: ARL0 >= e^h samples per rotor
    suspect_fraction: float = 0.1  # SUSPECT once a CUSUM passes this fraction of h
    # MPU-9250: 0.01 deg/s/sqrt(Hz) over the 50 Hz band of a 100 Hz reading -> 1.2e-3 rad/s
    gyro_sigma_rad_s: float = 1.2e-3
    accel_sigma_m_s2: float = 0.03  # 300 ug/sqrt(Hz) over 50 Hz, rounded up
    floor_dw_rad_s: float = 0.01  # model-error floor on the change of rates per interval
    floor_dvz_m_s: float = 0.01  # and on the change of vertical speed
    rel_torque_error: float = 0.25  # inertia / arm / thrust-coefficient errors (fraction)
    rel_thrust_error: float = 0.05  # collective (mass mismatch is the bias's job)
    trapezoid_error: float = 0.5  # fraction of the change of predicted torque over the interval
    bias_time_constant_s: float = 2.0
    min_altitude_m: float = 0.3
    min_command: float = 0.1  # mean motor command below this: idle or cut, no test
    # a rotor commanded at or below this (the firmware idles at 0.08) has no thrust to lose
    # and the model is least accurate there; its CUSUM is held at zero. In motor-loss mode
    # the lost rotor's diagonal partner idles, and a slow drift once summed over 6 s of
    # spinning flight into a false second fault on it.
    rotor_idle_command: float = 0.1
    esc_sigma_fraction: float = 0.03  # of w_max: ESC speed-report noise and lag-model error
    esc_shift_sigma: float = 4.0
    esc_h: float = 20.0
    # after a confirmation: intervals that refine the loss estimate (2: |error| 0.012 mean on
    # the maze trials, 5: 0.017; a longer window takes in the tumble that follows the fault)
    refine_intervals: int = 2
    fc_loop_s: float = 0.01  # the firmware holds each motor command this long (FC_LOOP_HZ)
    window: int = 25  # intervals kept for the thrust-loss estimate (0.5 s at 50 Hz)
    # above this yaw rate the body spins (motor-loss mode, yaw let go): the yaw channel is
    # then dominated by aerodynamic yaw damping and rotor drag at speed, not modelled (in a
    # 3-rotor spin at 24 rad/s its residual drifted to -3.6 sigma and, unchecked, summed to a
    # false second fault), so it is left out; roll, pitch and thrust still separate rotors
    spin_gate_rad_s: float = 3.0
    # ground contact (module docstring): the floor's push once read 2 g against 0.63 g from
    # the rotors (-8.5 sigma) and summed a false second fault in one interval; in the air on
    # that flight (the VIO fault demo, 1236 intervals) it stayed within +-0.6 sigma
    contact_sigma: float = 5.0
    contact_hold_s: float = 0.5


class ModelFdi:
    """The model-based detector: feed it :class:`~companion.fdi.samples.Interval` s."""

    def __init__(self, model: RotorModel, config: ModelFdiConfig | None = None) -> None:
        self.model = model
        self.cfg = config or ModelFdiConfig()
        self.loss = np.zeros(4)  # thrust-loss fractions of rotors already reported
        self.reported: list[int] = []
        self.s_dyn = np.zeros(4)
        self.s_esc = np.zeros(4)
        self._run_dyn = np.zeros(4, dtype=int)  # samples since each CUSUM left zero
        self._hist: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(
            maxlen=self.cfg.window)
        self._w_model: np.ndarray | None = None
        self._suspect_t_us = -1
        self._refine: list = []  # [motor, intervals left, sum g'Wr, sum g'Wg]
        self.bias = self._bias_filter()
        self.status = FdiStatus(detector=FdiDetectorKind.MODEL, threshold=self.cfg.cusum_h)
        self.samples_tested = 0
        self.contacts = 0  # intervals read as ground contact
        self._contact_until_us = -1

    def _bias_filter(self) -> KalmanFilter:
        kf = KalmanFilter(dim_x=4, dim_z=4)
        kf.x = np.zeros((4, 1))
        kf.F = np.eye(4)
        kf.H = np.eye(4)
        floor = np.array([self.cfg.floor_dw_rad_s] * 3 + [self.cfg.floor_dvz_m_s])
        kf.P = np.diag(floor**2)
        # random walk sized so the steady-state gain is dt / T_bias at the floor noise
        gain = 0.02 / self.cfg.bias_time_constant_s
        kf.Q = np.diag((gain * floor) ** 2 / (1 - gain))
        kf.R = np.diag(floor**2)
        return kf

    # ---- one interval ----
    def update(self, iv: Interval) -> list[FaultReport]:
        """Test one interval; return the faults it confirmed (usually none)."""
        m = self.model
        dt = iv.dt_s
        st = self.status
        st.t_us = iv.t1_us
        w0, w1, esc = iv.start.w_rad_s, iv.end.w_rad_s, True
        band = np.zeros(4)
        if w0 is None or w1 is None:
            esc = False
            w0 = self._w_model if self._w_model is not None else iv.start.u * m.w_max_rad_s
            w1, band = m.expected_speed(w0, iv.start.u, iv.end.u, dt, self.cfg.fc_loop_s)
            band = band + self.cfg.esc_sigma_fraction * m.w_max_rad_s
        self._w_model = w1
        if self.reported:
            st.state = FdiState.CONFIRMED  # latched: the vehicle is in its emergency
        else:
            st.state = FdiState.NOMINAL if esc else FdiState.DEGRADED
        st.degraded_reason = "" if esc else "no ESC telemetry: rotor speeds from the lag model"
        if not self._active(iv):
            self._stop_tests()
            return []
        healthy = 1.0 - self.loss
        if self._refine:
            healthy[self._refine[0]] = 1.0
        t0, t1 = m.thrusts_n(w0) * healthy, m.thrusts_n(w1) * healthy
        t_mean = m.mean_thrusts_n(w0, iv.start.u, w1, dt, self.cfg.fc_loop_s) * healthy
        rates = 0.5 * (iv.gyro0_rad_s + iv.gyro1_rad_s)
        pred = m.predict(t_mean, rates, dt)
        meas = np.array([*(iv.gyro1_rad_s - iv.gyro0_rad_s), iv.accel_z_mean_m_s2 * dt])
        raw = meas - pred
        r = raw - self.bias.x.ravel()
        sigma2 = self._sigma2(pred, t0, t1, dt, iv.n_imu)
        if not esc:  # rotor speeds modelled, not measured: their error through the wrench
            d_thrust = 2 * m.kf * w1 * band * healthy
            sigma2 = sigma2 + (np.abs(m.effectiveness) @ d_thrust / m.wrench_divisor * dt) ** 2
        wgt = 1.0 / sigma2
        if abs(rates[2]) > self.cfg.spin_gate_rad_s:
            wgt[2] = 0.0
        g = m.signature(t_mean, dt)
        st.residuals = [float(v) for v in r / np.sqrt(sigma2)]
        if st.residuals[3] < -self.cfg.contact_sigma:  # pushed up: contact (module docstring)
            self.contacts += 1
            self._contact_until_us = iv.t1_us + int(self.cfg.contact_hold_s * 1e6)
        if iv.t1_us <= self._contact_until_us:
            self._stop_tests()
            return []
        self.samples_tested += 1
        if self._refine:
            self._refine_step(g, wgt, r)
            return []
        self._hist.append((g, wgt, r))
        reports = self._dynamics_test(g, wgt, r, iv)
        if esc:
            reports += self._esc_test(iv, dt)
        if self._suspect_t_us < 0 and not reports:
            self.bias.R = np.diag(sigma2)
            self.bias.predict()
            self.bias.update(raw.reshape(4, 1))
        return reports

    @property
    def refining(self) -> bool:
        """Is the thrust loss of the rotor just confirmed still being refined (``loss`` is
        final once this turns False, ``refine_intervals`` intervals after the alarm)?"""
        return bool(self._refine)

    def _active(self, iv: Interval) -> bool:
        alt_ok = iv.altitude_m == iv.altitude_m and iv.altitude_m > self.cfg.min_altitude_m
        return iv.armed and alt_ok and float(np.mean(iv.start.u)) > self.cfg.min_command

    def _stop_tests(self) -> None:
        self._reset_tests()
        if self._refine:  # landed or cut before the refinement ended: keep what it had
            self._refine[1] = 0
            self._refine_step(None, None, None)

    def _reset_tests(self) -> None:
        self.s_dyn[:] = 0.0
        self.s_esc[:] = 0.0
        self._run_dyn[:] = 0
        self._hist.clear()
        self._suspect_t_us = -1

    def _sigma2(self, pred, t0, t1, dt, n_imu) -> np.ndarray:
        """Residual variance per channel: sensor noise + model error (module docstring)."""
        cfg, m = self.cfg, self.model
        change = m.effectiveness @ (t1 - t0)
        trap = cfg.trapezoid_error * np.abs(change) / m.wrench_divisor * dt
        s_meas = np.array([2 * cfg.gyro_sigma_rad_s**2] * 3
                          + [(cfg.accel_sigma_m_s2 * dt) ** 2 / max(n_imu, 1)])
        floor = np.array([cfg.floor_dw_rad_s] * 3 + [cfg.floor_dvz_m_s])
        rel = np.array([cfg.rel_torque_error] * 3 + [cfg.rel_thrust_error]) * np.abs(pred)
        return s_meas + floor**2 + rel**2 + trap**2

    def _dynamics_test(self, g, wgt, r, iv: Interval) -> list[FaultReport]:
        lam = self.cfg.lambda_min
        gw = g * wgt[:, None]
        llr = lam * (gw.T @ r) - 0.5 * lam**2 * np.einsum("ij,ij->j", gw, g)
        self.s_dyn = np.maximum(0.0, self.s_dyn + llr)
        self.s_dyn[iv.start.u <= self.cfg.rotor_idle_command] = 0.0
        self._run_dyn = np.where(self.s_dyn > 0, self._run_dyn + 1, 0)
        for i in self.reported:
            self.s_dyn[i] = 0.0
        return self._decide(self.s_dyn, self.cfg.cusum_h, "dynamics", iv)

    def _esc_test(self, iv: Interval, dt: float) -> list[FaultReport]:
        cfg, m = self.cfg, self.model
        w0, w1 = iv.start.w_rad_s, iv.end.w_rad_s
        w_exp, band = m.expected_speed(w0, iv.start.u, iv.end.u, dt, cfg.fc_loop_s)
        sigma = cfg.esc_sigma_fraction * m.w_max_rad_s + band
        e = np.abs(w1 - w_exp) / sigma
        d = cfg.esc_shift_sigma
        self.s_esc = np.maximum(0.0, self.s_esc + d * e - 0.5 * d * d)
        for i in self.reported:
            self.s_esc[i] = 0.0
        return self._decide(self.s_esc, cfg.esc_h, "esc", iv, w1=w1, w_exp=w_exp)

    def _decide(self, s, h, channel, iv, w1=None, w_exp=None) -> list[FaultReport]:
        st = self.status
        top = int(np.argmax(s))
        if s[top] > self.cfg.suspect_fraction * h and self._suspect_t_us < 0:
            self._suspect_t_us = iv.t0_us
        if channel == "dynamics":
            st.test_statistic = float(s[top])
        if s[top] <= h:
            if self._suspect_t_us >= 0 and st.state != FdiState.CONFIRMED:
                st.state = FdiState.SUSPECT
            if (self.s_dyn.max() < self.cfg.suspect_fraction * self.cfg.cusum_h
                    and self.s_esc.max() < self.cfg.suspect_fraction * self.cfg.esc_h):
                self._suspect_t_us = -1
            return []
        if channel == "dynamics":
            loss, conf = self._identify(top)
        else:
            ratio = w1[top] / w_exp[top] if w_exp[top] > 1.0 else 0.0
            loss = float(np.clip(1 - ratio**2, 0, 1)) if ratio < 1 else math.nan
            conf = 1.0
        delay = (iv.t1_us - self._suspect_t_us) * 1e-6 if self._suspect_t_us >= 0 else 0.0
        report = FaultReport(iv.t1_us, top, loss, channel, conf, delay)
        self.reported.append(top)
        if not math.isnan(loss):
            self.loss[top] = loss
        if channel == "dynamics":
            self._refine = [top, self.cfg.refine_intervals, 0.0, 0.0]
        st.state, st.motor, st.thrust_loss = FdiState.CONFIRMED, top, loss
        st.confidence, st.detection_delay_s = conf, delay
        self._reset_tests()
        return [report]

    def _refine_step(self, g, wgt, r) -> None:
        """Refine the thrust loss of the rotor just confirmed over the next intervals: the
        confirming interval holds the fault only from its onset, so its estimate is low.
        ``g`` None: no interval to add (the test stopped), finish with what there is."""
        motor = self._refine[0]
        if g is not None:
            gi = g[:, motor]
            self._refine[2] += float(gi @ (wgt * r))
            self._refine[3] += float(gi @ (wgt * gi))
        self._refine[1] -= 1
        if self._refine[1] <= 0:
            if self._refine[3] > 0:
                lam = float(np.clip(self._refine[2] / self._refine[3], 0.0, 1.0))
                self.loss[motor] = lam
                self.status.thrust_loss = lam
            self._refine = []

    def _identify(self, motor: int) -> tuple[float, float]:
        """ML thrust loss of ``motor`` and its posterior against the other rotors, over the
        samples since its CUSUM left zero."""
        n = max(1, min(int(self._run_dyn[motor]), len(self._hist)))
        a = np.zeros(4)
        c = np.zeros(4)
        for g, wgt, r in list(self._hist)[-n:]:
            gw = g * wgt[:, None]
            a += gw.T @ r
            c += np.einsum("ij,ij->j", gw, g)
        lam = np.clip(a / np.maximum(c, 1e-12), 0.0, 1.0)
        glr = np.where(a > 0, a**2 / (2 * np.maximum(c, 1e-12)), 0.0)
        glr[self.reported] = -np.inf
        p = np.exp(glr - glr.max())
        return float(lam[motor]), float(p[motor] / p.sum())
