"""Run the VIO front and back end on a recording (sitl.record.VioRecording) and score it."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from companion.vio.backend import VioConfig, VioState
from companion.vio.calibration import CameraCalibration
from companion.vio.frontend import TrackerConfig
from companion.vio.sources import Frame


def tracker_config_for(width: int) -> TrackerConfig:
    """Front-end settings scaled to the image width (defaults are for 640 px)."""
    s = width / 640.0
    return TrackerConfig(max_features=int(200 * max(s, 0.75)),
                         min_distance_px=max(8, int(15 * s)), kf_parallax_px=20.0 * s)


@dataclass
class VioRun:
    """States out, and how they compare with the ground truth."""

    states: list[VioState]
    ate_rmse_m: float  # position error over every state (no alignment: same start pose)
    ate_max_m: float
    final_error_m: float
    path_gt_m: float  # over the keyframes
    path_vio_m: float
    resets: int  # reset_counter at the end: failed updates and relocalisations
    frame_latency_ms_mean: float  # frame in -> pose out (front + back end), on this machine
    frame_latency_ms_p95: float
    keyframes: int
    relocalisations: int = 0  # places recognised in the keyframe database (fused or reset)
    reloc_events: list = field(default_factory=list)  # companion.vio.estimator.RelocEvent
    reloc_ms: float = 0.0  # total time in the database (inserts and queries)
    frame_work_ms_mean: float = 0.0  # all the work per frame: the pose and then the keyframe
    # database's (VioEstimator.idle, after the pose has gone)


def run_vio(rec: dict, calib: CameraCalibration, config: VioConfig | None = None,
            relocalise: bool = True) -> VioRun:
    """Feed IMU and frames in time order to the estimator (companion.vio.estimator, as the
    companion runs it); compare positions with the ground truth.

    VIO is given the start pose (position and heading), as on the vehicle, which knows its
    home point: its world is then the ground truth's.
    """
    from companion.vio.estimator import VioEstimator
    from sitl.rigid_body import quat_to_euler

    yaw0 = float(quat_to_euler(rec["gt_q"][0])[2])
    est = VioEstimator(calib, config, origin_ned=tuple(map(float, rec["gt_pos"][0])),
                       origin_yaw_rad=yaw0, relocalise=relocalise)
    imu_t, gyro, acc = rec["imu_t"], rec["imu_gyro"], rec["imu_accel"]
    j, lat, work = 0, [], []
    for i, (t, img) in enumerate(zip(rec["frames_t"], rec["frames"], strict=True)):
        while j < len(imu_t) and imu_t[j] <= t:
            est.add_imu(float(imu_t[j]), gyro[j], acc[j])
            j += 1
        t0 = time.perf_counter()
        est.frame(Frame(i, float(t), img))
        lat.append((time.perf_counter() - t0) * 1e3)
        est.idle()  # as the companion does once the pose has gone
        work.append((time.perf_counter() - t0) * 1e3)
    vio = est.backend
    st = vio.states
    t = np.array([s.t_s for s in st])
    p = np.array([s.pos for s in st])
    gt = np.stack([np.interp(t, rec["gt_t"], rec["gt_pos"][:, k]) for k in range(3)], axis=1)
    err = np.linalg.norm(p - gt, axis=1)

    def length(x):
        return float(np.sum(np.linalg.norm(np.diff(x, axis=0), axis=1)))

    kf = np.array([s.keyframe for s in st])
    return VioRun(st, float(np.sqrt(np.mean(err ** 2))), float(err.max()), float(err[-1]),
                  length(gt[kf]), length(p[kf]), vio.reset_counter, float(np.mean(lat)),
                  float(np.percentile(lat, 95)), sum(s.keyframe for s in st),
                  est.relocalisations, list(est.reloc_events), est.reloc_ms,
                  float(np.mean(work)))
