"""The VIO estimator: front end, back end and relocalisation on one thread, frames and IMU
samples in (FC time), one output per frame out.

Relocalisation (companion.vio.relocalisation) is driven here. While tracking is "ok", every
keyframe goes into the keyframe database with the landmarks it sees (those seen in at least
``DB_MIN_OBS`` keyframes: refined enough to be a map). When tracking turns "degraded" or
"lost" the estimate is suspect: the IMU carried it and it drifted. From then on keyframes
query the database (at most every ``QUERY_PERIOD_S``), until a place is recognised or
tracking has been "ok" again for ``SUSPECT_AFTER_OK_S`` (the new landmarks are then
triangulated from the drifted poses: the estimate is consistent again, only offset, and a
later match would still move it). A pose found farther from the estimate than the IMU can
have drifted in the time it was suspect (``GATE_BASE_M`` plus an unmodelled
``GATE_ACCEL_M_S2``) is refused: look-alike places (the maze's repeated walls) match too.
When a place is recognised, its map points seen again go into the smoother as landmarks with
priors at their stored positions (``VioBackend.attach_map``): weighed against the IMU, they
pull the estimate back onto the map as far as they support it (after a failed update,
"lost", the back end has already restarted from its last good state with a new
reset_counter: the map points anchor the new window to the old map). A PnP pose from a few
distant points is itself off by decimetres (0.2-0.4 m in the hall, measured against the
truth), so taking it whole would often make a good IMU estimate worse. Only when the
estimate is ``RELOC_RESET_M`` or more from the pose found (it drifted beyond what fusing
could pull back in one step), with ``RESET_MIN_INLIERS`` points behind the pose and the next
query agreeing, does the back end restart at the pose found, with a new reset_counter and
the matched map points as landmarks. (The FC takes a reset's position whole and shifts its
setpoints by the jump so that the vehicle does not move, DESIGN.md section 4; the executor's
next target, in map coordinates, then puts it right.)

The database work of a keyframe (insert, or query) runs after its pose has gone out
(``idle``, between frames): a query takes ~35 ms, and on the frame's path it made the
95th percentile of the pose latency 61 ms on the recorded 1 m/s maze flight (40 ms after).
A place found is reported with the next frame, whose state carries it.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.vio.sources import Frame, to_grey

MAP_MIN_OBS = 3  # landmarks seen in this many keyframes go to the map (with a depth that
# MAP_DEPTH_SIGMA_M fixes: that rule, not this count, keeps the poorly triangulated points,
# which put walls in the corridors, out). 5 kept the walls beside the flight line out: a wall
# passed at 0.4 m leaves the view within a few keyframes, and in maze seed 12 (veg bench maze
# --nav vio) one stayed all unknown cells and the path hugged it into a collision
MAP_DEPTH_SIGMA_M = 0.15  # ... and only those whose depth the baseline of their views fixes
# within 1.5 cells (VioBackend._depth_sigma_m): a point ahead along the flight has none
MAP_RAY_SIGMA_PX = 1.0  # the angular noise of one ray for that figure (KLT, rendering)
MAP_FREE_SIGMAS = 2.0  # the others' rays are free space up to this many sigmas short of them
MAP_FREE_MIN_M = 0.3  # (when that leaves this much of the ray)
DB_MIN_OBS = 3  # landmarks seen in this many keyframes go to the relocalisation database
SUSPECT_AFTER_OK_S = 3.0  # an estimate stays suspect this long after tracking is ok again
QUERY_PERIOD_S = 0.6  # at most one database query this often (a query costs ~35 ms at
# 640 x 480; querying every keyframe of a long degraded stretch added 19 ms to every frame,
# every 0.3 s 2 ms more than every 0.6 s, with the same relocalisations and ATE on recorded
# maze and hall flights)
RELOC_RESET_M = 1.0  # a pose found this far from the estimate resets it (nearer: fused)
RESET_MIN_INLIERS = 30  # ... if this many points support it and the next query agrees
CONFIRM_M = 0.3  # (its jump within this of the first's, plus CONFIRM_DRIFT_M_S for the
CONFIRM_DRIFT_M_S = 1.0  # time between: the estimate drifts on): a reset to a false match is
# the one thing relocalisation must not do
GATE_BASE_M = 0.5  # a pose found farther from the estimate than the IMU can have drifted
GATE_ACCEL_M_S2 = 0.5  # (this much plus an unmodelled 0.5 m/s^2 over the time suspect) is
# refused: the maze's walls repeat, and one look-alike gave 36 inliers 4.9 m away


@dataclass
class RelocEvent:
    """One relocalisation attempt that found a place."""

    t_s: float
    jump_m: float  # from the estimate to the pose found
    inliers: int
    keyframe_t_s: float  # when the place was seen before
    applied: bool  # the estimate was reset to it (else its map points were fused)
    residual_m: float  # from the pose found to the estimate after the reset or fusion


@dataclass
class VioOutput:
    """One estimate and what came with it."""

    state: Any  # companion.vio.backend.VioState (FC time)
    latency_s: float  # front + back end time for its frame
    map_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # new, world NED
    map_point_obs: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))  # the
    # keyframes each was seen in so far (>= MAP_MIN_OBS)
    free_points: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # ends of rays
    # that are free space (landmarks too uncertain in depth for the map), world NED
    camera_ned: np.ndarray | None = None  # camera centre at a keyframe (rays for the map)
    relocalised: RelocEvent | None = None  # a place recognised in this frame


class VioEstimator:
    """Front end + back end (+ relocalisation) on one thread; frames and IMU in FC time.

    Parameters
    ----------
    calib
        Camera calibration.
    config
        Back-end settings (companion.vio.backend.VioConfig).
    origin_ned, origin_yaw_rad
        Where the vehicle starts (home) and its heading.
    map_points
        Hand new well-observed landmarks out with each keyframe (for the map), and the
        free rays of those too uncertain in depth for it.
    relocalise
        Keep a keyframe database and relocalise against it (see the module notes).
    """

    def __init__(self, calib, config=None, origin_ned=(0.0, 0.0, 0.0),
                 origin_yaw_rad: float = 0.0, map_points: bool = False,
                 relocalise: bool = True) -> None:
        from companion.vio.backend import VioBackend
        from companion.vio.frontend import FeatureTracker
        from companion.vio.offline import tracker_config_for
        from companion.vio.relocalisation import KeyframeDatabase

        self.calib = calib
        self.backend = VioBackend(calib, config, origin_ned=tuple(origin_ned),
                                  origin_yaw_rad=origin_yaw_rad)
        self.tracker = FeatureTracker(calib, tracker_config_for(calib.width))
        self.database = KeyframeDatabase(calib) if relocalise else None
        self.map_points = map_points
        self._mapped: set[int] = set()  # landmarks already handed to the map (once each)
        self._carved: set[int] = set()  # landmarks whose ray went to the map as free space
        self._keyframes = 0
        self._suspect_since: float | None = None
        self._ok_since: float | None = None
        self.reloc_events: list[RelocEvent] = []
        self.reloc_queries = 0
        self.reloc_rejected = 0  # poses found beyond the drift gate (look-alike places)
        self._pending_jump: tuple[float, np.ndarray] | None = None  # a reset waiting for
        # confirmation: when, and the jump
        self._last_query_s = -np.inf
        self.reloc_ms = 0.0  # total time in database queries and inserts
        self._pending: tuple | None = None  # (frame, image, state): a keyframe's database
        # work, left for idle()
        self._event: RelocEvent | None = None  # a place found, for the next output

    @property
    def relocalisations(self) -> int:
        """Places recognised and used (fused or reset to)."""
        return len(self.reloc_events)

    @property
    def reloc_resets(self) -> int:
        """Restarts at a pose found in the database (each a new reset_counter)."""
        return sum(1 for e in self.reloc_events if e.applied)

    def add_imu(self, t_s: float, gyro, accel) -> None:
        """One IMU sample (FC time)."""
        self.idle()  # the last keyframe's database work acts on the state at its frame
        self.backend.add_imu(t_s, gyro, accel)

    def frame(self, frame: Frame) -> VioOutput | None:
        """Process one frame (FC time); None before VIO has started. A keyframe's database
        work (insert or query) is left for :meth:`idle`, after its pose has gone out (or
        done first thing in the next call)."""
        from scipy.spatial.transform import Rotation

        self.idle()
        t0 = time.perf_counter()
        grey = to_grey(frame.image)
        tf = self.tracker.process(Frame(frame.seq, frame.t_s, grey))
        state = self.backend.add_frame(tf)
        if state is None:
            return None
        event, self._event = self._event, None  # found after the last keyframe went out
        if tf.keyframe:
            self._keyframes += 1
            if self.database is not None:
                self._pending = (tf, grey, state)
        out = VioOutput(state, time.perf_counter() - t0, relocalised=event)
        if self.map_points and tf.keyframe and state.tracking != "lost":
            new_ids = set(tf.ids.tolist()) - self._mapped
            pts, ids = self.backend.landmarks_with_ids(new_ids, min_obs=MAP_MIN_OBS)
            r_wb = Rotation.from_quat(state.q, scalar_first=True)
            out.camera_ned = cam = state.pos + r_wb.apply(self.calib.t_body_cam)
            sigma = self.backend.depth_sigmas_m(ids, pts, MAP_RAY_SIGMA_PX)
            good = sigma <= MAP_DEPTH_SIGMA_M
            tids = np.asarray(ids, dtype=np.int64)
            self._mapped |= set(tids[good].tolist())
            out.map_points = pts[good]
            out.map_point_obs = self.backend.observations(tids[good].tolist())
            out.free_points = self._free_ray_ends(cam, pts[~good], sigma[~good],
                                                  tids[~good].tolist())
        return out

    def idle(self) -> None:
        """The database work of the last keyframe, if any: an insert, or a query while the
        estimate is suspect (module notes), done once its pose has gone out, between frames
        (ORB-SLAM and VINS-Mono recognise places off the tracking path too). A place found
        changes the estimate now and is reported with the next frame's output, whose state
        carries it; the keyframe's own output keeps the state sent."""
        if self._pending is None:
            return
        tf, grey, state = self._pending
        self._pending = None
        _, event = self._relocalisation(tf, grey, state)
        if event is not None:
            self._event = event

    def _free_ray_ends(self, cam: np.ndarray, pts: np.ndarray, sigma: np.ndarray,
                       tids: list[int]) -> np.ndarray:
        """Where the rays to landmarks whose depth is not known well enough for the map
        stop being free: ``MAP_FREE_SIGMAS`` sigmas short of the point, once per landmark
        (it may go to the map later, when its baseline has grown). Their rays are most of
        the free-space evidence down a corridor: without them the map kept stray hits
        that closed passages (``veg bench maze --nav vio``)."""
        ends = []
        for p, s, t in zip(pts, sigma, tids, strict=True):
            if t in self._carved:
                continue
            self._carved.add(t)
            v = p - cam
            d = float(np.linalg.norm(v))
            keep = d - MAP_FREE_SIGMAS * float(s)
            if math.isfinite(keep) and keep > MAP_FREE_MIN_M:
                ends.append(cam + v * (keep / d))
        return np.asarray(ends, dtype=float).reshape(-1, 3)

    def _gate_m(self, t_s: float) -> float:
        """How far the estimate may have drifted since it became suspect [m]."""
        dt = t_s - (self._suspect_since if self._suspect_since is not None else t_s)
        return GATE_BASE_M + 0.5 * GATE_ACCEL_M_S2 * dt * dt

    def _use(self, tf, state, found) -> tuple[Any, RelocEvent | None]:
        """Fuse a pose found in the database, reset to it, or refuse it (module notes)."""
        jump_vec = found.pos_ned_m - state.pos
        jump = float(np.linalg.norm(jump_vec))
        if jump > self._gate_m(tf.t_s):
            self.reloc_rejected += 1  # farther than the IMU can have drifted: a look-alike
            return state, None
        if jump > RELOC_RESET_M:
            pending, self._pending_jump = self._pending_jump, None
            if found.inliers < RESET_MIN_INLIERS:
                return state, None
            # the next query agrees if the jump changed by what the IMU can have drifted
            # in between: the pose found moved as the estimate did
            if pending is None or np.linalg.norm(jump_vec - pending[1]) > (
                    CONFIRM_M + CONFIRM_DRIFT_M_S * (tf.t_s - pending[0])):
                self._pending_jump = (tf.t_s, jump_vec)  # wait for the next query to agree
                return state, None
            state = self.backend.relocalise(tf, found.r_world_body, found.pos_ned_m,
                                            found.seeds, sent=True)
            applied = True
        else:  # the map points weighed against the IMU in the smoother
            state = self.backend.attach_map(tf, found.seeds, sent=True)
            applied = False
        event = RelocEvent(tf.t_s, jump, found.inliers, found.keyframe_t_s, applied,
                           float(np.linalg.norm(state.pos - found.pos_ned_m)))
        self.reloc_events.append(event)
        self._suspect_since = self._ok_since = self._pending_jump = None
        return state, event

    def _relocalisation(self, tf, grey: np.ndarray, state) -> tuple[Any, RelocEvent | None]:
        """Database insert or query for a keyframe (see the module notes)."""
        from scipy.spatial.transform import Rotation

        t0 = time.perf_counter()
        t_s = tf.t_s
        if state.tracking in ("degraded", "lost"):
            if self._suspect_since is None:
                self._suspect_since = t_s
            self._ok_since = None
        elif state.tracking == "ok" and self._suspect_since is not None:
            self._ok_since = t_s if self._ok_since is None else self._ok_since
            if t_s - self._ok_since > SUSPECT_AFTER_OK_S:  # carry on from here
                self._suspect_since = self._ok_since = self._pending_jump = None
        event = None
        if self._suspect_since is not None:
            if len(self.database) and t_s - self._last_query_s >= QUERY_PERIOD_S:
                self._last_query_s = t_s
                self.reloc_queries += 1
                r_wb = Rotation.from_quat(state.q, scalar_first=True).as_matrix()
                found = self.database.query(grey, tf.px, tf.ids, r_wb)
                if found is not None:
                    state, event = self._use(tf, state, found)
        elif state.tracking == "ok":
            pts, tids = self.backend.landmarks_with_ids(set(tf.ids.tolist()), min_obs=DB_MIN_OBS)
            if len(tids) >= self.database.cfg.min_inliers:
                where = {int(t): i for i, t in enumerate(tf.ids)}
                px = tf.px[[where[t] for t in tids]]
                self.database.add(self._keyframes, t_s, grey, px, tids, pts, state.pos)
        self.reloc_ms += (time.perf_counter() - t0) * 1e3
        return state, event
