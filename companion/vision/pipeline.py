"""The onboard vision pipeline for one camera frame: detect -> track -> place on the ground
-> faces on person detections -> surveillance log -> MAVLink (VEG_DETECTION,
VEG_FACE_MATCH, STATUSTEXT for a watch-list match).

Sans-I/O: :meth:`VisionPipeline.process` is given the frame, its number and FC time, and
the camera's pose; it returns the messages to send. A bad frame (empty, wrong type) is
counted and skipped with no row written: the next good frame goes on as usual.
companion.vision.worker runs it in a process of its own beside the control path (the demo,
in lockstep, calls it in the simulation's thread; ``veg companion`` does not start a camera
yet).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from companion.errors import VegError
from companion.link import dialect
from companion.vision.detector import CLASSES, Detector
from companion.vision.faces import FaceAligner, FaceModel
from companion.vision.survlog import LogRow, SurveillanceLog
from companion.vision.tracker import Tracker, ground_position

MAV_SEVERITY_WARNING = 4


@dataclass
class CameraPose:
    """Where the camera is when the frame is taken (NED) and the vehicle's own pose."""

    r_ned_cam: np.ndarray  # camera optical -> NED
    cam_ned: np.ndarray
    vehicle_ned: np.ndarray
    vehicle_yaw_rad: float = 0.0


#: the face is looked for in the person's box grown by these fractions of its height (up)
#: and width (each side): a detector's box often ends at the brow or cuts the head's side
#: (Veg's detector on a SITL person 1.5 m away, level with the face: the top at the eyes)
FACE_SEARCH_UP, FACE_SEARCH_SIDE = 0.25, 0.15


def face_search_box(box, width: int, height: int) -> tuple[int, int, int, int]:
    """Pixel rectangle (x1, y1, x2, y2) in which to look for the face of a person detected
    at ``box`` (x1, y1, x2, y2): the box grown up and to the sides (FACE_SEARCH_UP,
    FACE_SEARCH_SIDE), cut to the frame."""
    x1, y1, x2, y2 = box
    grow_x, grow_y = FACE_SEARCH_SIDE * (x2 - x1), FACE_SEARCH_UP * (y2 - y1)
    return (max(round(x1 - grow_x), 0), max(round(y1 - grow_y), 0),
            min(round(x2 + grow_x), width), min(round(y2), height))


@dataclass
class VisionPipeline:
    """See the module docstring."""

    detector: Detector
    k_matrix: np.ndarray
    faces: FaceModel | None = None
    log: SurveillanceLog | None = None
    watch_list: tuple[str, ...] = ()
    min_confidence: float = 0.5
    tracker: Tracker = field(default_factory=Tracker)
    bad_frames: int = 0
    frames: int = 0
    last_error: str = ""

    def __post_init__(self) -> None:
        self._mav = dialect.load()
        self._aligner = FaceAligner(border_px=10, min_face_px=20) if self.faces else None

    def process(self, frame: np.ndarray, frame_number: int, time_us: int,
                pose: CameraPose) -> list[Any]:
        """One frame through the pipeline; returns the MAVLink messages for the GCS."""
        try:
            dets = self.detector.detect(frame)
        except VegError as err:
            self.bad_frames += 1
            self.last_error = str(err)
            return []
        self.frames += 1
        dets = [d for d in dets if d.conf >= self.min_confidence]
        h, w = frame.shape[:2]
        rows, crops, out = [], [], []
        veh = (*map(float, pose.vehicle_ned), float(pose.vehicle_yaw_rad))
        for td in self.tracker.update(dets):
            d = td.det
            est = ground_position(d.box, self.k_matrix, pose.r_ned_cam, pose.cam_ned)
            x1, y1, x2, y2 = (round(v) for v in d.box)
            crop = frame[max(y1, 0):max(y2, 0), max(x1, 0):max(x2, 0)]
            rows.append(LogRow(time_us, frame_number, "object", d.cls, d.conf, d.box,
                               td.track_id, veh, tuple(map(float, est))))
            crops.append(crop)
            out.append(self._mav.MAVLink_veg_detection_message(
                time_us, frame_number, CLASSES.index(d.cls), td.track_id, d.conf,
                d.box[0] / w, d.box[1] / h, (d.box[2] - d.box[0]) / w,
                (d.box[3] - d.box[1]) / h, *map(float, est)))
            if d.cls == "person" and self.faces is not None and crop.size:
                fx1, fy1, fx2, fy2 = face_search_box(d.box, w, h)
                out += self._faces(frame[fy1:fy2, fx1:fx2], (fx1, fy1), td.track_id,
                                   frame_number, time_us, veh, est, rows, crops)
        if self.log is not None and rows:
            self.log.write_frame(rows, crops)
        return out

    def _faces(self, crop, origin, track_id, frame_number, time_us, veh, est, rows, crops):
        out = []
        found = self._aligner.faces(crop)
        if not found:
            return out
        (bx, by, bw, bh), face = found[0]
        (name, score, d2), = self.faces.identify(face[None])
        # a 0..1 score for the GCS: 1 at the person's mean, exp(-1/2) ~ 0.61 at the threshold
        conf = float(np.exp(-0.5 * score / max(self.faces.threshold, 1e-9)))
        ox, oy = origin
        rows.append(LogRow(time_us, frame_number, "face", name or "unknown", conf,
                           (ox + bx, oy + by, ox + bx + bw, oy + by + bh), track_id, veh,
                           tuple(map(float, est))))
        crops.append(face)
        watched = int(name is not None and name in self.watch_list)
        enrolled = self.faces.names.index(name) if name is not None else -1
        out.append(self._mav.MAVLink_veg_face_match_message(
            time_us, frame_number, enrolled, (name or "").encode()[:16], conf, float(d2),
            track_id, watched))
        if watched:
            out.append(self._mav.MAVLink_statustext_message(
                MAV_SEVERITY_WARNING, f"watch list: {name} seen (track {track_id})"[:50]
                .encode(), 0, 0))
        return out
