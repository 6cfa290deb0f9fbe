"""Vision-only baseline for ``veg bench vio``: monocular frame-to-frame visual odometry, no
IMU, so that the bench shows what the inertial part of the VIO buys.

The textbook pipeline (Scaramuzza & Fraundorfer, "Visual Odometry Part I", IEEE RAM 2011,
Algorithm 2), on the same front end as the VIO (the same KLT tracks and keyframes):

1. Between consecutive keyframes k-1 and k: the essential matrix of the common tracks with
   RANSAC (Nister's 5-point solver, ``cv2.findEssentialMat``, USAC's accurate variant) and
   the relative pose (``cv2.recoverPose``: x_k = R x_{k-1} + t, |t| = 1, the cheirality
   check picks R, t).
2. Relative scale: the tracks are triangulated in both the previous pair and this one; the
   median ratio of their distances from camera k-1 carries the previous pair's scale over
   (monocular scale is unobservable: the first pair's baseline is the unit).
3. The trajectory is the product of the relative poses.

A pair with too little parallax to fix a translation direction (hover, pure rotation) is
not used: the reference keyframe is kept until the tracks have moved ``min_parallax_px``, and
the camera is held where it was (a vision-only method cannot tell slow motion from none).
Fewer than ``min_inliers`` common tracks or RANSAC inliers is a tracking loss (fast turns):
the pose is kept and a new scale chain starts at the last step's length, i.e. constant speed
is assumed across the gap (counted in ``losses``).

Poses are those of the camera (world <- camera, world = the first keyframe's camera frame):
score them against the ground-truth camera poses after a Sim3 alignment.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from companion.vio.frontend import TrackedFrame

MAX_DEPTH_BASELINES = 1e4  # points further than this (in baselines) count as at infinity


@dataclass
class VoTrajectory:
    """Keyframe camera poses of the visual odometry, up to an unknown scale."""

    t_s: list[float] = field(default_factory=list)
    pos: list[np.ndarray] = field(default_factory=list)  # camera centre, world (first camera)
    rot: list[np.ndarray] = field(default_factory=list)  # world <- camera rotation (3 x 3)


class FrameToFrameVO:
    """Monocular visual odometry on the front end's keyframes (see the module notes)."""

    def __init__(self, min_parallax_px: float = 10.0, min_inliers: int = 8,
                 ransac_px: float = 1.0, focal_px: float = 500.0) -> None:
        self.min_parallax_px = min_parallax_px
        self.min_inliers = min_inliers
        self.ransac_thr = ransac_px / focal_px  # in normalised image coordinates
        self.traj = VoTrajectory()
        self.losses = 0
        self._ref: TrackedFrame | None = None
        self._r_wc = np.eye(3)
        self._c_w = np.zeros(3)
        self._points: dict[int, np.ndarray] = {}  # id -> point in the reference camera frame

    def _emit(self, t_s: float) -> None:
        self.traj.t_s.append(t_s)
        self.traj.pos.append(self._c_w.copy())
        self.traj.rot.append(self._r_wc.copy())

    def process(self, tf: TrackedFrame) -> None:
        """Take one front-end frame (non-keyframes are ignored)."""
        import cv2

        if not tf.keyframe:
            return
        if self._ref is None:
            self._ref = tf
            self._emit(tf.t_s)
            return
        ref = self._ref
        _, i0, i1 = np.intersect1d(ref.ids, tf.ids, assume_unique=True, return_indices=True)
        if len(i0) < self.min_inliers:
            self._lost(tf)
            return
        n0, n1 = ref.norm[i0].astype(np.float64), tf.norm[i1].astype(np.float64)
        flow_px = np.median(np.linalg.norm(ref.px[i0] - tf.px[i1], axis=1))
        if flow_px < self.min_parallax_px:
            self._emit(tf.t_s)  # no translation direction from this little parallax
            return
        # USAC_ACCURATE (local optimisation + a final fit on all inliers): plain RANSAC's
        # minimal-sample model was 5-15 deg off in translation direction at 0.3 px noise
        e, inl = cv2.findEssentialMat(n0, n1, np.eye(3), method=cv2.USAC_ACCURATE,
                                      prob=0.999, threshold=self.ransac_thr)
        if e is None or e.shape != (3, 3) or inl is None or int(inl.sum()) < self.min_inliers:
            self._lost(tf)
            return
        # the cheirality check triangulates in units of the baseline: its default far limit
        # (50 baselines) drops every point of a short keyframe pair, hence MAX_DEPTH
        n_ok, r, t, mask, xh = cv2.recoverPose(e, n0, n1, np.eye(3),
                                               distanceThresh=MAX_DEPTH_BASELINES,
                                               mask=inl.copy())
        keep = mask.ravel() > 0
        if n_ok < self.min_inliers:
            self._lost(tf)
            return
        t = t.ravel()
        x_ref = (xh[:3, keep] / xh[3, keep]).T  # in the reference camera, unit baseline
        ids = ref.ids[i0][keep]
        scale = self._relative_scale(ids, x_ref)
        t_s = scale * t
        # x_k = R x_{k-1} + t  =>  camera k in the reference frame: R_ref<-k = R^T, c = -R^T t
        self._c_w = self._c_w + self._r_wc @ (-r.T @ t_s)
        self._r_wc = self._r_wc @ r.T
        # this pair's points, at the trajectory's scale, in the new reference (camera k)
        x_k = (r @ (scale * x_ref).T).T + t_s
        self._points = {int(i): x for i, x, z in zip(ids, x_k, x_ref[:, 2], strict=True)
                        if z > 0}
        self._ref = tf
        self._emit(tf.t_s)

    def _relative_scale(self, ids: np.ndarray, x_ref_unit: np.ndarray) -> float:
        """Scale of this pair's unit baseline from the points the previous pair triangulated
        (their distances from the reference camera, median ratio); 1 to start a chain."""
        if not self._points:  # a new chain: the first pair's unit, or after a loss the
            return self._last_step_m()  # last step's length (constant speed) for continuity
        ratios = [np.linalg.norm(self._points[int(i)]) / np.linalg.norm(x)
                  for i, x in zip(ids, x_ref_unit, strict=True)
                  if int(i) in self._points and x[2] > 0 and np.linalg.norm(x) > 1e-9]
        if len(ratios) < 5:
            return self._last_step_m()
        return float(np.median(ratios))

    def _last_step_m(self) -> float:
        if len(self.traj.pos) < 2:
            return 1.0  # the first pair: its baseline is the unit of the whole trajectory
        return max(float(np.linalg.norm(self.traj.pos[-1] - self.traj.pos[-2])), 1e-3)

    def _lost(self, tf: TrackedFrame) -> None:
        self.losses += 1
        self._points = {}
        self._ref = tf
        self._emit(tf.t_s)
