"""VIO relocalisation: a keyframe database of binary descriptors with the map points they see,
place recognition by descriptor voting, and a camera pose from 2-D/3-D matches (PnP).

While VIO tracks well, each keyframe goes into the database with, for every landmark it
sees, an ORB descriptor (OpenCV's rBRIEF, Rublee et al., ICCV 2011) computed at the front
end's corner and the landmark's estimated world position. When tracking has been lost or
degraded (the IMU carried the estimate, so it drifted), the current keyframe is described the
same way and

1. matched against every descriptor in the database (Hamming distance, brute force:
   ``cv2.batchDistance`` with ``NORM_HAMMING`` and K=2, BFMatcher's search without a
   DMatch object per corner; Lowe's ratio test against the second best),
2. the keyframes that collect the most matches are the place candidates (voting, the idea of
   DBoW2's keyframe scoring without its vocabulary: the database of one flight is small
   enough to search exhaustively; a whole query is ~40 ms at 640 x 480 here),
3. for each candidate in turn, its matches give 2-D/3-D correspondences and
   ``cv2.solvePnPRansac`` (AP3P hypotheses: SQPnP's cost 35 ms a query) the camera pose,
   refined on the inliers with ``cv2.solvePnPRefineLM``; accepted with ``min_inliers``
   inliers at most ``ransac_px`` off, and only if its gravity direction agrees with the
   IMU's (roll and pitch are observable from the accelerometer and do not drift: a pose
   tilted more than ``max_tilt_deg`` from the estimate's is a false match).

The descriptors are upright (angle 0): the camera looks forward from a vehicle that flies
level, so views of a place differ in position and yaw, not in image rotation, and upright
BRIEF matches better than oriented ORB there. The database holds them at full resolution; a
query describes its corners on four pyramid levels (1 to 1.73 times smaller), so a place
seen again from up to 1.7 times nearer still matches (after a blackout in forward flight
the vehicle is nearer to what it saw last); seen from farther, it does not.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.vio.calibration import CameraCalibration

SCALE_FACTOR = 1.2  # between pyramid levels (ORB's default)


@dataclass(frozen=True)
class RelocConfig:
    """Relocalisation settings."""

    patch_px: int = 31  # ORB patch (and the border it needs)
    ratio: float = 0.8  # Lowe's ratio test
    max_hamming: int = 64  # of 256 bits
    candidates: int = 3  # place candidates tried per query
    min_inliers: int = 12  # PnP inliers to accept a pose
    ransac_px: float = 3.0
    max_tilt_deg: float = 10.0  # PnP gravity direction vs the IMU-held estimate's
    query_octaves: tuple[int, ...] = (0, 1, 2, 3)  # pyramid levels a query is described at
    query_corners: int = 600  # corners described in a query frame (besides the tracks)
    query_quality: float = 0.003
    query_min_distance_px: float = 3.0
    max_keyframes: int = 3000  # the oldest are dropped beyond this (~15 min at 3 kf/s)


@dataclass
class Relocalisation:
    """A pose found in the database."""

    r_world_body: np.ndarray  # (3, 3)
    pos_ned_m: np.ndarray  # body position, world NED
    keyframe_id: int  # the place recognised
    keyframe_t_s: float
    inliers: int
    reprojection_px: float  # RMS over the inliers after refinement
    seeds: list[tuple[int, np.ndarray, np.ndarray]] = field(default_factory=list)
    # (track id, or -1 for a corner that is not a track; pixel; world point) of each
    # inlier: the map points seen again


@dataclass
class _Keyframe:
    kf_id: int
    t_s: float
    pos_ned_m: np.ndarray
    landmarks: np.ndarray  # track ids of the landmarks it saw


class KeyframeDatabase:
    """Keyframes and the landmarks they saw, each landmark with one descriptor (its latest
    view) and its latest position estimate (see the module notes). One descriptor per
    landmark, not per observation: with a copy per keyframe the best and second-best match
    of a corner are the same landmark twice and the ratio test rejects nearly everything."""

    def __init__(self, calib: CameraCalibration, config: RelocConfig | None = None) -> None:
        import cv2

        self.calib = calib
        self.cfg = config or RelocConfig()
        self._orb = cv2.ORB_create(edgeThreshold=self.cfg.patch_px,
                                   patchSize=self.cfg.patch_px, scaleFactor=SCALE_FACTOR,
                                   nlevels=max(self.cfg.query_octaves) + 1)
        # the database's descriptors are on level 0 only: no pyramid to build for them
        self._orb_level0 = cv2.ORB_create(edgeThreshold=self.cfg.patch_px,
                                          patchSize=self.cfg.patch_px, nlevels=1)
        self._keyframes: dict[int, _Keyframe] = {}  # insertion order = age
        self._desc: dict[int, np.ndarray] = {}  # landmark id -> (32,) uint8
        self._point: dict[int, np.ndarray] = {}  # landmark id -> world NED [m]
        self._seen_by: dict[int, set[int]] = {}  # landmark id -> keyframe ids
        self._stacked: tuple[np.ndarray, np.ndarray] | None = None  # descriptors, ids

    def __len__(self) -> int:
        return len(self._keyframes)

    @property
    def landmarks(self) -> int:
        """Landmarks stored."""
        return len(self._desc)

    def describe(self, image: np.ndarray, px: np.ndarray,
                 octave: int = 0) -> tuple[np.ndarray, np.ndarray]:
        """Upright ORB descriptors at pixel positions, on pyramid level ``octave`` (the image
        scaled down by ``1.2 ** octave``): (indices into ``px`` that could be described,
        descriptors (k, 32))."""
        return self.describe_levels(image, px, (octave,))[0]

    def describe_levels(self, image: np.ndarray, px: np.ndarray,
                        octaves: tuple[int, ...]) -> list[tuple[np.ndarray, np.ndarray]]:
        """:meth:`describe` on each of ``octaves``, in one ORB call: it builds its image
        pyramid once (a call per level built it each time)."""
        import cv2
        from scipy.spatial import cKDTree

        px = np.asarray(px, np.float32).reshape(-1, 2)
        # KeyPoint_convert makes the keypoints in one call (one cv2.KeyPoint a corner cost
        # as much as the descriptors); its angle, -1 (none), gives the same descriptors as 0
        kps: list = []
        for octave in octaves:
            kps += cv2.KeyPoint_convert(px, float(self.cfg.patch_px) * SCALE_FACTOR ** octave,
                                        0.0, octave)
        orb = self._orb_level0 if tuple(octaves) == (0,) else self._orb
        kps, desc = orb.compute(image, kps)
        if desc is None or not kps:
            return [(np.zeros(0, dtype=int), np.zeros((0, 32), dtype=np.uint8))] * len(octaves)
        # compute drops the corners too near the border and keeps the others where they
        # were: which ones are left, from where they are
        idx = cKDTree(px).query(cv2.KeyPoint_convert(kps))[1].astype(int)
        if len(octaves) == 1:
            return [(idx, desc)]
        levels = np.array([k.octave for k in kps])
        return [(idx[levels == octave], desc[levels == octave]) for octave in octaves]

    def add(self, kf_id: int, t_s: float, image: np.ndarray, px: np.ndarray,
            landmark_ids: np.ndarray, points_ned_m: np.ndarray, pos_ned_m: np.ndarray) -> int:
        """Store a keyframe: its landmarks' pixels (n, 2), ids (n,) and world positions
        (n, 3), and where the vehicle was. Returns the number of landmarks described."""
        idx, desc = self.describe(image, px)
        if len(idx) == 0:
            return 0
        ids = np.asarray(landmark_ids, dtype=np.int64)[idx]
        pts = np.asarray(points_ned_m, float)[idx]
        for lid, d, pt in zip(ids.tolist(), desc, pts, strict=True):
            self._desc[lid], self._point[lid] = d, pt
            self._seen_by.setdefault(lid, set()).add(kf_id)
        self._keyframes[kf_id] = _Keyframe(kf_id, t_s, np.asarray(pos_ned_m, float).copy(), ids)
        while len(self._keyframes) > self.cfg.max_keyframes:
            old = self._keyframes.pop(next(iter(self._keyframes)))
            for lid in old.landmarks.tolist():
                self._seen_by[lid].discard(old.kf_id)
                if not self._seen_by[lid]:
                    del self._seen_by[lid], self._desc[lid], self._point[lid]
        self._stacked = None
        return len(idx)

    def _all(self) -> tuple[np.ndarray, np.ndarray]:
        if self._stacked is None:
            ids = np.fromiter(self._desc, dtype=np.int64, count=len(self._desc))
            self._stacked = (np.stack([self._desc[i] for i in ids.tolist()]), ids)
        return self._stacked

    def query(self, image: np.ndarray, px: np.ndarray, track_ids: np.ndarray,
              r_world_body_est: np.ndarray) -> Relocalisation | None:
        """Look for the place the frame shows; None when no candidate gives a pose.

        Parameters
        ----------
        image
            The frame (grey).
        px, track_ids
            The front end's corners in it (n, 2) and their track ids.
        r_world_body_est
            The current estimate's attitude (its gravity direction checks the PnP pose).
        """
        import cv2

        c = self.cfg
        if not self._keyframes:
            return None
        # the tracks and, between them, many more corners: a landmark was stored at its
        # KLT-tracked position and the front end's fresh corners (a sparse, spread-out set)
        # rarely fall on the same points again; a denser set does
        qpx, qtid = self._query_points(image, np.asarray(px, float).reshape(-1, 2),
                                       np.asarray(track_ids, dtype=np.int64))
        db_desc, db_ids = self._all()
        # each corner described at several scales: a place seen again from nearer looks
        # larger, and its stored level-0 patch matches the query's coarser level. Per corner
        # its best match over the scales, per landmark its best corner.
        best: dict[int, tuple[float, int]] = {}  # landmark -> (distance, query corner)
        for idx, desc in self.describe_levels(image, qpx, tuple(c.query_octaves)):
            if len(idx) == 0:
                continue
            # the two nearest (what BFMatcher.knnMatch(k=2) finds with it, as arrays: a
            # DMatch object per corner cost more than the search)
            dist, nearest = cv2.batchDistance(desc, db_desc, cv2.CV_32S,
                                              normType=cv2.NORM_HAMMING, K=2)
            d0, d1 = dist[:, 0].astype(float), dist[:, 1].astype(float)
            passed = (nearest[:, 0] >= 0) & (d0 <= c.max_hamming) & ~(
                (nearest[:, 1] >= 0) & (d0 >= c.ratio * d1))
            for q in np.flatnonzero(passed).tolist():
                lid, corner = int(db_ids[nearest[q, 0]]), int(idx[q])
                if lid not in best or d0[q] < best[lid][0]:
                    best[lid] = (float(d0[q]), corner)
        per_corner: dict[int, tuple[float, int]] = {}
        for lid, (dist, corner) in best.items():
            if corner not in per_corner or dist < per_corner[corner][0]:
                per_corner[corner] = (dist, lid)
        if len(per_corner) < c.min_inliers:
            return None
        px, track_ids = qpx, qtid
        idx = np.array(sorted(per_corner))  # the matched corners
        matched = [per_corner[int(i)][1] for i in idx]  # their landmarks
        votes: dict[int, int] = {}
        for lid in matched:
            for kf in self._seen_by[lid]:
                votes[kf] = votes.get(kf, 0) + 1
        norm = self.calib.normalize(np.asarray(px, float)[idx])
        f_px = 0.5 * (self.calib.fx + self.calib.fy)
        for kf_id in sorted(votes, key=votes.get, reverse=True)[:c.candidates]:
            if votes[kf_id] < c.min_inliers:
                break
            q = np.array([i for i, lid in enumerate(matched) if kf_id in self._seen_by[lid]])
            obj = np.array([self._point[matched[i]] for i in q])
            found = self._pnp(norm[q], obj, f_px, r_world_body_est)
            if found is None:
                continue
            r_wb, pos, inl, rms = found
            pxs = np.asarray(px, float)
            seeds = [(int(track_ids[idx[q[i]]]), pxs[idx[q[i]]], obj[i]) for i in inl]
            kf = self._keyframes[kf_id]
            return Relocalisation(r_wb, pos, kf.kf_id, kf.t_s, len(inl), rms, seeds)
        return None

    def _query_points(self, image: np.ndarray, px: np.ndarray,
                      track_ids: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The tracks' pixels and ids, then Shi-Tomasi corners away from them (id -1)."""
        import cv2
        from scipy.spatial import cKDTree

        c = self.cfg
        corners = cv2.goodFeaturesToTrack(image, c.query_corners, c.query_quality,
                                          c.query_min_distance_px)
        corners = np.zeros((0, 2)) if corners is None else corners.reshape(-1, 2)
        if len(px) and len(corners):
            near = cKDTree(px).query(corners)[0]  # nearest track
            corners = corners[near > c.query_min_distance_px]
        return (np.concatenate([px, corners]),
                np.concatenate([track_ids, np.full(len(corners), -1, dtype=np.int64)]))

    def _pnp(self, norm: np.ndarray, obj: np.ndarray, f_px: float, r_wb_est: np.ndarray):
        """Camera pose from normalised image points and world points; body pose, inlier
        indices, RMS reprojection [px]; None when it fails a check."""
        import cv2

        c = self.cfg
        if len(obj) < max(c.min_inliers, 6):
            return None
        k_unit = np.eye(3)
        ok, rvec, tvec, inl = cv2.solvePnPRansac(
            obj.reshape(-1, 1, 3).astype(np.float64), norm.reshape(-1, 1, 2).astype(np.float64),
            k_unit, None, iterationsCount=300, reprojectionError=c.ransac_px / f_px,
            confidence=0.999, flags=cv2.SOLVEPNP_AP3P)
        if not ok or inl is None or len(inl) < c.min_inliers:
            return None
        inl = inl.ravel()
        rvec, tvec = cv2.solvePnPRefineLM(obj[inl].reshape(-1, 1, 3), norm[inl].reshape(-1, 1, 2),
                                          k_unit, None, rvec, tvec)
        proj, _ = cv2.projectPoints(obj[inl], rvec, tvec, k_unit, None)
        rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - norm[inl]) ** 2, axis=1))))
        rms *= f_px
        if rms > c.ransac_px:
            return None
        r_cw = cv2.Rodrigues(rvec)[0]  # camera <- world
        r_wc = r_cw.T
        cam_centre = -r_wc @ tvec.ravel()
        r_wb = r_wc @ self.calib.r_body_cam.T  # world <- camera <- body
        pos = cam_centre - r_wb @ self.calib.t_body_cam
        # the body's down axis in world: roll and pitch, which the IMU observes
        cosang = float(np.clip(r_wb[:, 2] @ np.asarray(r_wb_est)[:, 2], -1.0, 1.0))
        if math.degrees(math.acos(cosang)) > c.max_tilt_deg:
            return None
        return r_wb, pos, inl, rms
