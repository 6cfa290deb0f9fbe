"""EXPERIMENTAL (issue 6, not used by the demo or any benchmark yet): VIO in the SITL loop.

Status, maze survey (seed 0, 320 x 240): with zero-velocity updates on the ground, each
landmark (seen in >= 5 keyframes) put into the map once, and a map that needs two hits
for a wall (``OccupancyGrid(occupied_logodds=1.2)``), the whole mission flies on VIO alone:
every item reached, landed, but with 7 wall contacts: VIO drifts late in the flight (mean
error 1.5 m, max 7 m, most of it in the last corridor) and the FC, which trusts every
estimate it gets, follows it. Over the first 30 s the error is 0.03 m mean. Needed before
this replaces mocap in the demo and benches: find the late drift, VIO health gating what
goes to the FC (stop sending, so that the FC's vision-lost failsafe lands), relocalisation.

Camera frames rendered at the true pose, the FC's HIGHRES_IMU in,
VISION_POSITION_ESTIMATE out to the FC, VIO landmarks out to the map. No ground truth
reaches the FC or the planner; the simulator's truth is only used to render the camera.

A ``Lockstep.ticks_hook``: at each camera period it renders a frame (blocking on the render
worker: the simulation waits, it is lockstep), feeds the IMU samples that arrived since,
runs the front and back end, and queues the estimate for the FC ``latency_s`` later (a
fixed figure, so that runs are repeatable; the FC compensates measurement latency with its
position history; the time VIO really took here is recorded in ``latencies_s``). The
estimate is stamped with the frame's time on the FC clock (in SITL the two
clocks are one; on the vehicle TIMESYNC converts), carries a covariance and the VIO's
reset_counter. The vehicle starts from a known pose (the home point), which VIO takes as
its origin, so that mission coordinates mean the same to VIO, the executor and the map.
"""

from __future__ import annotations

import time

import numpy as np

from companion.mapping.navigator import VEHICLE_RADIUS_M
from companion.vio.backend import VioBackend, VioConfig
from companion.vio.calibration import CameraCalibration
from companion.vio.frontend import FeatureTracker
from companion.vio.offline import tracker_config_for
from companion.vio.sources import Frame, to_grey
from sitl.rigid_body import quat_to_euler, quat_to_rot

MAP_MIN_OBS = 5  # landmarks seen in this many keyframes go to the map: the rest are too
# poorly triangulated and would put walls in the corridors


class SitlVio:
    """Runs VIO on the simulator's camera and IMU and feeds the FC (see the module notes)."""

    def __init__(self, sim, world: str, seed: int, width: int = 320, height: int = 240,
                 config: VioConfig | None = None, navigator=None, workers: int = 1,
                 latency_s: float = 0.05) -> None:
        from sitl.camera import CameraModel, CameraPool

        self.sim = sim
        self.model = CameraModel(width, height)
        self.calib = CameraCalibration.model_validate(self.model.calibration())
        s = sim.vehicle.state
        yaw0 = float(quat_to_euler(s.q)[2])
        self.vio = VioBackend(self.calib, config, origin_ned=tuple(s.pos_m), origin_yaw_rad=yaw0)
        self.tracker = FeatureTracker(self.calib, tracker_config_for(width))
        self.pool = CameraPool(world, seed, self.model, workers=workers)
        self.navigator = navigator
        self.period_s = 1.0 / self.model.fps
        self.latency_s = latency_s
        self._next_s = 0.0
        self._seen = 0
        self._seq = 0
        self.latencies_s: list[float] = []
        self.sent = 0
        self.errors_m: list[float] = []  # VIO vs truth at each output (for the record)
        self._mapped: set[int] = set()  # landmarks already in the map (each goes in once)

    def __call__(self, sim) -> None:
        for m in sim.messages[self._seen:]:
            if m.get_type() == "HIGHRES_IMU":
                self.vio.add_imu(m.time_usec * 1e-6, (m.xgyro, m.ygyro, m.zgyro),
                                 (m.xacc, m.yacc, m.zacc))
        self._seen = len(sim.messages)
        if sim.t_s + 1e-9 < self._next_s:
            return
        self._next_s += self.period_s
        s = sim.vehicle.state
        t = sim.t_s
        self.pool.request(t, s.pos_m.copy(), np.asarray(s.q, float))
        got = self.pool.frame(30.0)
        if got is None:
            return
        t0 = time.perf_counter()
        tf = self.tracker.process(Frame(self._seq, got[0], to_grey(got[1])))
        self._seq += 1
        state = self.vio.add_frame(tf)
        self.latencies_s.append(time.perf_counter() - t0)
        if state is None or state.tracking == "lost":
            return  # nothing rather than a wrong estimate: the FC's vision-lost failsafe acts
        self.errors_m.append(float(np.linalg.norm(state.pos - s.pos_m)))
        roll, pitch, yaw = (float(v) for v in quat_to_euler(state.q))
        cov = [float("nan")] * 21
        cov[0] = cov[6] = cov[11] = 0.01  # x, y, z variance [m^2]
        mav = sim.mav
        msg = mav.MAVLink_vision_position_estimate_message(
            int(got[0] * 1e6), *map(float, state.pos), roll, pitch, yaw, cov,
            state.reset_counter % 256)
        sim.send_at(msg, sim.t_us + int(self.latency_s * 1e6))
        self.sent += 1
        if self.navigator is not None and tf.keyframe:
            self.navigator.grid.mark_free(state.pos[0], state.pos[1], VEHICLE_RADIUS_M)
            new_ids = set(tf.ids.tolist()) - self._mapped
            pts, ids = self.vio.landmarks_with_ids(new_ids, min_obs=MAP_MIN_OBS)
            self._mapped |= set(ids)
            if len(pts):
                cam = state.pos + quat_to_rot(state.q) @ self.calib.t_body_cam
                self.navigator.update_map(pts, tuple(cam))

    def close(self) -> None:
        """Stop the render worker."""
        self.pool.close()
