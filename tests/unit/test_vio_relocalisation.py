"""VIO relocalisation: the keyframe database recognises a place seen before and gives the
camera pose from it, on an exactly rendered scene (a textured wall, each view rendered by
ray casting: the true pose of every view and the true position of every point are known).
Then VIO through a camera blackout, end to end (front end, GTSAM back end, keyframe
database) in front of that wall with a synthetic IMU: during the blackout the
accelerometer's bias steps (what the estimator cannot see without the camera), so the IMU
alone drifts; when the wall is seen again, relocalisation brings the estimate back onto the
map, and without it the drift stays."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion.vio.calibration import sitl_calibration
from companion.vio.estimator import MAP_MIN_OBS, VioEstimator
from companion.vio.relocalisation import KeyframeDatabase
from companion.vio.sources import Frame

WALL_NORTH_M = 4.0  # a wall facing the camera, x = 4 m (NED)
TEX_PX_PER_M = 120.0


def _texture(seed: int) -> np.ndarray:
    import cv2

    rng = np.random.default_rng(seed)
    tex = rng.random((150, 250)).astype(np.float32)
    tex = cv2.resize(tex, (1500, 900), interpolation=cv2.INTER_CUBIC)
    tex = cv2.GaussianBlur(tex, (0, 0), 2.0)
    return cv2.normalize(tex, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)


def _ray_wall(calib, r_wb: np.ndarray, pos: np.ndarray, px: np.ndarray) -> np.ndarray:
    """World points where pixel rays meet the wall."""
    rays_c = np.column_stack([(px[:, 0] - calib.cx) / calib.fx, (px[:, 1] - calib.cy) / calib.fy,
                              np.ones(len(px))])
    r_wc = r_wb @ calib.r_body_cam
    origin = pos + r_wb @ calib.t_body_cam
    rays_w = rays_c @ r_wc.T
    s = (WALL_NORTH_M - origin[0]) / rays_w[:, 0]
    return origin + rays_w * s[:, None]


def _render(calib, tex: np.ndarray, r_wb: np.ndarray, pos: np.ndarray) -> np.ndarray:
    import cv2

    w, h = 320, 240
    u, v = np.meshgrid(np.arange(w, dtype=float), np.arange(h, dtype=float))
    pts = _ray_wall(calib, r_wb, pos, np.column_stack([u.ravel(), v.ravel()]))
    # texture coordinates: east (y) across, down (z) along the rows, centred on the wall
    map_x = (pts[:, 1] * TEX_PX_PER_M + tex.shape[1] / 2).reshape(h, w).astype(np.float32)
    map_y = (pts[:, 2] * TEX_PX_PER_M + tex.shape[0] / 2).reshape(h, w).astype(np.float32)
    return cv2.remap(tex, map_x, map_y, cv2.INTER_LINEAR)


@pytest.fixture(scope="module")
def calib():
    c = sitl_calibration()
    s = 0.5  # the 320 x 240 camera
    return c.model_copy(update={"width": 320, "height": 240, "fx": c.fx * s, "fy": c.fy * s,
                                "cx": c.cx * s, "cy": c.cy * s})


def _pose(yaw_deg: float, pos) -> tuple[np.ndarray, np.ndarray]:
    return Rotation.from_euler("ZYX", [yaw_deg, 0.0, 0.0], degrees=True).as_matrix(), \
        np.asarray(pos, float)


def _stored(calib, tex) -> tuple[KeyframeDatabase, np.ndarray]:
    import cv2

    db = KeyframeDatabase(calib)
    for kf, (yaw, pos) in enumerate([(0.0, (0.0, 0.0, -1.0)), (3.0, (0.2, 0.1, -1.0))]):
        r_wb, p = _pose(yaw, pos)
        img = _render(calib, tex, r_wb, p)
        px = cv2.goodFeaturesToTrack(img, 150, 0.01, 8).reshape(-1, 2)
        ids = np.arange(len(px)) + 1000 * kf
        assert db.add(kf, float(kf), img, px, ids, _ray_wall(calib, r_wb, p, px), p) > 50
    return db, img


def test_a_place_seen_before_gives_the_camera_pose(calib):
    import cv2

    tex = _texture(1)
    db, _ = _stored(calib, tex)
    r_wb, pos = _pose(-4.0, (0.5, -0.3, -1.15))  # nearer the wall, lower, turned
    img = _render(calib, tex, r_wb, pos)
    px = cv2.goodFeaturesToTrack(img, 150, 0.01, 8).reshape(-1, 2)
    ids = np.arange(len(px)) + 5000
    found = db.query(img, px, ids, r_wb)
    assert found is not None
    assert np.linalg.norm(found.pos_ned_m - pos) < 0.05
    angle = Rotation.from_matrix(found.r_world_body.T @ r_wb).magnitude()
    assert np.degrees(angle) < 1.0
    assert found.inliers >= 20 and found.reprojection_px < 2.0
    # the inliers name the query's tracks (or -1 for other corners) and the stored points
    tracks = [s for s in found.seeds if s[0] >= 0]
    assert tracks and all(5000 <= s[0] < 5000 + len(px) for s in tracks)
    for _, pix, pt in found.seeds:
        truth = _ray_wall(calib, r_wb, pos, np.asarray(pix, float)[None, :])[0]
        assert np.linalg.norm(truth - pt) < 0.05


def test_a_pose_that_disagrees_with_gravity_is_refused(calib):
    import cv2

    tex = _texture(1)
    db, _ = _stored(calib, tex)
    r_wb, pos = _pose(0.0, (0.3, 0.0, -1.0))
    img = _render(calib, tex, r_wb, pos)
    px = cv2.goodFeaturesToTrack(img, 150, 0.01, 8).reshape(-1, 2)
    tilted = Rotation.from_euler("ZYX", [0.0, 0.0, 20.0], degrees=True).as_matrix()
    assert db.query(img, px, np.arange(len(px)), tilted) is None  # IMU: rolled 20 deg
    assert db.query(img, px, np.arange(len(px)), r_wb) is not None


def test_an_unknown_place_is_not_recognised(calib):
    import cv2

    db, _ = _stored(calib, _texture(1))
    r_wb, pos = _pose(0.0, (0.3, 0.0, -1.0))
    img = _render(calib, _texture(2), r_wb, pos)  # another wall
    px = cv2.goodFeaturesToTrack(img, 150, 0.01, 8).reshape(-1, 2)
    assert db.query(img, px, np.arange(len(px)), r_wb) is None
    assert KeyframeDatabase(calib).query(img, px, np.arange(len(px)), r_wb) is None  # empty


def test_the_oldest_keyframes_are_dropped_with_their_landmarks(calib):
    from companion.vio.relocalisation import RelocConfig

    tex = _texture(1)
    db = KeyframeDatabase(calib, RelocConfig(max_keyframes=2))
    r_wb, p = _pose(0.0, (0.0, 0.0, -1.0))
    img = _render(calib, tex, r_wb, p)
    px = np.array([[100.0, 100.0], [150.0, 120.0], [200.0, 90.0]])
    pts = _ray_wall(calib, r_wb, p, px)
    for kf in range(3):
        db.add(kf, float(kf), img, px, np.arange(3) + 10 * kf, pts, p)
    assert len(db) == 2 and db.landmarks == 6  # keyframe 0 and its 3 landmarks gone


G = np.array([0.0, 0.0, 9.81])  # NED gravity [m/s^2]
BLACKOUT_S = (6.0, 9.0)
BIAS_STEP_M_S2 = np.array([0.25, -0.2, 0.0])  # from the blackout on


def _pos(t: float) -> np.ndarray:
    """At rest until 1.5 s, then a slow figure in front of the wall (up to 0.5 m, level,
    heading north), starting from rest (its velocity continuous: the IMU is differentiated
    from it)."""
    w = np.array([0.9, 1.3, 0.7])
    amp = np.array([0.2, 0.25, 0.05])
    tau = max(t - 1.5, 0.0)
    return np.array([0.0, 0.0, -1.0]) + amp * (1.0 - np.cos(w * tau))


def _fly(calib, relocalise: bool, seed: int = 0):
    rng = np.random.default_rng(seed)
    tex = _texture(3)
    est = VioEstimator(calib, origin_ned=(0.0, 0.0, -1.0), relocalise=relocalise,
                       map_points=True)
    truth, out = [], []
    t_imu = 0.0
    # the IMU's acceleration by differentiating the positions the camera is rendered at
    for k in range(int(14.0 * 10)):
        t_frame = k * 0.1
        while t_imu <= t_frame + 1e-9:
            acc = (_pos(t_imu + 1e-3) - 2 * _pos(t_imu) + _pos(t_imu - 1e-3)) / 1e-6
            f = acc - G  # specific force, body = world (level, heading north)
            if t_imu >= BLACKOUT_S[0]:
                f = f + BIAS_STEP_M_S2
            est.add_imu(t_imu, rng.normal(0.0, 1e-3, 3), f + rng.normal(0.0, 1e-2, 3))
            t_imu = round(t_imu + 0.01, 6)
        p = _pos(t_frame)
        img = _render(calib, tex, np.eye(3), p)
        if BLACKOUT_S[0] <= t_frame < BLACKOUT_S[1]:
            img = np.zeros_like(img)
        else:
            img = np.clip(img + rng.normal(0.0, 2.0, img.shape), 0, 255).astype(np.uint8)
        o = est.frame(Frame(k, t_frame, img))
        if o is not None:
            out.append(o)
            truth.append(p)
    err = np.array([np.linalg.norm(o.state.pos - p) for o, p in zip(out, truth, strict=True)])
    t = np.array([o.state.t_s for o in out])
    est.outputs = out
    return est, t, err


@pytest.mark.slow  # two 14 s flights through the estimator: ~10 s
def test_relocalisation_removes_the_drift_of_a_blackout(calib):
    with_db, t, err = _fly(calib, relocalise=True)
    without, t2, err2 = _fly(calib, relocalise=False)
    assert np.array_equal(t, t2)
    before, end = t < BLACKOUT_S[0], t >= BLACKOUT_S[1] + 3.0
    assert err[before].max() < 0.05 and err2[before].max() < 0.05  # both track the wall
    assert err2[t < BLACKOUT_S[1]].max() > 0.5  # the IMU alone drifted in the blackout
    assert without.relocalisations == 0 and err2[end].mean() > 0.3  # and the drift stays
    assert with_db.relocalisations >= 1
    e = with_db.reloc_events[0]
    # found at once, from a place seen before the blackout; the jump was big enough to reset
    assert BLACKOUT_S[1] <= e.t_s < BLACKOUT_S[1] + 1.0 and e.keyframe_t_s < BLACKOUT_S[0]
    assert e.applied and e.inliers >= 20 and with_db.backend.reset_counter == 1
    # the query ran after the keyframe's pose had gone (VioEstimator.idle): that output kept
    # the state sent, and the next frame's reports the reset and carries it
    sent = {o.state.t_s: o for o in with_db.outputs}
    reported = [o for o in with_db.outputs if o.relocalised is not None]
    assert sent[e.t_s].state.reset_counter == 0 and sent[e.t_s].relocalised is None
    assert reported[0].relocalised is e and reported[0].state.t_s == pytest.approx(e.t_s + 0.1)
    assert reported[0].state.reset_counter == 1
    assert err[end].mean() < 0.2 and err[end].mean() < 0.5 * err2[end].mean()
    # the map points handed to the mapping module lie on the wall, with their counts
    before_out = [o for o in with_db.outputs if o.state.t_s < BLACKOUT_S[0]]
    pts = np.concatenate([o.map_points for o in before_out])
    obs = np.concatenate([o.map_point_obs for o in before_out])
    assert len(pts) > 50 and len(obs) == len(pts) and obs.min() >= MAP_MIN_OBS
    assert np.median(np.abs(pts[:, 0] - WALL_NORTH_M)) < 0.05
