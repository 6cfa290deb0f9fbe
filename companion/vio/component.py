"""The VIO component of the companion (MAVLink component 197, MAV_COMP_ID_VISUAL_INERTIAL_
ODOMETRY): camera frames + the FC's HIGHRES_IMU in, VISION_POSITION_ESTIMATE out to the FC.

Sans-I/O like every component (``step(now_s, inbox) -> outbox``). What it does each step:

* IMU: the FC's HIGHRES_IMU (stamped on the FC clock, the mean over each 10 ms) goes to the
  estimator as it arrives, so the back end works on FC time throughout.
* Frames: the newest camera frame (stamped on the companion clock by its source) is put on
  the FC clock with TIMESYNC (``fc_time_us``; a frame taken before the first TIMESYNC reply
  is dropped and counted: it could not be stamped) and handed to the processor.
* Estimates: each state that comes back is sent as VISION_POSITION_ESTIMATE stamped with its
  frame's FC time (the FC compensates the latency with its position history), NED position,
  roll/pitch/yaw, the reset_counter, and a position covariance from the tracking state:
  ``sigma_ok_m`` while tracking, growing by ``degraded_growth_m_s`` for every second spent
  "degraded" (few landmarks, the IMU carries: an empirical rate, ~0.1 m/s of error growth
  seen in SITL take-offs), so that the FC's gate (variance > 0.25 m^2 refused, then its
  vision-lost failsafe) acts on a long IMU-only stretch. Nothing is sent while "lost": no
  stale or wrong estimate reaches the FC as fresh.
* Health: a STATUSTEXT when the tracking state changes and when VIO relocalises, and
  counters (``health()``).

Two processors run the estimator (front end, back end and relocalisation,
companion.vio.estimator):
:class:`InlineVio` in the caller's thread (SITL in lockstep, where the simulation waits for
it, and tests) and :class:`WorkerVio` in a process of its own (the vehicle: a slow frame
never delays the router; at most one frame in flight, newer frames dropped and counted while
it is busy, IMU samples batched with the next frame).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from companion.link import dialect
from companion.runtime.worker import NOTHING, OneJobWorker
from companion.vio.estimator import VioEstimator, VioOutput
from companion.vio.sources import Frame

__all__ = ["InlineVio", "VioComponent", "VioOutput", "VioOutputSettings", "WorkerVio"]

MAV_SEVERITY_WARNING = 4
MAV_SEVERITY_NOTICE = 5
MAV_SEVERITY_INFO = 6
@dataclass(frozen=True)
class VioOutputSettings:
    """How estimates are reported to the FC."""

    sigma_ok_m: float = 0.1  # position standard deviation while tracking (bench ATE scale)
    sigma_init_m: float = 0.05  # on the ground before the first landmark (priors at rest)
    degraded_growth_m_s: float = 0.1  # added to sigma per second "degraded"


class InlineVio:
    """The estimator in the caller's thread: :meth:`submit` processes the frame at once."""

    def __init__(self, calib, config=None, origin_ned=(0.0, 0.0, 0.0),
                 origin_yaw_rad: float = 0.0, map_points: bool = False,
                 relocalise: bool = True) -> None:
        self._est = VioEstimator(calib, config, origin_ned, origin_yaw_rad, map_points,
                                 relocalise)
        self._done: list[VioOutput] = []
        self.dropped = 0
        self.alive = True

    @property
    def backend(self):
        """The back end (for its states and landmarks)."""
        return self._est.backend

    @property
    def estimator(self) -> VioEstimator:
        """The estimator (for its relocalisation events)."""
        return self._est

    def add_imu(self, t_s: float, gyro, accel) -> None:
        """One IMU sample (FC time)."""
        self._est.add_imu(t_s, gyro, accel)

    def submit(self, frame: Frame) -> bool:
        """Process a frame (FC time) now; always accepted."""
        out = self._est.frame(frame)
        if out is not None:
            self._done.append(out)
        self._est.idle()
        return True

    def poll(self) -> list[VioOutput]:
        """The outputs since the last poll."""
        done, self._done = self._done, []
        return done

    def close(self) -> None:
        """Nothing to stop."""


def _worker_main(conn, calib_dict: dict, origin_ned, origin_yaw_rad: float) -> None:
    from companion.vio.calibration import CameraCalibration

    est = VioEstimator(CameraCalibration.model_validate(calib_dict), None, origin_ned,
                     origin_yaw_rad)
    while True:
        job = conn.recv()
        if job is None:
            break
        imu, frame = job
        for t_s, gyro, accel in imu:
            est.add_imu(t_s, gyro, accel)
        conn.send(est.frame(frame) if frame is not None else None)
        est.idle()  # the keyframe database, once the pose has gone


class WorkerVio(OneJobWorker):
    """The estimator in a child process (see the module notes)."""

    def __init__(self, calib, origin_ned=(0.0, 0.0, 0.0), origin_yaw_rad: float = 0.0) -> None:
        super().__init__(_worker_main, (calib.model_dump(), tuple(origin_ned),
                                        float(origin_yaw_rad)))
        self._imu: list[tuple[float, np.ndarray, np.ndarray]] = []

    def add_imu(self, t_s: float, gyro, accel) -> None:
        """Buffer an IMU sample for the next frame (they reach the worker in order)."""
        self._imu.append((float(t_s), np.asarray(gyro, float), np.asarray(accel, float)))

    def submit(self, frame: Frame) -> bool:
        """Offer a frame; False (counted) while the previous one is being processed (its IMU
        samples wait for the next frame that goes)."""
        if not self.offer((self._imu, frame)):
            return False
        self._imu = []
        return True

    def poll(self) -> list[VioOutput]:
        """The output of the frame in flight, if it is done."""
        out = self.take()
        return [] if out is NOTHING or out is None else [out]


