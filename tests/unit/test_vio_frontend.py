"""VIO front end on a synthetic textured plane seen by a moving camera (exact ground truth
by homography), calibration files, and camera sources."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from companion.errors import VegError
from companion.vio.calibration import CameraCalibration, load_calibration, sitl_calibration
from companion.vio.frontend import FeatureTracker
from companion.vio.sources import Frame, V4L2Source, VideoFileSource, read_timestamps

W, H = 640, 480
F = 500.0
K = np.array([[F, 0, W / 2], [0, F, H / 2], [0, 0, 1]])
BIG = (1800, 1400)  # the texture, seen by a wide reference camera with the same focal length
K_BIG = np.array([[F, 0, BIG[0] / 2], [0, F, BIG[1] / 2], [0, 0, 1]])
DEPTH_M = 3.0


def _calib() -> CameraCalibration:
    return CameraCalibration(width=W, height=H, fx=F, fy=F, cx=W / 2, cy=H / 2,
                             R_body_cam=np.eye(3).tolist(), t_body_cam_m=[0, 0, 0])


@pytest.fixture(scope="module")
def texture():
    rng = np.random.default_rng(3)
    img = cv2.GaussianBlur(rng.random((BIG[1], BIG[0])).astype(np.float32), (0, 0), 3)
    img = (img - img.min()) / (img.max() - img.min()) * 200
    for _ in range(300):  # corners
        x, y = rng.integers(0, BIG[0] - 40), rng.integers(0, BIG[1] - 40)
        cv2.rectangle(img, (int(x), int(y)), (int(x + rng.integers(8, 40)),
                      int(y + rng.integers(8, 40))), float(rng.integers(0, 255)), -1)
    return img.astype(np.uint8)


def _rot_y(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def _homography(r, t):
    """Plane z = DEPTH_M of the reference camera -> image of a camera X1 = R X0 + t."""
    n = np.array([[0.0, 0.0, 1.0]])
    return K @ (r - np.asarray(t).reshape(3, 1) @ n / DEPTH_M) @ np.linalg.inv(K_BIG)


def _view(texture, r, t):
    return cv2.warpPerspective(texture, _homography(r, t), (W, H), flags=cv2.INTER_LINEAR)


def _poses(n, step_m=0.04, yaw_step=0.004):
    return [(_rot_y(k * yaw_step), np.array([-k * step_m, 0.0, 0.0])) for k in range(n)]


def test_tracks_follow_the_true_image_motion(texture):
    tr = FeatureTracker(_calib())
    first_seen: dict[int, tuple[int, np.ndarray]] = {}
    errors = []
    poses = _poses(12)
    out = None
    for k, (r, t) in enumerate(poses):
        out = tr.process(Frame(k, k * 0.1, _view(texture, r, t)))
        for tid, p in zip(out.ids, out.px, strict=True):
            if int(tid) not in first_seen:
                first_seen[int(tid)] = (k, p)
                continue
            k0, p0 = first_seen[int(tid)]
            h = _homography(*poses[k]) @ np.linalg.inv(_homography(*poses[k0]))
            q = h @ np.array([p0[0], p0[1], 1.0])
            errors.append(np.linalg.norm(q[:2] / q[2] - p))
    assert len(out.ids) >= 150 and out.n_tracked >= 120
    assert np.median(errors) < 0.3 and np.percentile(errors, 95) < 1.5
    assert (out.ages >= 5).sum() > 80  # tracks live across frames, ids are stable


def test_features_spread_over_the_grid(texture):
    out = FeatureTracker(_calib()).process(Frame(0, 0.0, _view(texture, np.eye(3),
                                                               np.zeros(3))))
    cols = np.clip((out.px[:, 0] * 4 // W).astype(int), 0, 3)
    rows = np.clip((out.px[:, 1] * 3 // H).astype(int), 0, 2)
    counts = np.bincount(rows * 4 + cols, minlength=12)
    assert counts.min() >= 8  # every cell of the 4 x 3 grid has corners


def test_top_up_goes_to_the_cells_that_lost_their_tracks(texture):
    """Corners are detected only where tracks are missing: a full cell gets none, a cell
    that lost its tracks gets its share back."""
    tr = FeatureTracker(_calib())
    img = _view(texture, np.eye(3), np.zeros(3))

    def cell_of(px):  # index of the 4 x 3 grid cell, row-major
        return np.clip((px[:, 0] * 4 // W).astype(int), 0, 3) + \
            4 * np.clip((px[:, 1] * 3 // H).astype(int), 0, 2)

    existing = tr._detect(img, np.zeros((0, 2), np.float32), tr.cfg.max_features)
    cell = cell_of(existing)
    share = int(np.ceil(tr.cfg.max_features / 12))
    assert np.all(np.bincount(cell, minlength=12) <= share)
    kept = existing[cell != 5]  # cell (col 1, row 1) lost its tracks
    new = tr._detect(img, kept, tr.cfg.max_features - len(kept))
    new_cell = cell_of(new)
    full = [c for c in range(12) if c != 5 and (cell == c).sum() >= share]
    assert len(full) >= 6
    assert (new_cell == 5).sum() >= share // 2
    assert not np.isin(new_cell, full).any()


def test_an_independently_moving_patch_is_rejected_by_the_epipolar_check(texture):
    tr = FeatureTracker(_calib())
    poses = _poses(3, step_m=0.06)
    rejected = 0
    for k, (r, t) in enumerate(poses):
        img = _view(texture, r, t)
        if k == 2:  # a patch that slides down on its own (a person walking by)
            patch = img[100:260, 400:560].copy()
            img = img.copy()
            img[112:272, 400:560] = patch
        out = tr.process(Frame(k, k * 0.1, img))
        rejected += out.n_rejected_epipolar + out.n_rejected_fb
    assert rejected >= 10
    inside = (out.px[:, 0] > 410) & (out.px[:, 0] < 550) & (out.px[:, 1] > 125) & \
        (out.px[:, 1] < 260) & (out.ages > 0)
    assert inside.sum() <= 3  # the patch's old tracks are gone (new ones may start there)


def test_keyframes_on_parallax_and_on_time(texture):
    tr = FeatureTracker(_calib())
    still = _view(texture, np.eye(3), np.zeros(3))
    rng = np.random.default_rng(0)

    def exposure():  # a still camera: the same view, new sensor noise each frame
        return np.clip(still + rng.normal(0.0, 2.0, still.shape), 0, 255).astype(np.uint8)

    kfs = [tr.process(Frame(k, k * 0.1, exposure())).keyframe for k in range(25)]
    assert kfs[0] and sum(kfs) == 3  # at 0, 1.1 and 2.2 s: the time rule only
    tr = FeatureTracker(_calib())
    moving = [tr.process(Frame(k, k * 0.1, _view(texture, r, t))).keyframe
              for k, (r, t) in enumerate(_poses(10, step_m=0.05))]
    assert 2 <= sum(moving) <= 6  # ~8 px per frame: a keyframe every few frames


def test_a_frozen_frame_gives_no_tracks_and_tracking_resumes_after_it(texture):
    tr = FeatureTracker(_calib())
    views = [_view(texture, r, t) for r, t in _poses(3)]
    first = tr.process(Frame(0, 0.0, views[0]))
    second = tr.process(Frame(1, 0.1, views[1]))
    frozen = tr.process(Frame(2, 0.2, views[1].copy()))  # the same buffer again
    assert len(frozen.ids) == 0 and not frozen.keyframe and frozen.stats["frozen"]
    after = tr.process(Frame(3, 0.3, views[2]))
    assert len(first.ids) > 50
    # the tracks of the last real frame go on: most ids survive the frozen one
    assert len(np.intersect1d(after.ids, second.ids)) > 0.8 * len(second.ids)


def test_calibration_file_round_trip_and_errors(tmp_path):
    c = sitl_calibration()
    p = tmp_path / "cam.yaml"
    c.save(p)
    back = load_calibration(p)
    assert np.allclose(back.K, c.K) and np.allclose(back.r_body_cam, c.r_body_cam)
    pts = np.array([[c.cx, c.cy], [c.cx + c.fx, c.cy]])
    assert np.allclose(back.normalize(pts), [[0, 0], [1, 0]], atol=1e-9)
    bad = tmp_path / "bad.yaml"
    bad.write_text(p.read_text().replace("fx:", "fx: -1\nfx_old:"))
    with pytest.raises(VegError, match=r"bad\.yaml: field"):
        load_calibration(bad)
    rot = tmp_path / "rot.yaml"
    rot.write_text(p.read_text().replace("- 1.0\n", "- 2.0\n", 1))
    with pytest.raises(VegError, match=r"R_body_cam: .*rotation"):
        load_calibration(rot)


def test_video_file_source_needs_matching_timestamps(tmp_path, texture):
    video = tmp_path / "clip.avi"
    w = cv2.VideoWriter(str(video), cv2.VideoWriter_fourcc(*"MJPG"), 10, (W, H))
    for r, t in _poses(5):
        w.write(cv2.cvtColor(_view(texture, r, t), cv2.COLOR_GRAY2BGR))
    w.release()
    stamps = tmp_path / "clip.txt"
    stamps.write_text("# frame,t\n" + "".join(f"{i},{1.0 + 0.1 * i:.3f}\n" for i in range(5)))
    src = VideoFileSource(video, stamps)
    frames = [src.read() for _ in range(6)]
    assert [f.t_s for f in frames[:5]] == pytest.approx([1.0, 1.1, 1.2, 1.3, 1.4])
    assert frames[5] is None and frames[0].image.shape == (H, W)
    short = tmp_path / "short.txt"
    short.write_text("1.0\n1.1\n")
    with pytest.raises(VegError, match=r"5 frames but .* 2 timestamps"):
        VideoFileSource(video, short)
    back = tmp_path / "back.txt"
    back.write_text("1.0\n0.9\n")
    with pytest.raises(VegError, match="not increasing at frame 2"):
        read_timestamps(back)
    with pytest.raises(VegError, match="no such device"):
        V4L2Source("/dev/video-not-here")
