"""Multi-object tracking of detections (stable ids) and their position on the ground.

Tracker: SORT (Bewley et al. 2016). Each track is a constant-velocity Kalman filter
(filterpy) on the box [cx, cy, area, aspect] with the velocities of the first three;
every frame the tracks are predicted, matched to the new detections of the same class by
IoU (Hungarian assignment, ``scipy.optimize.linear_sum_assignment``, IoU >= ``iou_min``),
updated; unmatched detections start tracks, tracks unseen for ``max_age`` frames end. A
track's id is reported once it has ``min_hits`` matches (a one-frame false positive gets
none: id 0, "untracked", in VEG_DETECTION).

Ground position: the pixel at the bottom centre of the box (where a standing person or a
car meets the ground) is back-projected through the camera model (K, the camera's pose
in NED) and the ray intersected with the ground plane ``down = ground_d_m``. Objects that
do not stand on the ground (a phone on a table) come out displaced along the ray; a ray
that does not reach the ground within ``max_range_m`` gives NaN.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from companion.vision.detector import Detection
from companion.vision.evaluate import iou


def _z(box) -> np.ndarray:
    x1, y1, x2, y2 = box
    w, h = max(x2 - x1, 1e-3), max(y2 - y1, 1e-3)
    return np.array([(x1 + x2) / 2, (y1 + y2) / 2, w * h, w / h])


def _box(x) -> tuple[float, float, float, float]:
    cx, cy, s, r = (float(v) for v in x[:4])
    s, r = max(s, 1e-6), max(r, 1e-6)
    w = np.sqrt(s * r)
    h = s / w
    return cx - w / 2, cy - h / 2, cx + w / 2, cy + h / 2


class _Track:
    def __init__(self, det: Detection, track_id: int) -> None:
        kf = KalmanFilter(dim_x=7, dim_z=4)
        kf.F = np.eye(7)
        kf.F[0, 4] = kf.F[1, 5] = kf.F[2, 6] = 1.0  # constant velocity, one frame per step
        kf.H = np.eye(4, 7)
        kf.R[2:, 2:] *= 10.0
        kf.P[4:, 4:] *= 1000.0  # velocities unknown at birth
        kf.P *= 10.0
        kf.Q[-1, -1] *= 0.01
        kf.Q[4:, 4:] *= 0.01
        kf.x[:4, 0] = _z(det.box)
        self.kf = kf
        self.id = track_id
        self.cls = det.cls
        self.hits = 1
        self.misses = 0
        self.last = det

    def predict(self) -> tuple[float, float, float, float]:
        if self.kf.x[2, 0] + self.kf.x[6, 0] <= 0:
            self.kf.x[6, 0] = 0.0  # an area cannot go negative
        self.kf.predict()
        return _box(self.kf.x[:, 0])

    def update(self, det: Detection) -> None:
        self.kf.update(_z(det.box))
        self.hits += 1
        self.misses = 0
        self.last = det


@dataclass
class TrackedDetection:
    """A detection with its track id (0 until the track is confirmed)."""

    det: Detection
    track_id: int


@dataclass
class Tracker:
    """SORT over the frames of one camera (see the module docstring)."""

    iou_min: float = 0.3
    max_age: int = 5
    min_hits: int = 2
    _tracks: list[_Track] = field(default_factory=list)
    _next_id: int = 1

    def update(self, detections: list[Detection]) -> list[TrackedDetection]:
        """Match one frame's detections to the tracks; returns them with track ids."""
        predicted = [t.predict() for t in self._tracks]
        out: list[TrackedDetection] = []
        matched_t: set[int] = set()
        matched_d: set[int] = set()
        if self._tracks and detections:
            cost = np.ones((len(detections), len(self._tracks)))
            for i, d in enumerate(detections):
                for j, (t, p) in enumerate(zip(self._tracks, predicted, strict=True)):
                    if t.cls == d.cls:
                        cost[i, j] = 1.0 - iou(d.box, p)
            rows, cols = linear_sum_assignment(cost)
            for i, j in zip(rows, cols, strict=True):
                if 1.0 - cost[i, j] >= self.iou_min:
                    self._tracks[j].update(detections[i])
                    matched_t.add(j)
                    matched_d.add(i)
        for j, t in enumerate(self._tracks):
            if j not in matched_t:
                t.misses += 1
        for i, d in enumerate(detections):
            if i in matched_d:
                t = next(t for t in self._tracks if t.last is d)
            else:
                t = _Track(d, self._next_id)
                self._next_id += 1
                self._tracks.append(t)
            out.append(TrackedDetection(d, t.id if t.hits >= self.min_hits else 0))
        self._tracks = [t for t in self._tracks if t.misses <= self.max_age]
        return out


def ground_position(box, k_matrix: np.ndarray, r_ned_cam: np.ndarray,
                    cam_ned: np.ndarray, ground_d_m: float = 0.0,
                    max_range_m: float = 60.0) -> np.ndarray:
    """NED point where the bottom centre of ``box`` meets the ground (NaN if it does not).

    ``r_ned_cam``: camera optical (x right, y down, z forward) -> NED rotation; ``cam_ned``:
    the camera's position (sitl.camera.camera_pose_ned gives both)."""
    x1, _, x2, y2 = box
    ray_cam = np.linalg.solve(k_matrix, np.array([(x1 + x2) / 2, y2, 1.0]))
    ray = r_ned_cam @ ray_cam
    if ray[2] <= 1e-6:
        return np.full(3, np.nan)  # at or above the horizon
    t = (ground_d_m - cam_ned[2]) / ray[2]
    p = cam_ned + t * ray
    if not (t > 0 and np.linalg.norm(p - cam_ned) <= max_range_m):
        return np.full(3, np.nan)
    return p
