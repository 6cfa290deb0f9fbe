"""The vision component (MAVLink component 100) of ``veg companion``: camera frames, with the
vehicle's pose at the time, to the vision worker process; its detections and face matches
to the ground station.

Sans-I/O (DESIGN.md §3): it is handed the time, the FC's messages and a ``grab`` callable
that returns the newest camera frame or None (companion.vision.camera.CameraThread.latest
on the vehicle); it never waits. The pose comes from the FC's LOCAL_POSITION_NED and
ATTITUDE_QUATERNION; the camera's from the calibration's body-to-camera extrinsics
(companion.vio.calibration, the file VIO uses). A frame is offered to the worker at most
``rate_hz`` times a second, and only once the FC's pose is known and fresh; a frame offered
while the worker is busy is dropped and counted, and one of another size than the
calibration's (``image_size``) is refused, counted and reported once: positions computed with
the wrong intrinsics would be wrong. If the worker dies, one STATUSTEXT says so and the
vehicle flies on without vision.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from companion.link import dialect
from companion.link.framing import Codec

POSE_MAX_AGE_S = 0.5  # an older FC pose is not put on a frame
MAV_SEVERITY_WARNING = 4


class VisionComponent:
    """See the module docstring. ``worker``: a companion.vision.worker.VisionWorker."""

    system_id = 1
    component_id = 100

    def __init__(self, grab: Callable[[], Any], worker, r_body_cam: np.ndarray,
                 t_body_cam_m: np.ndarray, rate_hz: float = 5.0, fc_ids: tuple = (1, 1),
                 image_size: tuple[int, int] | None = None) -> None:
        """``image_size``: (width, height) the calibration is for (None: any)."""
        self.grab = grab
        self.worker = worker
        self.r_body_cam = np.asarray(r_body_cam, dtype=float)
        self.t_body_cam = np.asarray(t_body_cam_m, dtype=float)
        self.period_s = 1.0 / rate_hz
        self.fc_ids = fc_ids
        self.image_size = image_size
        self.wrong_size = 0  # frames refused: not the calibration's size
        self.submitted = 0
        self.no_pose = 0  # frames taken while the FC's pose was unknown or stale
        self.reported = 0  # the worker's reports forwarded
        self._pos: np.ndarray | None = None
        self._q: np.ndarray | None = None
        self._pose_s = -1e9
        self._next_s = 0.0
        self._codec = Codec(1, 100)
        self._mav = dialect.load()
        self._worker_lost = False

    def _take_pose(self, inbox: Sequence[Any], now_s: float) -> None:
        for m in inbox:
            if (m.get_srcSystem(), m.get_srcComponent()) != self.fc_ids:
                continue
            kind = m.get_type()
            if kind == "LOCAL_POSITION_NED":
                self._pos = np.array([m.x, m.y, m.z], dtype=float)
                self._pose_s = now_s
            elif kind == "ATTITUDE_QUATERNION":
                q = np.array([m.q1, m.q2, m.q3, m.q4], dtype=float)
                n = float(np.linalg.norm(q))
                # a degenerate or non-finite quaternion is no attitude: keep the last one
                self._q = q / n if np.isfinite(n) and n > 0.5 else self._q

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Forward finished frames' reports; offer the newest frame when one is due."""
        self._take_pose(inbox, now_s)
        out: list[Any] = []
        for packed in self.worker.poll():
            out.append(self._codec.decode(packed))
        self.reported += len(out)
        if not self.worker.alive and not self._worker_lost:
            self._worker_lost = True
            out.append(self._mav.MAVLink_statustext_message(
                MAV_SEVERITY_WARNING, b"vision: worker stopped, flying on without vision"))
        if now_s < self._next_s:
            return out
        frame = self.grab()
        if frame is None:
            return out
        self._next_s = now_s + self.period_s
        h, w = frame.image.shape[:2]
        if self.image_size is not None and (w, h) != tuple(self.image_size):
            self.wrong_size += 1
            if self.wrong_size == 1:
                cw, ch = self.image_size
                out.append(self._mav.MAVLink_statustext_message(
                    MAV_SEVERITY_WARNING,
                    f"vision: frames {w}x{h}, calibration {cw}x{ch}: refused".encode()))
            return out
        if self._pos is None or self._q is None or now_s - self._pose_s > POSE_MAX_AGE_S:
            self.no_pose += 1
            return out
        qw, qx, qy, qz = self._q  # MAVLink's q1..q4: w, x, y, z (body FRD -> NED)
        r_ned_body = Rotation.from_quat([qx, qy, qz, qw]).as_matrix()
        cam_ned = self._pos + r_ned_body @ self.t_body_cam
        yaw = float(np.arctan2(r_ned_body[1, 0], r_ned_body[0, 0]))
        pose = (r_ned_body @ self.r_body_cam, cam_ned, self._pos.copy(), yaw)
        if self.worker.submit(frame.image, frame.seq, int(now_s * 1e6), pose):
            self.submitted += 1
        return out
