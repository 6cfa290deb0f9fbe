"""The vision pipeline in a process of its own, so that a slow frame never delays the
control path (the companion's router and components keep their own core).

:meth:`VisionWorker.submit` hands a frame over (shared through a pipe; at most one in
flight: a frame offered while the worker is busy is dropped and counted, as a camera
driver drops frames nobody reads in time); :meth:`VisionWorker.poll` returns the MAVLink
messages of frames finished since. The worker builds its own detector, face model and
surveillance log from plain settings (paths), so nothing unpicklable crosses the process
boundary. If the worker dies, :meth:`poll` says so (``alive`` False) and the vehicle flies
on without vision.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.runtime.worker import NOTHING, OneJobWorker


@dataclass(frozen=True)
class WorkerSettings:
    """What the worker process needs to build its pipeline."""

    model: str
    k_matrix: tuple[tuple[float, ...], ...]
    log_path: str | None = None
    faces_db: str | None = None
    watch_list: tuple[str, ...] = ()
    min_confidence: float = 0.5


def _run(conn, settings: WorkerSettings) -> None:
    from companion.link.framing import Codec
    from companion.vision.detector import Detector
    from companion.vision.pipeline import CameraPose, VisionPipeline
    from companion.vision.survlog import SurveillanceLog

    faces = None
    if settings.faces_db:
        from companion.vision.facedb import FaceDB

        db = FaceDB(Path(settings.faces_db))
        faces = db.model() if db.names else None
    log = SurveillanceLog(Path(settings.log_path)) if settings.log_path else None
    pipe = VisionPipeline(Detector.load(settings.model), np.array(settings.k_matrix), faces,
                          log, settings.watch_list, settings.min_confidence)
    codec = Codec(1, 100)  # the vision component (DESIGN.md §3)
    try:
        while True:
            job = conn.recv()
            if job is None:
                break
            frame, number, t_us, pose = job
            msgs = pipe.process(frame, number, t_us, CameraPose(*pose))
            conn.send(([codec.pack(m) for m in msgs], pipe.bad_frames))
    finally:
        if log is not None:
            log.close()


class VisionWorker(OneJobWorker):
    """The pipeline in a child process (see the module docstring)."""

    def __init__(self, settings: WorkerSettings) -> None:
        super().__init__(_run, (settings,))
        self.done = 0
        self.bad_frames = 0

    def submit(self, frame: np.ndarray, frame_number: int, time_us: int, pose) -> bool:
        """Offer a frame; False (counted) when the previous one is still being processed.
        ``pose``: (r_ned_cam, cam_ned, vehicle_ned, vehicle_yaw_rad)."""
        return self.offer((frame, frame_number, time_us, tuple(pose)))

    def poll(self, timeout_s: float = 0.0) -> list[bytes]:
        """MAVLink frames (packed, from component 100) of the frame finished, if any."""
        result = self.take(timeout_s)
        if result is NOTHING:
            return []
        frames, self.bad_frames = result
        self.done += 1
        return frames