class VioComponent:
    """See the module notes. ``grab``: the newest camera frame (companion clock) or None;
    ``processor``: :class:`InlineVio` or :class:`WorkerVio`; ``fc_time_us``: companion time
    [s] -> FC time [us] (companion.link.timesync.TimeSync.fc_time_us; raises RuntimeError
    before it is synchronised); ``time_offset_s``: the calibration's camera-IMU offset."""

    system_id = 1
    component_id = 197

    def __init__(self, grab: Callable[[], Frame | None], processor,
                 fc_time_us: Callable[[float], int], fc_ids: tuple[int, int] = (1, 1),
                 settings: VioOutputSettings | None = None,
                 on_output: Callable[[VioOutput], None] | None = None,
                 time_offset_s: float = 0.0) -> None:
        self.grab = grab
        self.time_offset_s = time_offset_s  # the calibration's: t_imu = t_camera + offset
        self.processor = processor
        self.fc_time_us = fc_time_us
        self.fc_ids = fc_ids
        self.settings = settings or VioOutputSettings()
        self.on_output = on_output
        self._mav = dialect.load()
        self.tracking = "none"
        self.frames = 0
        self.unsynced = 0  # frames dropped: no TIMESYNC yet
        self.sent = 0
        self.withheld = 0  # estimates not sent: tracking lost
        self.relocalisations = 0  # places recognised in the keyframe database
        self.latency_s = 0.0
        self._degraded_since: float | None = None
        self._worker_lost = False

    def variance_m2(self, state) -> float:
        """Position variance [m^2] reported for a state (see the module notes)."""
        s = self.settings
        if state.tracking == "init":
            return s.sigma_init_m ** 2
        if state.tracking == "degraded":
            if self._degraded_since is None:
                self._degraded_since = state.t_s
            grown = s.sigma_ok_m + s.degraded_growth_m_s * (state.t_s - self._degraded_since)
            return grown ** 2
        self._degraded_since = None
        return s.sigma_ok_m ** 2

    def _estimate(self, o: VioOutput) -> list[Any]:
        from scipy.spatial.transform import Rotation

        st = o.state
        out = []
        if st.tracking != self.tracking:
            sev = {"lost": MAV_SEVERITY_WARNING, "degraded": MAV_SEVERITY_NOTICE}.get(
                st.tracking, MAV_SEVERITY_INFO)
            text = (f"VIO: tracking {st.tracking} ({st.landmarks} landmarks, "
                    f"reset {st.reset_counter})")
            out.append(self._mav.MAVLink_statustext_message(sev, text.encode()[:50]))
            self.tracking = st.tracking
        self.latency_s = o.latency_s
        if o.relocalised is not None:
            e = o.relocalised
            self.relocalisations += 1
            text = (f"VIO: relocalised{' (reset)' if e.applied else ''}, {e.jump_m:.2f} m, "
                    f"{e.inliers} pts")
            out.append(self._mav.MAVLink_statustext_message(MAV_SEVERITY_INFO,
                                                            text.encode()[:50]))
        if self.on_output is not None:
            self.on_output(o)
        if st.tracking == "lost":
            self._degraded_since = None
            self.withheld += 1
            return out  # nothing rather than a wrong estimate: the FC's vision-lost failsafe
        var = self.variance_m2(st)
        cov = [float("nan")] * 21  # upper triangle of x, y, z, roll, pitch, yaw, row-major
        cov[0] = cov[6] = cov[11] = var
        yaw, pitch, roll = (float(v) for v in Rotation.from_quat(
            st.q, scalar_first=True).as_euler("ZYX"))  # aerospace Z-Y-X: yaw, pitch, roll
        out.append(self._mav.MAVLink_vision_position_estimate_message(
            round(st.t_s * 1e6), *map(float, st.pos), roll, pitch, yaw, cov,
            st.reset_counter % 256))
        self.sent += 1
        return out

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Feed the FC's IMU samples and the newest frame; send the estimates that are done."""
        for m in inbox:
            if m.get_type() == "HIGHRES_IMU" and (m.get_srcSystem(),
                                                 m.get_srcComponent()) == self.fc_ids:
                self.processor.add_imu(m.time_usec * 1e-6, (m.xgyro, m.ygyro, m.zgyro),
                                       (m.xacc, m.yacc, m.zacc))
        frame = self.grab()
        if frame is not None:
            self.frames += 1
            try:
                t_fc_s = self.fc_time_us(frame.t_s) * 1e-6 + self.time_offset_s
            except RuntimeError:
                self.unsynced += 1
            else:
                self.processor.submit(Frame(frame.seq, t_fc_s, frame.image))
        out: list[Any] = []
        for o in self.processor.poll():
            out.extend(self._estimate(o))
        if not self.processor.alive and not self._worker_lost:
            self._worker_lost = True
            out.append(self._mav.MAVLink_statustext_message(
                MAV_SEVERITY_WARNING, b"VIO: worker stopped, no position estimates"))
        return out

    def health(self) -> dict[str, float | str]:
        """Tracking state and counters."""
        return {"tracking": self.tracking, "frames": self.frames, "unsynced": self.unsynced,
                "sent": self.sent, "withheld": self.withheld,
                "relocalisations": self.relocalisations,
                "dropped": self.processor.dropped,
                "latency_ms": round(self.latency_s * 1e3, 1)}

    def close(self) -> None:
        """Stop the processor."""
        self.processor.close()
