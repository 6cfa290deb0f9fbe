"""VIO front end: corner detection spread over the image, KLT tracking, outlier rejection,
keyframe selection.

Per frame (OpenCV throughout):

1. Track the previous frame's points with pyramidal Lucas-Kanade (``calcOpticalFlowPyrLK``)
   forward and backward; a track whose backward result lands more than ``fb_max_px`` from
   where it started is dropped (forward-backward check, Kalal et al., 2010).
2. Reject the tracks that disagree with the epipolar geometry: ``findEssentialMat`` with
   RANSAC on undistorted normalised coordinates (Nister's 5-point solver), threshold
   ``ransac_px`` pixels. Pure rotation or a static camera fit every essential matrix, so
   when the median flow is below a pixel the check is skipped (nothing to reject with).
3. Top up to ``max_features`` with Shi-Tomasi corners (``goodFeaturesToTrack``), detected
   per cell of a grid so that they spread over the image (ORB-SLAM's bucketing idea): each
   cell that holds fewer tracks than its share of ``max_features`` gets the difference,
   kept ``min_distance_px`` from existing tracks.
4. A frame is a keyframe when it is the first, when the median parallax since the last
   keyframe exceeds ``kf_parallax_px``, when fewer than ``kf_tracked_ratio`` of the
   keyframe's tracks survive, or after ``kf_max_interval_s``.

A frame identical to the previous one (a frozen camera) gives no tracks and leaves the
tracker as it was. Track ids are stable across frames; a lost track's id is never reused.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from companion.vio.calibration import CameraCalibration
from companion.vio.sources import Frame

#: pixels around a grid cell given to the corner detector (its 3 x 3 Sobel and block windows
#: need 2)
CELL_MARGIN_PX = 4


@dataclass(frozen=True)
class TrackerConfig:
    """Front-end settings (defaults for 640 x 480 at 10 Hz)."""

    max_features: int = 200
    grid: tuple[int, int] = (4, 3)  # columns, rows of detection cells
    min_distance_px: int = 15
    quality: float = 0.01  # Shi-Tomasi quality level
    klt_window: int = 15  # OpenVINS's TrackKLT size; 21 (OpenCV's default) cost 4 ms a
    # frame more on one core with the same accuracy on recorded maze and hall flights
    klt_levels: int = 3
    fb_max_px: float = 1.0
    ransac_px: float = 1.0
    min_flow_px: float = 1.0  # below this the epipolar check cannot tell outliers
    kf_parallax_px: float = 20.0
    kf_tracked_ratio: float = 0.6
    kf_max_interval_s: float = 1.0


@dataclass
class TrackedFrame:
    """What the front end made of one frame."""

    seq: int
    t_s: float
    ids: np.ndarray  # (N,) track ids
    px: np.ndarray  # (N, 2) pixel positions
    norm: np.ndarray  # (N, 2) undistorted normalised coordinates
    ages: np.ndarray  # (N,) frames each track has lived
    keyframe: bool
    n_tracked: int  # tracks carried over from the previous frame
    n_new: int
    n_lost_klt: int
    n_rejected_fb: int
    n_rejected_epipolar: int
    parallax_px: float  # median displacement since the last keyframe
    latency_s: float  # processing time of this frame
    stats: dict = field(default_factory=dict)


class FeatureTracker:
    """Tracks corners from frame to frame (see the module notes)."""

    def __init__(self, calib: CameraCalibration, config: TrackerConfig | None = None) -> None:
        self.calib = calib
        self.cfg = config or TrackerConfig()
        self._prev_img: np.ndarray | None = None
        self._ids = np.zeros(0, dtype=np.int64)
        self._px = np.zeros((0, 2), dtype=np.float32)
        self._ages = np.zeros(0, dtype=np.int64)
        self._next_id = 0
        self._kf_ids = np.zeros(0, dtype=np.int64)  # the last keyframe's tracks
        self._kf_px = np.zeros((0, 2), dtype=np.float32)
        self._kf_t = -np.inf

    def _detect(self, img: np.ndarray, existing: np.ndarray, want: int) -> np.ndarray:
        import cv2

        h, w = img.shape
        cols, rows = self.cfg.grid
        # each cell is topped up to its share of max_features, counting the tracks already
        # in it (VINS-Mono's and ORB-SLAM's even spread): cells that are full get no
        # detector call, and the new corners go where tracks were lost. Asking every cell
        # for an equal part of the total missing, in a fixed cell order, called the
        # detector 12 times a frame and filled the first cells first.
        share = int(np.ceil(self.cfg.max_features / (cols * rows)))
        counts = np.zeros((rows, cols), dtype=int)
        if len(existing):
            gx = np.clip((existing[:, 0] * cols / w).astype(int), 0, cols - 1)
            gy = np.clip((existing[:, 1] * rows / h).astype(int), 0, rows - 1)
            np.add.at(counts, (gy, gx), 1)
        mask = None
        found = []
        for gy in range(rows):
            for gx in range(cols):
                need = share - int(counts[gy, gx])
                if need <= 0:
                    continue
                if mask is None:
                    mask = np.full((h, w), 255, dtype=np.uint8)
                    # (astype truncates toward zero as int() does: the same centres)
                    for x, y in existing.astype(np.int32).tolist():
                        cv2.circle(mask, (x, y), self.cfg.min_distance_px, 0, -1)
                x0, x1 = gx * w // cols, (gx + 1) * w // cols
                y0, y1 = gy * h // rows, (gy + 1) * h // rows
                # on the cell and a margin only: the corner response of the whole image for
                # every cell was 12 times the work (a quarter of the frame time). The margin
                # (> the Sobel + block window) gives the cell's corners the same response
                # as in the whole image; the mask keeps them in the cell, and the quality
                # level is, as before, relative to the best corner in the mask.
                px0, py0 = max(x0 - CELL_MARGIN_PX, 0), max(y0 - CELL_MARGIN_PX, 0)
                px1, py1 = min(x1 + CELL_MARGIN_PX, w), min(y1 + CELL_MARGIN_PX, h)
                cell_mask = np.zeros((py1 - py0, px1 - px0), dtype=np.uint8)
                cell_mask[y0 - py0:y1 - py0, x0 - px0:x1 - px0] = mask[y0:y1, x0:x1]
                pts = cv2.goodFeaturesToTrack(np.ascontiguousarray(img[py0:py1, px0:px1]),
                                              need, self.cfg.quality,
                                              self.cfg.min_distance_px, mask=cell_mask)
                if pts is not None:
                    found.append(pts.reshape(-1, 2) + np.array([px0, py0], dtype=np.float32))
        if not found:
            return np.zeros((0, 2), dtype=np.float32)
        pts = np.concatenate(found).astype(np.float32)
        return pts[:want]

    def process(self, frame: Frame) -> TrackedFrame:
        """Track into ``frame``; returns the tracks it holds."""
        import cv2

        t0 = time.perf_counter()
        img = frame.image
        cfg = self.cfg
        if self._prev_img is not None and np.array_equal(img, self._prev_img):
            # a frozen camera (the driver hands the same buffer again): a real sensor's noise
            # makes two exposures differ. No observation in it, and the tracks wait for the
            # next new image.
            z = np.zeros((0, 2))
            return TrackedFrame(frame.seq, frame.t_s, np.zeros(0, dtype=np.int64), z, z,
                                np.zeros(0, dtype=np.int64), False, 0, 0, 0, 0, 0, 0.0,
                                time.perf_counter() - t0, {"frozen": True})
        n_lost = n_fb = n_epi = 0
        if self._prev_img is not None and len(self._px):
            p0 = self._px.reshape(-1, 1, 2)
            lk = {"winSize": (cfg.klt_window, cfg.klt_window), "maxLevel": cfg.klt_levels,
                  "criteria": (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 30, 0.01)}
            p1, st1, _ = cv2.calcOpticalFlowPyrLK(self._prev_img, img, p0, None, **lk)
            p0b, st2, _ = cv2.calcOpticalFlowPyrLK(img, self._prev_img, p1, None, **lk)
            p1, p0b = p1.reshape(-1, 2), p0b.reshape(-1, 2)
            h, w = img.shape
            inside = (p1[:, 0] >= 0) & (p1[:, 0] < w) & (p1[:, 1] >= 0) & (p1[:, 1] < h)
            ok = (st1.ravel() == 1) & inside
            n_lost = int((~ok).sum())
            fb = np.linalg.norm(p0b - self._px, axis=1)
            good = ok & (st2.ravel() == 1) & (fb <= cfg.fb_max_px)
            n_fb = int((ok & ~good).sum())
            prev_px = self._px[good]
            self._ids, self._px, self._ages = self._ids[good], p1[good], self._ages[good] + 1
            flow = np.median(np.linalg.norm(self._px - prev_px, axis=1)) if len(prev_px) else 0.0
            if len(self._px) >= 8 and flow >= cfg.min_flow_px:
                n0, n1 = self.calib.normalize(prev_px), self.calib.normalize(self._px)
                f = 0.5 * (self.calib.fx + self.calib.fy)
                _, inl = cv2.findEssentialMat(n0, n1, np.eye(3), method=cv2.RANSAC,
                                              prob=0.999, threshold=cfg.ransac_px / f)
                if inl is not None:
                    keep = inl.ravel().astype(bool)
                    n_epi = int((~keep).sum())
                    self._ids, self._px, self._ages = self._ids[keep], self._px[keep], \
                        self._ages[keep]
        n_tracked = len(self._ids)
        want = cfg.max_features - n_tracked
        new = self._detect(img, self._px, want) if want > 0 else np.zeros((0, 2), np.float32)
        if len(new):
            self._ids = np.concatenate([self._ids, np.arange(self._next_id,
                                                             self._next_id + len(new))])
            self._next_id += len(new)
            self._px = np.concatenate([self._px, new]).astype(np.float32)
            self._ages = np.concatenate([self._ages, np.zeros(len(new), dtype=np.int64)])
        self._prev_img = img
        # keyframe decision against the last keyframe's tracks
        _, now_i, kf_i = np.intersect1d(self._ids, self._kf_ids, assume_unique=True,
                                        return_indices=True)
        disp = np.linalg.norm(self._px[now_i] - self._kf_px[kf_i], axis=1)
        parallax = float(np.median(disp)) if len(disp) else 0.0
        tracked_ratio = len(disp) / max(len(self._kf_ids), 1)
        keyframe = (self._kf_t == -np.inf or parallax > cfg.kf_parallax_px
                    or tracked_ratio < cfg.kf_tracked_ratio
                    or frame.t_s - self._kf_t > cfg.kf_max_interval_s)
        if keyframe:
            self._kf_ids, self._kf_px = self._ids.copy(), self._px.copy()
            self._kf_t = frame.t_s
        return TrackedFrame(frame.seq, frame.t_s, self._ids.copy(), self._px.copy(),
                            self.calib.normalize(self._px), self._ages.copy(), keyframe,
                            n_tracked, len(new), n_lost, n_fb, n_epi, parallax,
                            time.perf_counter() - t0,
                            {"tracked_ratio_since_keyframe": tracked_ratio})
