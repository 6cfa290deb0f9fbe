"""Camera calibration for VIO: intrinsics, distortion, camera-IMU extrinsics, time offset.

File format (YAML, every field required unless a default is shown)::

    width: 640                # image size [px]
    height: 480
    fx: 538.3                 # focal lengths [px]
    fy: 538.3
    cx: 320.0                 # principal point [px]
    cy: 240.0
    distortion: [k1, k2, p1, p2, k3]   # OpenCV's radial-tangential model; zeros: none
    R_body_cam: [[0, 0, 1], [1, 0, 0], [0, 1, 0]]   # columns: camera optical axes
                              # (x right, y down, z forward) in body FRD axes
    t_body_cam_m: [0.10, 0.0, -0.02]   # camera centre in body axes [m]
    time_offset_s: 0.0        # t_imu = t_camera + time_offset_s (Kalibr's convention)
    fps: 10.0                 # nominal frame rate

Kalibr's camchain (intrinsics, distortion_coeffs, T_cam_imu, timeshift_cam_imu) carries the
same content; ``R_body_cam`` is the rotation part of T_imu_cam. Errors name the file and the
field.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from companion.errors import VegError


class CameraCalibration(BaseModel):
    """A pinhole camera with radial-tangential distortion, mounted on the IMU body."""

    model_config = ConfigDict(extra="forbid")
    width: int = Field(gt=0)
    height: int = Field(gt=0)
    fx: float = Field(gt=0)
    fy: float = Field(gt=0)
    cx: float
    cy: float
    distortion: list[float] = Field(default_factory=lambda: [0.0] * 5, min_length=4,
                                    max_length=8)
    R_body_cam: list[list[float]]
    t_body_cam_m: list[float] = Field(min_length=3, max_length=3)
    time_offset_s: float = 0.0
    fps: float = Field(10.0, gt=0)

    @field_validator("R_body_cam")
    @classmethod
    def _rotation(cls, v: list[list[float]]) -> list[list[float]]:
        r = np.asarray(v, dtype=float)
        if r.shape != (3, 3):
            raise ValueError(f"must be 3x3, got shape {r.shape}")
        if not np.allclose(r.T @ r, np.eye(3), atol=1e-6) or np.linalg.det(r) < 0:
            raise ValueError("is not a rotation matrix (orthonormal, det +1)")
        return v

    @property
    def K(self) -> np.ndarray:  # noqa: N802 - the standard name
        """3x3 intrinsic matrix."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def dist(self) -> np.ndarray:
        """Distortion coefficients as OpenCV takes them."""
        return np.asarray(self.distortion, dtype=float)

    @property
    def r_body_cam(self) -> np.ndarray:
        """Rotation camera optical -> body FRD."""
        return np.asarray(self.R_body_cam, dtype=float)

    @property
    def t_body_cam(self) -> np.ndarray:
        """Camera centre in body axes [m]."""
        return np.asarray(self.t_body_cam_m, dtype=float)

    def normalize(self, pts_px: np.ndarray) -> np.ndarray:
        """Undistorted normalised image coordinates (x/z, y/z) of pixel points (N, 2)."""
        import cv2

        pts = np.asarray(pts_px, dtype=np.float64).reshape(-1, 1, 2)
        if len(pts) == 0:
            return np.zeros((0, 2))
        return cv2.undistortPoints(pts, self.K, self.dist).reshape(-1, 2)

    def save(self, path: str | Path) -> None:
        """Write the calibration as YAML."""
        Path(path).write_text(yaml.safe_dump(self.model_dump(), sort_keys=False))


def load_calibration(path: str | Path) -> CameraCalibration:
    """Read a calibration file; errors name the file and the field."""
    p = Path(path)
    try:
        data = yaml.safe_load(p.read_text())
    except OSError as e:
        raise VegError(f"calibration {p}: cannot read ({e.strerror})") from None
    except yaml.YAMLError as e:
        raise VegError(f"calibration {p}: not valid YAML: {e}") from None
    if not isinstance(data, dict):
        raise VegError(f"calibration {p}: expected a mapping of fields")
    try:
        return CameraCalibration.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(x) for x in first["loc"]) or "(file)"
        raise VegError(f"calibration {p}: field {loc}: {first['msg']}") from None


def sitl_calibration(model=None) -> CameraCalibration:
    """The simulated Pi Camera v2's calibration (sitl.camera.CameraModel)."""
    from sitl.camera import CameraModel

    return CameraCalibration.model_validate((model or CameraModel()).calibration())
