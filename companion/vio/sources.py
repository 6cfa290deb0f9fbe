"""Camera sources for VIO: the SITL camera, a V4L2 device (``/dev/video0``) through OpenCV,
and a video file with its timestamps.

Each source hands out :class:`Frame` objects (grey image, or the BGR colour image with
``colour=True`` for the object detector; timestamp on the camera's clock, sequence number)
from :meth:`read`, ``None`` when it has nothing (more). Timestamps are what
the time sync converts to FC time; a source never invents them silently: a video file
needs a timestamps file with one line per frame (seconds, or ``frame_index,seconds``), and a
live device is stamped on arrival with ``time.monotonic()``.
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from companion.errors import VegError


@dataclass
class Frame:
    """One camera image."""

    seq: int
    t_s: float  # camera clock (SITL: simulation time)
    image: np.ndarray  # H x W uint8 grey (H x W x 3 BGR from a source with colour=True)


def to_grey(image: np.ndarray) -> np.ndarray:
    """An RGB/BGR or grey image as H x W uint8 grey."""
    import cv2

    img = np.asarray(image)
    if img.ndim == 3:
        img = cv2.cvtColor(img[..., :3], cv2.COLOR_RGB2GRAY)
    return np.ascontiguousarray(img, dtype=np.uint8)


def from_opencv(img: np.ndarray, colour: bool) -> np.ndarray:
    """An OpenCV (BGR) capture as a frame's image: BGR kept for ``colour``, else grey."""
    return np.ascontiguousarray(img) if colour else to_grey(img[..., ::-1])


def read_timestamps(path: str | Path) -> np.ndarray:
    """Frame times [s] from a text file: one per line, ``t`` or ``index,t`` (``#`` comments)."""
    p = Path(path)
    try:
        lines = p.read_text().splitlines()
    except OSError as e:
        raise VegError(f"timestamps {p}: cannot read ({e.strerror})") from None
    out = []
    for n, line in enumerate(lines, 1):
        line = line.split("#", 1)[0].strip()
        if not line:
            continue
        field = line.split(",")[-1].strip()
        try:
            out.append(float(field))
        except ValueError:
            raise VegError(f"timestamps {p}:{n}: {field!r} is not a number of seconds") from None
    t = np.asarray(out)
    if len(t) > 1 and np.any(np.diff(t) <= 0):
        bad = int(np.nonzero(np.diff(t) <= 0)[0][0]) + 2
        raise VegError(f"timestamps {p}: not increasing at frame {bad}")
    return t


class VideoFileSource:
    """Frames of a video file (anything OpenCV/FFmpeg reads) with a timestamps file."""

    def __init__(self, video: str | Path, timestamps: str | Path, colour: bool = False) -> None:
        import cv2

        self.path = Path(video)
        if not self.path.is_file():
            raise VegError(f"video {self.path}: no such file")
        self.times = read_timestamps(timestamps)
        self.cap = cv2.VideoCapture(str(self.path))
        if not self.cap.isOpened():
            raise VegError(f"video {self.path}: OpenCV cannot open it")
        n = int(self.cap.get(cv2.CAP_PROP_FRAME_COUNT))
        if n > 0 and n != len(self.times):
            self.cap.release()
            raise VegError(f"video {self.path} has {n} frames but {timestamps} gives "
                           f"{len(self.times)} timestamps")
        self.seq = 0
        self.colour = colour

    def read(self) -> Frame | None:
        """The next frame, or None at the end."""
        ok, img = self.cap.read()
        if not ok or self.seq >= len(self.times):
            return None
        f = Frame(self.seq, float(self.times[self.seq]), from_opencv(img, self.colour))
        self.seq += 1
        return f

    def close(self) -> None:
        """Release the file."""
        self.cap.release()


class V4L2Source:
    """A live camera through OpenCV's V4L2 backend (the Pi camera via libcamera's V4L2
    compatibility layer, or any USB camera), stamped on arrival."""

    def __init__(self, device: str = "/dev/video0", width: int = 640, height: int = 480,
                 fps: float = 10.0, colour: bool = False) -> None:
        import cv2

        if not Path(device).exists():
            raise VegError(f"camera {device}: no such device (is the camera connected and "
                           "enabled? `v4l2-ctl --list-devices` lists them)")
        self.cap = cv2.VideoCapture(device, cv2.CAP_V4L2)
        if not self.cap.isOpened():
            raise VegError(f"camera {device}: OpenCV's V4L2 backend cannot open it")
        self.cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self.cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self.cap.set(cv2.CAP_PROP_FPS, fps)
        self.cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)  # the newest frame, not a stale queue
        self.seq = 0
        self.colour = colour

    def read(self) -> Frame | None:
        """The next frame (blocking on the device), or None when it fails."""
        ok, img = self.cap.read()
        t = time.monotonic()
        if not ok:
            return None
        f = Frame(self.seq, t, from_opencv(img, self.colour))
        self.seq += 1
        return f

    def close(self) -> None:
        """Release the device."""
        self.cap.release()


class SitlSource:
    """Frames rendered by the simulator's camera (sitl.camera.CameraPool) at body poses.

    ``request(t_s, pos, q)`` asks for the frame the camera would take now; :meth:`read`
    returns the oldest finished one (the renderer works in other processes).
    """

    def __init__(self, world: str, seed: int, model=None, workers: int = 1) -> None:
        from sitl.camera import CameraModel, CameraPool

        self.model = model or CameraModel()
        self.pool = CameraPool(world, seed, self.model, workers=workers)
        self.seq = 0

    def request(self, t_s: float, pos_ned: np.ndarray, q_ned_frd: np.ndarray) -> bool:
        """Queue a frame at this pose; False when every renderer is busy (dropped)."""
        return self.pool.request(t_s, pos_ned, q_ned_frd)

    def read(self, timeout_s: float = 10.0) -> Frame | None:
        """The oldest rendered frame, waiting up to ``timeout_s``; None if nothing is due."""
        if self.pool.in_flight == 0:
            return None
        got = self.pool.frame(timeout_s)
        if got is None:
            return None
        t, img = got
        f = Frame(self.seq, t, to_grey(img))
        self.seq += 1
        return f

    def close(self) -> None:
        """Stop the renderers."""
        self.pool.close()
