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

import contextlib
import multiprocessing as mp
from dataclasses import dataclass
from pathlib import Path

import numpy as np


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


class VisionWorker:
    """The pipeline in a child process (see the module docstring)."""

    def __init__(self, settings: WorkerSettings) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_run, args=(child, settings), daemon=True)
        self._proc.start()
        self.busy = False
        self.dropped = 0
        self.done = 0
        self.bad_frames = 0

    @property
    def alive(self) -> bool:
        """Is the worker process running?"""
        return self._proc.is_alive()

    def submit(self, frame: np.ndarray, frame_number: int, time_us: int, pose) -> bool:
        """Offer a frame; False (counted) when the previous one is still being processed.
        ``pose``: (r_ned_cam, cam_ned, vehicle_ned, vehicle_yaw_rad)."""
        if self.busy or not self.alive:
            self.dropped += 1
            return False
        self._conn.send((frame, frame_number, time_us, tuple(pose)))
        self.busy = True
        return True

    def poll(self, timeout_s: float = 0.0) -> list[bytes]:
        """MAVLink frames (packed, from component 100) of the frame finished, if any."""
        if not self.busy or not self._conn.poll(timeout_s):
            return []
        try:
            frames, self.bad_frames = self._conn.recv()
        except EOFError:
            self.busy = False
            return []
        self.busy = False
        self.done += 1
        return frames

    def close(self, timeout_s: float = 5.0) -> None:
        """Stop the worker (its log is closed by it)."""
        if self.alive:
            with contextlib.suppress(BrokenPipeError, OSError):
                self._conn.send(None)
            self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()

    @property
    def pid(self) -> int | None:
        """The worker's process id."""
        return self._proc.pid
