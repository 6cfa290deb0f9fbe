"""``veg bench vio``: VIO accuracy and cost on a recorded SITL flight.

The maze-survey mission is flown in SITL (real firmware, mocap for the FC) and recorded:
640 x 480 camera at 10 Hz (the paper's Pi Camera setting) rendered at the true pose, and the
FC's 100 Hz HIGHRES_IMU as the companion receives it. VIO (companion.vio: OpenCV front end,
GTSAM fixed-lag back end) then runs on the recording. Accuracy: position error against the
ground truth at every output (no alignment: VIO's world is the start pose, gravity from the
accelerometer at rest), RMSE, max, final, drift per metre flown. Cost: per-frame latency
(front + back end) and process memory on this machine; the paper's Pi 4 figures (ORB-SLAM3
at 10 Hz, 25 % CPU, 220 MB; Table 5 and 10) are printed beside them, not compared as if the
machines were the same. Writes results/bench/vio.{json,png}.
"""

from __future__ import annotations

import resource

import numpy as np

from companion.bench.results import RESULTS_DIR, print_provenance, print_table, write_result

PAPER = {"rate": "10 Hz", "cpu": "25-30 % of a Pi 4", "memory": "220 MB",
         "relocalizations": "1-2 per run", "accuracy": "not reported"}


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    """Record, run VIO, print the table, write JSON and the figure."""
    from companion.vio.calibration import CameraCalibration
    from companion.vio.offline import run_vio
    from sitl.record import record_flight

    w, h = (320, 240) if quick else (640, 480)
    rec = record_flight(seed=seed, width=w, height=h, workers=2)
    calib = CameraCalibration.model_validate(rec.calibration)
    arrays = rec.arrays()
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    r = run_vio(arrays, calib)
    rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    duration = float(arrays["frames_t"][-1] - arrays["frames_t"][0])
    m = {"image_width_px": w, "image_height_px": h, "frames": len(arrays["frames"]),
         "duration_s": duration, "keyframes": r.keyframes, "resets": r.resets,
         "ate_rmse_m": r.ate_rmse_m, "ate_max_m": r.ate_max_m, "final_error_m": r.final_error_m,
         "path_gt_m": r.path_gt_m, "path_vio_m": r.path_vio_m,
         "drift_pct_of_path": 100 * r.final_error_m / max(r.path_gt_m, 1e-9),
         "frame_latency_ms_mean": r.frame_latency_ms_mean,
         "frame_latency_ms_p95": r.frame_latency_ms_p95,
         "max_rate_hz_this_machine": 1000.0 / r.frame_latency_ms_mean,
         "peak_rss_growth_mb": (rss1 - rss0) / 1024.0, "stage_offline_recording": 1}
    print_table(
        f"veg bench vio: maze survey recorded in SITL, {w}x{h} @ 10 Hz + 100 Hz IMU",
        ["metric", "Veg (this run)", "paper (ORB-SLAM3 on a Pi 4)"],
        [["position error RMSE / max", f"{r.ate_rmse_m:.3f} / {r.ate_max_m:.3f} m",
          PAPER["accuracy"]],
         ["final error (drift)", f"{r.final_error_m:.3f} m "
                                 f"({m['drift_pct_of_path']:.1f} % of {r.path_gt_m:.1f} m)", "-"],
         ["per-frame latency mean / p95", f"{r.frame_latency_ms_mean:.1f} / "
                                          f"{r.frame_latency_ms_p95:.1f} ms (this machine)",
          "-"],
         ["rate it could keep up", f"{m['max_rate_hz_this_machine']:.0f} Hz (this machine)",
          PAPER["rate"]],
         ["memory growth", f"{m['peak_rss_growth_mb']:.0f} MB", PAPER["memory"]],
         ["keyframes / resets", f"{r.keyframes} / {r.resets}", PAPER["relocalizations"]]])
    path = write_result("vio", m, seed)
    _figure(arrays, r, RESULTS_DIR / "bench" / "vio.png")
    print(f"figure: {RESULTS_DIR / 'bench' / 'vio.png'}")
    print_provenance(seed, path)
    return m


def _figure(a, r, out) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s.t_s for s in r.states])
    p = np.array([s.pos for s in r.states])
    gt = np.stack([np.interp(t, a["gt_t"], a["gt_pos"][:, k]) for k in range(3)], axis=1)
    gt -= gt[0]
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.plot(gt[:, 1], gt[:, 0], "k-", lw=1.5, label="ground truth")
    ax1.plot(p[:, 1], p[:, 0], "r-", lw=0.8, label="VIO")
    ax1.set_xlabel("east [m] (from the start)")
    ax1.set_ylabel("north [m]")
    ax1.axis("equal")
    ax1.legend()
    ax1.set_title("top view")
    ax2.plot(t, np.linalg.norm(p - gt, axis=1), "r-")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("position error [m]")
    ax2.grid(True)
    ax2.set_title(f"RMSE {r.ate_rmse_m:.3f} m, final {r.final_error_m:.3f} m")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
