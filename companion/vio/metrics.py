"""Trajectory accuracy metrics for VIO, computed with evo (Grupp, "evo: Python package for
the evaluation of odometry and SLAM", 2017), the field's standard tool.

* ATE (absolute trajectory error, Sturm et al., IROS 2012): position error RMSE after the
  estimate is aligned to the ground truth by the least-squares rigid transform (SE3,
  Umeyama 1991 without scale: a metric estimator must get the scale itself) or similarity
  (Sim3, with scale: what is left is the shape error, the only fair score for a monocular
  method without metric scale).
* Scale error: how far the estimate's scale is from the truth's, |1/s - 1| in percent, s the
  Sim3 fit's scale (estimate x s ~ truth: an estimate twice too large is 100 %).
* RPE (relative pose error): translation error over every pair of poses ``delta_m`` metres
  of path apart, so that a drift early in the flight is not counted at every later pose.
* Unaligned error: the estimate as the FC receives it, no fitting at all (the estimator
  was given the start pose, as the vehicle knows its home point).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

import numpy as np


@dataclass(frozen=True)
class TrajectoryErrors:
    """The accuracy of one estimated trajectory against the ground truth [m, %]."""

    poses: int  # estimate poses matched to ground-truth poses
    unaligned_rmse_m: float  # nan where the estimate has no metric scale
    ate_se3_rmse_m: float  # nan where the estimate has no metric scale
    ate_se3_max_m: float
    ate_sim3_rmse_m: float
    scale_error_pct: float  # |1/s - 1| of the Sim3 fit (estimate x s ~ truth)
    rpe_trans_rmse_m: float  # over pose pairs delta_m of path apart (SE3 frame)
    rpe_delta_m: float

    def as_dict(self, prefix: str = "") -> dict[str, float]:
        """Flat, prefixed for a benchmark's JSON."""
        return {prefix + k: float(v) for k, v in asdict(self).items()}


def _traj(t_s: np.ndarray, pos: np.ndarray, q_wxyz: np.ndarray):
    from evo.core.trajectory import PoseTrajectory3D

    q = np.asarray(q_wxyz, dtype=float)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    return PoseTrajectory3D(positions_xyz=np.asarray(pos, dtype=float),
                            orientations_quat_wxyz=q, timestamps=np.asarray(t_s, dtype=float))


def _associate(est_t_s, est_pos, est_q, gt_t_s, gt_pos, gt_q, max_dt_s: float):
    """The estimate's poses and the ground-truth poses nearest in time (evo's nearest-time
    association); ValueError when fewer than three match."""
    from evo.core import sync

    est = _traj(est_t_s, est_pos, est_q)
    ref = _traj(gt_t_s, gt_pos, gt_q)
    try:
        ref, est = sync.associate_trajectories(ref, est, max_diff=max_dt_s)
        matched = est.num_poses
    except sync.SyncException:
        matched = 0
    if matched < 3:
        raise ValueError(f"only {matched} estimate poses within {max_dt_s} s of a "
                         "ground-truth pose: nothing to align")
    return est, ref


def aligned_positions(est_t_s: np.ndarray, est_pos: np.ndarray, est_q: np.ndarray,
                      gt_t_s: np.ndarray, gt_pos: np.ndarray, gt_q: np.ndarray, *,
                      correct_scale: bool, max_dt_s: float = 0.02) -> np.ndarray:
    """The estimate's positions after the SE3 (or, ``correct_scale``, Sim3) fit to the
    ground truth: for plots. Arguments as :func:`trajectory_errors`."""
    est, ref = _associate(est_t_s, est_pos, est_q, gt_t_s, gt_pos, gt_q, max_dt_s)
    est.align(ref, correct_scale=correct_scale)
    return est.positions_xyz


def trajectory_errors(est_t_s: np.ndarray, est_pos: np.ndarray, est_q: np.ndarray,
                      gt_t_s: np.ndarray, gt_pos: np.ndarray, gt_q: np.ndarray, *,
                      metric_scale: bool = True, rpe_delta_m: float = 1.0,
                      max_dt_s: float = 0.02) -> TrajectoryErrors:
    """Score an estimated trajectory against the ground truth.

    Parameters
    ----------
    est_t_s, est_pos, est_q
        Estimate: times [s], positions (N, 3) [m] and quaternions (N, 4) w-x-y-z.
    gt_t_s, gt_pos, gt_q
        Ground truth, same world frame and clock, sampled at least as often as the
        estimate.
    metric_scale
        False for an estimator without metric scale (monocular VO): the unaligned, SE3 and
        scale-error figures are then meaningless and reported as nan; RPE is taken after the
        Sim3 fit.
    rpe_delta_m
        Path length between the two poses of each RPE pair.
    max_dt_s
        Largest time difference for an estimate pose to be matched to a ground-truth pose.

    Returns
    -------
    TrajectoryErrors

    Raises
    ------
    ValueError
        Fewer than three poses could be matched (nothing to align).
    """
    import copy

    from evo.core import metrics
    from evo.core.units import Unit

    est, ref = _associate(est_t_s, est_pos, est_q, gt_t_s, gt_pos, gt_q, max_dt_s)
    unaligned = float(np.sqrt(np.mean(np.sum((est.positions_xyz - ref.positions_xyz) ** 2,
                                             axis=1))))

    def ape(traj) -> tuple[float, float]:
        m = metrics.APE(metrics.PoseRelation.translation_part)
        m.process_data((ref, traj))
        return m.get_statistic(metrics.StatisticsType.rmse), m.get_statistic(
            metrics.StatisticsType.max)

    se3 = copy.deepcopy(est)
    se3.align(ref, correct_scale=False)
    sim3 = copy.deepcopy(est)
    _, _, scale = sim3.align(ref, correct_scale=True)
    se3_rmse, se3_max = ape(se3)
    sim3_rmse, _ = ape(sim3)
    rpe = metrics.RPE(metrics.PoseRelation.translation_part, delta=rpe_delta_m,
                      delta_unit=Unit.meters, rel_delta_tol=0.2, all_pairs=True)
    try:
        rpe.process_data((ref, se3 if metric_scale else sim3))
        rpe_rmse = rpe.get_statistic(metrics.StatisticsType.rmse)
    except metrics.MetricsException:  # a path shorter than delta_m: no pairs
        rpe_rmse = float("nan")
    nan = float("nan")
    return TrajectoryErrors(
        poses=est.num_poses,
        unaligned_rmse_m=unaligned if metric_scale else nan,
        ate_se3_rmse_m=float(se3_rmse) if metric_scale else nan,
        ate_se3_max_m=float(se3_max) if metric_scale else nan,
        ate_sim3_rmse_m=float(sim3_rmse),
        scale_error_pct=100.0 * abs(1.0 / float(scale) - 1.0) if metric_scale else nan,
        rpe_trans_rmse_m=float(rpe_rmse), rpe_delta_m=rpe_delta_m)
