"""VIO back end on a synthetic flight (points ahead, the vehicle sliding east with a known
acceleration, the IMU to match): a track that slides off its point, as KLT does along a
wall's edge, is rejected after an update and used no more, and the real landmarks keep
the estimate on the true path."""

from __future__ import annotations

import numpy as np

from companion.vio.backend import VioBackend, VioConfig
from companion.vio.calibration import sitl_calibration
from companion.vio.frontend import TrackedFrame

G = np.array([0.0, 0.0, 9.81])  # NED
ACCEL_E_M_S2 = 1.0
T_START_S = 0.6  # the vehicle rests until then
SLIDER = 1000  # the track id that slides off its point
SLIDE_PX_PER_FRAME = 12.0
SLIDER_POINT = np.array([[5.0, 2.0, -0.5]])  # in view all the way (the vehicle ends 2 m east)


def _pos(t: float) -> np.ndarray:
    """The true body position: at rest, then accelerating east."""
    dt = max(0.0, t - T_START_S)
    return np.array([0.0, 0.5 * ACCEL_E_M_S2 * dt * dt, 0.0])


def _project(calib, body_pos: np.ndarray, pts: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pixels of world points seen from the body at ``body_pos`` (level, heading north), and
    which are in front of the camera and in the image."""
    r_bc, t_bc = np.asarray(calib.r_body_cam), np.asarray(calib.t_body_cam)
    pc = (pts - (body_pos + t_bc)) @ r_bc  # world = body axes here: p_c = R_bc^T (p_b - t)
    uv = np.column_stack([calib.fx * pc[:, 0] / pc[:, 2] + calib.cx,
                          calib.fy * pc[:, 1] / pc[:, 2] + calib.cy])
    ok = (pc[:, 2] > 0.5) & (uv[:, 0] >= 0) & (uv[:, 0] < calib.width) & \
        (uv[:, 1] >= 0) & (uv[:, 1] < calib.height)
    return uv, ok


def _fly(outlier_px: float):
    calib = sitl_calibration()
    rng = np.random.default_rng(3)
    pts = np.column_stack([rng.uniform(4.0, 7.0, 60), rng.uniform(-1.5, 2.5, 60),
                           rng.uniform(-2.0, 0.5, 60)])  # a wall of points north
    vio = VioBackend(calib, VioConfig(outlier_px=outlier_px))
    t_imu, slide, last = 0.0, np.zeros(2), None
    for k, t in enumerate(np.arange(0.6, 2.65, 0.1)):
        while t_imu < t - 1e-9:
            acc = np.array([0.0, ACCEL_E_M_S2 if t_imu >= T_START_S else 0.0, 0.0])
            vio.add_imu(t_imu, np.zeros(3), acc - G)  # specific force, body = NED here
            t_imu = round(t_imu + 0.01, 6)
        uv, ok = _project(calib, _pos(t), pts)
        uv = uv + rng.normal(0.0, 0.3, uv.shape)
        ids = np.flatnonzero(ok)
        px = uv[ok]
        if t > 1.6:  # the slider: on its point until then, then drifting off it
            slide += (0.0, SLIDE_PX_PER_FRAME)
        s_uv, s_ok = _project(calib, _pos(t), SLIDER_POINT)
        if s_ok[0]:
            ids = np.append(ids, SLIDER)
            px = np.vstack([px, s_uv[0] + slide])
        # the median image motion since the last (key)frame: the back end's rest test
        parallax = float(np.median(np.linalg.norm(uv[ok] - last[ok], axis=1))) \
            if last is not None else 0.0
        last = uv
        tf = TrackedFrame(k, float(t), ids.astype(np.int64), px, calib.normalize(px),
                          np.full(len(ids), k), True, len(ids), 0, 0, 0, 0, parallax, 0.0)
        state = vio.add_frame(tf)
    return vio, state


def test_a_track_that_slides_off_its_point_is_rejected_and_not_used_again():
    vio, state = _fly(outlier_px=10.0)
    assert vio.rejected(SLIDER)
    assert vio.outliers <= 3  # the real landmarks stay (noise 0.3 px against a 10 px gate)
    assert SLIDER not in vio.landmarks_with_ids([SLIDER])[1]
    assert np.linalg.norm(state.pos - _pos(state.t_s)) < 0.1
    assert state.tracking == "ok" and vio.reset_counter == 0


def test_without_the_gate_the_slider_stays_a_landmark():
    """The same flight with the gate opened: the slider is never rejected (so the test
    above measures the gate, not the flight)."""
    vio, _ = _fly(outlier_px=1e9)
    assert not vio.rejected(SLIDER)
    assert SLIDER in vio.landmarks_with_ids([SLIDER])[1]
