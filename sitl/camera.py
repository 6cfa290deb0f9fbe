"""The simulated Pi Camera v2: pybullet's TinyRenderer with known intrinsics and extrinsics.

Intrinsics follow from the vertical field of view (Pi Camera v2: 62.2 x 48.8 deg) and the
image size, with square pixels and the principal point at the centre, no distortion. The
camera looks forward: body FRD -> camera optical (x right, y down, z forward) is
``R_BODY_CAM`` (columns: the optical axes in body axes), mounted ``T_BODY_CAM_M`` ahead of
the IMU. Frames carry the simulator time at which the shutter fired.

Rendering costs ~90 ms per 640 x 480 frame on one core here, so :class:`CameraWorker`
renders in a separate process with its own copy of the world; the simulation asks for a
frame only when a consumer wants one.
"""

from __future__ import annotations

import contextlib
import math
import multiprocessing as mp
from dataclasses import dataclass

import numpy as np
import pybullet as pb

from sitl import frames
from sitl.rigid_body import quat_to_rot

R_BODY_CAM = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
T_BODY_CAM_M = np.array([0.10, 0.0, -0.02])
PI_CAM_V2_VFOV_DEG = 48.8


@dataclass(frozen=True)
class CameraModel:
    """Pinhole intrinsics and camera-IMU extrinsics."""

    width: int = 640
    height: int = 480
    vfov_deg: float = PI_CAM_V2_VFOV_DEG
    fps: float = 10.0
    near_m: float = 0.05
    far_m: float = 40.0

    @property
    def fy(self) -> float:
        """Focal length in pixels (vertical)."""
        return (self.height / 2) / math.tan(math.radians(self.vfov_deg) / 2)

    @property
    def fx(self) -> float:
        """Focal length in pixels (horizontal; square pixels)."""
        return self.fy

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - K is the standard name
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0, self.width / 2], [0, self.fy, self.height / 2], [0, 0, 1]])

    def calibration(self) -> dict:
        """The calibration record VIO reads (intrinsics, distortion, extrinsics, time offset)."""
        return {
            "width": self.width, "height": self.height,
            "fx": self.fx, "fy": self.fy, "cx": self.width / 2, "cy": self.height / 2,
            "distortion": [0.0, 0.0, 0.0, 0.0, 0.0],
            "R_body_cam": R_BODY_CAM.tolist(), "t_body_cam_m": T_BODY_CAM_M.tolist(),
            "time_offset_s": 0.0, "fps": self.fps,
        }


def camera_pose_ned(pos_ned: np.ndarray, q_ned_frd: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """World position and rotation (camera optical -> NED) of the camera on the body."""
    r_wb = quat_to_rot(q_ned_frd)
    return pos_ned + r_wb @ T_BODY_CAM_M, r_wb @ R_BODY_CAM


def render(client: int, model: CameraModel, pos_ned: np.ndarray, q_ned_frd: np.ndarray
           ) -> np.ndarray:
    """Render one RGB frame (H x W x 3, uint8) from the body pose."""
    eye, r_wc = camera_pose_ned(np.asarray(pos_ned, float), np.asarray(q_ned_frd, float))
    forward, down = r_wc[:, 2], r_wc[:, 1]
    eye_enu = frames.ned_to_enu(eye)
    target_enu = frames.ned_to_enu(eye + forward)
    up_enu = frames.ned_to_enu(-down)
    view = pb.computeViewMatrix(eye_enu.tolist(), target_enu.tolist(), up_enu.tolist(),
                                physicsClientId=client)
    proj = pb.computeProjectionMatrixFOV(model.vfov_deg, model.width / model.height,
                                         model.near_m, model.far_m, physicsClientId=client)
    _, _, rgba, _, _ = pb.getCameraImage(model.width, model.height, view, proj,
                                          renderer=pb.ER_TINY_RENDERER, physicsClientId=client)
    return np.reshape(np.asarray(rgba, dtype=np.uint8), (model.height, model.width, 4))[:, :, :3]


def _worker(conn, world_name: str, seed: int, model: CameraModel) -> None:
    from sitl.worlds import make_world

    client = pb.connect(pb.DIRECT)
    make_world(world_name, seed).build(client)
    while True:
        req = conn.recv()
        if req is None:
            break
        t_s, pos, q = req
        conn.send((t_s, render(client, model, pos, q)))
    pb.disconnect(client)


class CameraWorker:
    """Renders frames in a separate process (the physics never waits for a render).

    Call :meth:`request` with a pose at shutter time; :meth:`poll` returns finished frames.
    At most one frame is in flight: a request while busy is dropped and counted (a frame
    nobody could consume in time is not rendered).
    """

    def __init__(self, world_name: str, seed: int, model: CameraModel | None = None) -> None:
        self.model = model or CameraModel()
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=_worker, args=(child, world_name, seed, self.model),
                                 daemon=True)
        self._proc.start()
        self.busy = False
        self.dropped = 0
        self.rendered = 0

    def request(self, t_s: float, pos_ned: np.ndarray, q_ned_frd: np.ndarray) -> bool:
        """Ask for a frame; False (and counted) when the previous one is still rendering."""
        if self.busy:
            self.dropped += 1
            return False
        self._conn.send((t_s, np.asarray(pos_ned, float), np.asarray(q_ned_frd, float)))
        self.busy = True
        return True

    def poll(self, wait_s: float = 0.0) -> tuple[float, np.ndarray] | None:
        """A finished (time, image), or None."""
        if self.busy and self._conn.poll(wait_s):
            self.busy = False
            self.rendered += 1
            return self._conn.recv()
        return None

    def close(self) -> None:
        """Stop the worker."""
        with contextlib.suppress(BrokenPipeError, OSError):
            self._conn.send(None)
        self._proc.join(timeout=5)
        if self._proc.is_alive():
            self._proc.kill()


class CameraPool:
    """Several render workers used round-robin, so frames render in parallel (one per core).

    Frames come back in request order; :meth:`frame` blocks for the oldest one.
    """

    def __init__(self, world_name: str, seed: int, model: CameraModel | None = None,
                 workers: int = 2) -> None:
        self.model = model or CameraModel()
        self.workers = [CameraWorker(world_name, seed, self.model) for _ in range(workers)]
        self._next = 0
        self._pending: list[CameraWorker] = []

    def request(self, t_s: float, pos_ned: np.ndarray, q_ned_frd: np.ndarray) -> bool:
        """Queue a frame on the next free worker; False when all are busy (frame dropped)."""
        for k in range(len(self.workers)):
            w = self.workers[(self._next + k) % len(self.workers)]
            if not w.busy:
                w.request(t_s, pos_ned, q_ned_frd)
                self._pending.append(w)
                self._next = (self._next + k + 1) % len(self.workers)
                return True
        return False

    @property
    def in_flight(self) -> int:
        """Frames requested and not yet collected."""
        return len(self._pending)

    def frame(self, timeout_s: float = 10.0) -> tuple[float, np.ndarray] | None:
        """The oldest requested frame (blocking up to ``timeout_s``)."""
        if not self._pending:
            return None
        w = self._pending.pop(0)
        return w.poll(timeout_s)

    def close(self) -> None:
        """Stop every worker."""
        for w in self.workers:
            w.close()
