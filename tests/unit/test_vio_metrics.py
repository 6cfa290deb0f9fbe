"""VIO bench metrics (evo) and the vision-only baseline, on synthetic trajectories and a
synthetic scene whose answers are known."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from companion.vio.frontend import TrackedFrame
from companion.vio.metrics import trajectory_errors
from companion.vio.vo_baseline import FrameToFrameVO


def _loop(n: int = 200):
    t = np.arange(n) * 0.1
    pos = np.stack([3 * np.cos(t / 3), 2 * np.sin(t / 3), -1 - 0.05 * t], axis=1)
    q = Rotation.from_euler("z", t[:, None] / 3).as_quat(scalar_first=True)
    return t, pos, q


def test_sim3_alignment_removes_a_similarity_and_reports_its_scale():
    t, gt, gq = _loop()
    rot = Rotation.from_euler("xyz", [0.1, 0.2, 0.5])
    est = 2.0 * rot.apply(gt) + [1.0, 2.0, 3.0]
    eq = (rot * Rotation.from_quat(gq, scalar_first=True)).as_quat(scalar_first=True)
    e = trajectory_errors(t, est, eq, t, gt, gq, metric_scale=False)
    assert e.ate_sim3_rmse_m < 1e-9
    assert math.isnan(e.ate_se3_rmse_m) and math.isnan(e.unaligned_rmse_m)
    assert math.isnan(e.scale_error_pct)  # an arbitrary scale has no error to report
    # the same estimate claimed metric: SE3 cannot undo the factor 2, Sim3 names it
    m = trajectory_errors(t, est, eq, t, gt, gq, metric_scale=True)
    assert m.ate_se3_rmse_m > 0.5
    assert m.scale_error_pct == pytest.approx(100.0, abs=1e-6)  # twice too large


def test_noise_shows_in_ate_and_rpe_at_its_size():
    t, gt, gq = _loop()
    rng = np.random.default_rng(3)
    est = gt + rng.normal(0.0, 0.05, gt.shape)
    e = trajectory_errors(t, est, gq, t, gt, gq)
    expect = 0.05 * math.sqrt(3)  # RMSE of a 3-D isotropic error
    assert e.ate_se3_rmse_m == pytest.approx(expect, rel=0.15)
    assert e.unaligned_rmse_m == pytest.approx(expect, rel=0.15)
    assert e.rpe_trans_rmse_m == pytest.approx(expect * math.sqrt(2), rel=0.25)
    assert e.scale_error_pct < 2.0
    assert e.poses == len(t)


def test_a_drift_counts_in_ate_but_rpe_sees_only_its_rate():
    t, gt, gq = _loop()
    drift = np.zeros_like(gt)
    drift[100:, 0] = 0.5  # one 0.5 m jump half way
    e = trajectory_errors(t, gt + drift, gq, t, gt, gq)
    assert e.unaligned_rmse_m > 0.3
    assert e.rpe_trans_rmse_m < e.unaligned_rmse_m


def test_unmatched_times_are_refused():
    t, gt, gq = _loop(10)
    with pytest.raises(ValueError, match="nothing to align"):
        trajectory_errors(t + 100.0, gt, gq, t, gt, gq)


def _frames(centres, r_wc, points, calib_f=500.0, noise_px=0.0, seed=0):
    """Keyframes of a pinhole camera at the given poses looking at ``points``."""
    rng = np.random.default_rng(seed)
    out = []
    for k, (c, r) in enumerate(zip(centres, r_wc, strict=True)):
        x = (r.T @ (points - c).T).T
        vis = x[:, 2] > 0.5
        norm = x[vis, :2] / x[vis, 2:3] + rng.normal(0, noise_px / calib_f, (vis.sum(), 2))
        ids = np.flatnonzero(vis)
        out.append(TrackedFrame(k, 0.1 * k, ids, norm * calib_f + 320.0, norm,
                                np.zeros(len(ids), int), True, len(ids), 0, 0, 0, 0, 0.0, 0.0))
    return out


def test_visual_odometry_recovers_the_path_up_to_scale():
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-6, 6, 400), rng.uniform(-4, 4, 400),
                              rng.uniform(6, 14, 400)])  # a wall of points ahead (camera +z)
    n = 16  # 0.2 m between keyframes, 6-14 m from the points: ~10 px of parallax
    s = np.linspace(0, 1, n)
    centres = np.column_stack([3 * s, 0.5 * np.sin(4 * s), 0.3 * s])
    r_wc = [Rotation.from_euler("y", 0.2 * v).as_matrix() for v in s]
    vo = FrameToFrameVO()
    for f in _frames(centres, r_wc, points, noise_px=0.3):
        vo.process(f)
    assert vo.losses == 0 and len(vo.traj.pos) == n
    q = Rotation.from_matrix(np.array(vo.traj.rot)).as_quat(scalar_first=True)
    gq = Rotation.from_matrix(np.array(r_wc)).as_quat(scalar_first=True)
    e = trajectory_errors(np.array(vo.traj.t_s), np.array(vo.traj.pos), q,
                          0.1 * np.arange(n), centres, gq, metric_scale=False)
    path = float(np.sum(np.linalg.norm(np.diff(centres, axis=0), axis=1)))
    assert e.ate_sim3_rmse_m < 0.03 * path  # shape right to a few percent of the path
    # the scale chain holds: the first step is the unit, the whole path is in proportion
    step0 = np.linalg.norm(centres[1] - centres[0])
    vo_path = float(np.sum(np.linalg.norm(np.diff(np.array(vo.traj.pos), axis=0), axis=1)))
    assert vo_path * step0 == pytest.approx(path, rel=0.1)


def test_visual_odometry_holds_still_without_parallax_and_counts_losses():
    rng = np.random.default_rng(2)
    points = np.column_stack([rng.uniform(-6, 6, 200), rng.uniform(-4, 4, 200),
                              rng.uniform(6, 14, 200)])
    still = _frames([np.zeros(3)] * 5, [np.eye(3)] * 5, points)
    vo = FrameToFrameVO()
    for f in still:
        vo.process(f)
    assert np.allclose(np.array(vo.traj.pos), 0.0) and vo.losses == 0
    # a frame that shares no track with the last one is a loss, not a guess
    away = _frames([np.zeros(3)], [np.eye(3)], points[:0] if False else points + 100.0)[0]
    away.ids = away.ids + 10_000
    vo.process(away)
    assert vo.losses == 1 and len(vo.traj.pos) == 6
