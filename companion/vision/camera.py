"""The onboard camera for the vision pipeline: a source read in a thread of its own, newest
frame kept.

A camera's ``read`` blocks until the next frame (V4L2) and a video file has no clock of its
own, so :class:`CameraThread` reads the source in a daemon thread and keeps only the newest
frame, as a driver with one buffer does: the companion's loop takes it when it wants one
(:meth:`CameraThread.latest`) and never waits on the camera. A video file is played at the
pace of its timestamps (``realtime=True``), so that a recorded flight reaches the pipeline as
it was filmed. When the source ends or fails, ``running`` turns False and ``error`` says why.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from pathlib import Path

from companion.errors import VegError
from companion.vio.sources import Frame, V4L2Source, VideoFileSource


def open_camera(spec: str, timestamps: str | None = None, width: int = 640,
                height: int = 480, fps: float = 10.0):
    """A colour source for ``spec``: a V4L2 device (``/dev/videoN``, or its number ``N``) or
    a video file, which needs ``timestamps`` (one per frame: companion.vio.sources)."""
    if spec.isdigit():
        spec = f"/dev/video{spec}"
    if spec.startswith("/dev/"):
        return V4L2Source(spec, width, height, fps, colour=True)
    if not Path(spec).is_file():
        raise VegError(f"camera {spec}: no such device or video file")
    if timestamps is None:
        raise VegError(f"camera {spec}: a video file needs --timestamps FILE (one time in "
                       "seconds per frame)")
    return VideoFileSource(spec, timestamps, colour=True)


class CameraThread:
    """Reads ``source`` in a daemon thread; :meth:`latest` hands out the newest frame once."""

    def __init__(self, source, realtime: bool = True) -> None:
        self.source = source
        self.realtime = realtime
        self.frames = 0  # read from the source
        self.replaced = 0  # read but never handed out (a newer one came first)
        self.error = ""
        self._lock = threading.Lock()
        self._frame: Frame | None = None
        self._last: Frame | None = None  # the newest frame, for readers()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="camera", daemon=True)
        self._thread.start()

    @property
    def running(self) -> bool:
        """Is the source still delivering?"""
        return self._thread.is_alive()

    def _run(self) -> None:
        t_first = wall_first = None
        try:
            while not self._stop.is_set():
                f = self.source.read()
                if f is None:
                    self.error = "the camera source ended"
                    return
                if self.realtime and isinstance(self.source, VideoFileSource):
                    if t_first is None:
                        t_first, wall_first = f.t_s, time.monotonic()
                    delay = wall_first + (f.t_s - t_first) - time.monotonic()
                    if delay > 0 and self._stop.wait(delay):
                        return
                with self._lock:
                    if self._frame is not None:
                        self.replaced += 1
                    self._frame = self._last = f
                    self.frames += 1
        except Exception as err:  # a failing driver must not kill the node
            self.error = f"camera failed: {err}"

    def latest(self) -> Frame | None:
        """The newest frame not handed out yet, or None."""
        with self._lock:
            f, self._frame = self._frame, None
        return f

    def reader(self) -> Callable[[], Frame | None]:
        """A second consumer of the same camera (VIO beside vision): the returned function
        gives the newest frame it has not given yet, or None, independently of
        :meth:`latest` and of other readers."""
        seen = [0]

        def newest() -> Frame | None:
            with self._lock:
                f, n = self._last, self.frames
            if f is None or n == seen[0]:
                return None
            seen[0] = n
            return f

        return newest

    def close(self) -> None:
        """Stop reading and release the source."""
        self._stop.set()
        self._thread.join(2.0)
        self.source.close()
