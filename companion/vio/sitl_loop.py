"""VIO in the SITL loop: the companion's VIO component (companion.vio.component) on the
simulator's camera, in lockstep. Used by companion.vio.closed_loop (``veg bench vio``),
``veg demo --nav vio`` and ``veg bench maze --nav vio``.

Status (this 2-core VM, 320 x 240; figures and commits in the README, "veg demo" and
"Mapping and planning"): ``veg bench maze --nav vio`` 15/20 mazes to the goal with no contact;
``veg demo --nav vio`` flies the maze survey on seeds 0-4 (commit 9323388; seed 5 strikes
a wall); the hall and the field do not reliably finish. The map
needs two hits per wall (``OccupancyGrid(occupied_logodds=1.2)``) and takes only landmarks
seen in 3 keyframes whose depth their views fix (companion.vio.estimator MAP_MIN_OBS,
MAP_DEPTH_SIGMA_M; the others' rays are free space), else a stray VIO point closes a
corridor or pushes the path into a wall.

Camera frames rendered at the true pose, the FC's HIGHRES_IMU in,
VISION_POSITION_ESTIMATE out to the FC, VIO landmarks out to the map. No ground truth
reaches the FC or the planner; the simulator's truth is only used to render the camera.

A ``Lockstep.ticks_hook``: each tick it hands the FC's new HIGHRES_IMU messages to the
component; at each camera period it renders a frame (blocking on the render worker: the
simulation waits, it is lockstep) for the component's ``grab``. The component runs the
front and back end inline (companion.vio.component.InlineVio) and its estimates are queued
for the FC ``latency_s`` later (a fixed figure, so that runs are repeatable; the FC
compensates measurement latency with its position history; the time VIO really took here is
recorded in ``latencies_s``). Estimates carry the frame's time on the FC clock (in SITL the
two clocks are one; on the vehicle TIMESYNC converts), the covariance of the tracking state
and the reset_counter; none is sent while VIO is lost. The vehicle starts from a known
pose (the home point), which VIO takes as its origin, so that mission coordinates mean the
same to VIO, the executor and the map.
"""

from __future__ import annotations

import numpy as np

from companion.mapping.navigator import VEHICLE_RADIUS_M
from companion.vio.backend import VioConfig
from companion.vio.calibration import CameraCalibration
from companion.vio.component import InlineVio, VioComponent, VioOutput, VioOutputSettings
from companion.vio.sources import Frame
from sitl.rigid_body import quat_to_euler

#: a map built from VIO's landmarks needs two hits per wall: they are noisier than the SITL
#: ground-truth landmarks, and one stray point closed the maze's long corridor
VIO_OCCUPIED_LOGODDS = 1.2
#: a navigator on a VIO map creeps into unseen space at this speed [m/s]: a monocular map
#: grows only while the camera translates, so waiting to see first can wait for ever
VIO_CREEP_M_S = 0.2


#: walls of at most this many hits are doubted (looked at again) when no other way is left
VIO_DOUBT_HITS = 3

#: unseen cells this near a wall count as wall for the preferred clearance (Navigator
#: ``unseen_wall_m``)
VIO_UNSEEN_WALL_M = 0.5


def vio_navigator_options() -> dict:
    """Navigator settings for a map from VIO's landmarks: creep into unseen space at
    VIO_CREEP_M_S, turn the camera toward unseen cells beside the path ahead (Navigator
    ``gaze_unseen``: the wall ends a forward camera passes without parallax), and doubt walls
    of at most VIO_DOUBT_HITS hits when nothing else leaves a way (``doubt_hits``: a landmark
    on a wall's end, seen against the wall behind it, is placed beyond the end and closed
    the way round it in ``veg bench maze --nav vio`` seeds 13 and 17), and keep the
    preferred clearance from unseen cells within VIO_UNSEEN_WALL_M of a wall (``unseen_wall_m``:
    the wall's unmapped end)."""
    return {"creep_m_s": VIO_CREEP_M_S, "gaze_unseen": True, "doubt_hits": VIO_DOUBT_HITS,
            "unseen_wall_m": VIO_UNSEEN_WALL_M}


def obstacle_detector():
    """Veg's shipped detector, filtered to the classes that are obstacles in the map
    (companion.mapping.objects.FOOTPRINT_RADIUS_M), for SitlVio's ``detector``."""
    from companion.mapping.objects import FOOTPRINT_RADIUS_M
    from companion.vision.detector import DEFAULT_MODEL, Detector, DetectorConfig

    return Detector.load(DEFAULT_MODEL, cfg=DetectorConfig(classes=tuple(FOOTPRINT_RADIUS_M)))


def vio_grid(grid):
    """An empty occupancy grid like ``grid`` for VIO's landmarks (two hits per wall)."""
    from companion.mapping.grid import OccupancyGrid

    return OccupancyGrid(grid.spec, occupied_logodds=VIO_OCCUPIED_LOGODDS)


def wait_vio_position(sim, timeout_s: float = 10.0) -> bool:
    """Step until the FC's attitude has settled and it holds a fresh VIO position."""
    return sim.run_until(lambda: bool(sim.fw.debug().att_ok)
                         and bool(sim.fw.debug().vision_ok), timeout_s)


class SitlVio:
    """Runs the VIO component on the simulator's camera and IMU (see the module notes)."""

    def __init__(self, sim, world: str, seed: int, width: int = 320, height: int = 240,
                 config: VioConfig | None = None, navigator=None, workers: int = 1,
                 latency_s: float = 0.05, settings: VioOutputSettings | None = None,
                 relocalise: bool = True, detector=None, detect_hz: float = 5.0) -> None:
        """``detector`` (companion.vision.detector.Detector, with a navigator): the people
        and cars it sees, placed on VIO's pose, are obstacles in the navigator's map at
        ``detect_hz`` (companion.mapping.objects)."""
        from sitl.camera import CameraModel, CameraPool

        self.sim = sim
        self.model = CameraModel(width, height)
        self.calib = CameraCalibration.model_validate(self.model.calibration())
        s = sim.vehicle.state
        yaw0 = float(quat_to_euler(s.q)[2])
        self.processor = InlineVio(self.calib, config, origin_ned=tuple(s.pos_m),
                                   origin_yaw_rad=yaw0, map_points=navigator is not None,
                                   relocalise=relocalise)
        self.component = VioComponent(self._grab, self.processor,
                                      fc_time_us=lambda t_s: round(t_s * 1e6),
                                      settings=settings, on_output=self._on_output)
        self.pool = CameraPool(world, seed, self.model, workers=workers)
        self.navigator = navigator
        self.period_s = 1.0 / self.model.fps
        self.latency_s = latency_s
        self._next_s = 0.0
        self._seen = 0
        self._seq = 0
        self._frame: Frame | None = None
        self.latencies_s: list[float] = []
        self.errors_m: list[float] = []  # VIO vs truth at each output (for the record)
        self.error_times_s: list[float] = []
        self.statustexts: list[str] = []
        self.camera_black = False  # the lens covered: black frames (a test of recovery)
        self.detector = detector
        self.detect_period_s = 1.0 / detect_hz
        self._next_detect_s = 0.0
        self._image: np.ndarray | None = None  # the last frame's RGB image
        self.objects_marked = 0  # object sightings put in the map

    @property
    def vio(self):
        """The back end (states, landmarks, reset_counter)."""
        return self.processor.backend

    @property
    def relocalisations(self) -> int:
        """Places recognised in VIO's keyframe database."""
        return self.processor.estimator.relocalisations

    @property
    def sent(self) -> int:
        """Estimates sent to the FC."""
        return self.component.sent

    def _grab(self) -> Frame | None:
        frame, self._frame = self._frame, None
        return frame

    def _on_output(self, o: VioOutput) -> None:
        self.latencies_s.append(o.latency_s)
        if o.state.tracking != "lost":
            self.errors_m.append(float(np.linalg.norm(o.state.pos - self.sim.vehicle.state.pos_m)))
            self.error_times_s.append(self.sim.t_s)
        if self.navigator is not None and o.camera_ned is not None:
            self.navigator.grid.mark_free(o.state.pos[0], o.state.pos[1], VEHICLE_RADIUS_M)
            if len(o.map_points) or len(o.free_points):
                self.navigator.update_map(o.map_points, tuple(o.camera_ned), o.free_points)
        if self.detector is not None and self.navigator is not None and \
                o.state.tracking != "lost" and self._image is not None and \
                self.sim.t_s >= self._next_detect_s:
            self._next_detect_s = self.sim.t_s + self.detect_period_s
            self._mark_objects(o.state)

    def _mark_objects(self, state) -> None:
        """The detector on the last frame; its people and cars, placed from the camera pose
        VIO estimates (not the truth), into the navigator's map."""
        from companion.mapping.objects import mark_seen_objects
        from sitl.camera import camera_pose_ned

        cam, r_ned_cam = camera_pose_ned(np.asarray(state.pos, float),
                                         np.asarray(state.q, float))
        self.objects_marked += mark_seen_objects(
            self.navigator, self.detector, np.ascontiguousarray(self._image[:, :, ::-1]),
            self.model.K, r_ned_cam, cam)

    def __call__(self, sim) -> None:
        inbox = sim.messages[self._seen:]
        self._seen = len(sim.messages)
        if sim.t_s + 1e-9 >= self._next_s:
            self._next_s += self.period_s
            s = sim.vehicle.state
            self.pool.request(sim.t_s, s.pos_m.copy(), np.asarray(s.q, float))
            got = self.pool.frame(30.0)
            if got is not None:
                img = np.zeros_like(got[1]) if self.camera_black else got[1]
                self._frame = Frame(self._seq, got[0], img)
                self._image = img
                self._seq += 1
        for msg in self.component.step(sim.t_s, inbox):
            if msg.get_type() == "VISION_POSITION_ESTIMATE":
                sim.send_at(msg, sim.t_us + int(self.latency_s * 1e6))
            elif msg.get_type() == "STATUSTEXT":
                self.statustexts.append(msg.text)

    def close(self) -> None:
        """Stop the render worker."""
        self.pool.close()
