"""``veg bench vio``: VIO accuracy and cost on recorded SITL flights, beside a vision-only
baseline.

Each scenario flies a world's survey mission in SITL (real firmware, mocap for the FC: VIO
is scored offline, it does not steer) and records it: the camera at 10 Hz (the paper's Pi
Camera rate) rendered at the true pose, the FC's 100 Hz HIGHRES_IMU as the companion gets it.
Scenarios: the maze slow (0.5 m/s) and aggressive (1.0 m/s), the hall (0.8 m/s), the open
field (1.5 m/s); each flight is recorded for at most ``FLIGHT_S`` after take-off. On each
recording, the same front end (companion.vio.frontend) feeds

* VIO (companion.vio.backend: GTSAM fixed-lag smoother with preintegrated IMU factors),
  given the start pose as the vehicle knows its home point, and
* the vision-only baseline (companion.vio.vo_baseline: frame-to-frame monocular VO, no
  IMU, so no metric scale and no gravity).

Metrics (companion.vio.metrics, evo): ATE RMSE after SE3 alignment (no scale fitting) and
after Sim3, unaligned error (what the FC gets), RPE over 1 m of path, scale error, VIO
resets, relocalisations (places recognised in the keyframe database, companion.vio.
relocalisation), VO tracking losses; per-frame latency, mean and 95th percentile (front +
back end: how long after its image reaches VIO a pose comes out; issue 6's pose latency
<= 50 ms), all the work per frame (that and the keyframe database's, which runs once the
pose has gone: ``VioEstimator.idle``) and process CPU time per frame on one core of this
machine (OpenCV's threads off, the process pinned to one CPU), and what that is as a share
of the core at 10 Hz: the median of ``TIMING_RUNS`` runs on the recording (one with
``--quick``; the estimates are the same to the bit in each, and the JSON says so per
scenario: ``vio_same_estimates``). VIO is scored on body poses, the baseline on camera
poses (its own frame). The scenarios marked ``blackout`` are run again with the camera black for 3 s
(``BLACKOUT_S``), with relocalisation and without, on the same recording: what
relocalisation does after a tracking loss. The paper's Pi 4 figures (ORB-SLAM3 at 10 Hz,
25-30 % CPU, 220 MB; Tables 5 and 10) are printed beside, not compared as if the machines
were the same.

Then the closed loop (issue 6 item 7, companion.vio.closed_loop): VIO instead of mocap, in
the hall, the FC hovers 60 s (20 s with ``--quick``), holds its point with the lens covered
for 3 s and 5 s after, and flies a 2 m square, scored on the ground truth. Writes
results/bench/vio.json and figures results/bench/vio_<scenario>.png and vio_closed_loop.png.
"""

from __future__ import annotations

import contextlib
import itertools
import os
import resource
import time
from dataclasses import dataclass

import numpy as np

from companion.bench.results import RESULTS_DIR, print_provenance, print_table, write_result

PAPER = {"rate": "10 Hz", "cpu": "25-30 % of a Pi 4", "memory": "220 MB",
         "relocalizations": "1-2 per run", "accuracy": "not reported"}
FLIGHT_S = 60.0  # each flight recorded for this long at most after take-off [s]
CAMERA_HZ = 10.0
TIMING_RUNS = 3  # VIO and the baseline timed this many times on each recording (median)


@dataclass(frozen=True)
class Scenario:
    """One recorded flight."""

    name: str
    world: str
    speed_m_s: float
    blackout: bool = False  # also run VIO through a camera blackout on this recording


SCENARIOS = (Scenario("maze_slow", "maze", 0.5, blackout=True),
             Scenario("maze_aggressive", "maze", 1.0), Scenario("hall", "hall", 0.8, True),
             Scenario("field", "field", 1.5))
QUICK = (Scenario("maze", "maze", 0.8, blackout=True),)
BLACKOUT_S = (20.0, 23.0)  # the camera black from/to, after the first frame [s]


@contextlib.contextmanager
def _one_core():
    """Run VIO and the baseline as on one core (issue 6's "per frame on one core"): OpenCV's
    thread pool off and this thread on one CPU (GTSAM's wheel is single-threaded), restored
    after, so that ms per frame is what one core gives."""
    import cv2

    threads, cpus = cv2.getNumThreads(), os.sched_getaffinity(0)
    cv2.setNumThreads(1)
    os.sched_setaffinity(0, {min(cpus)})
    try:
        yield
    finally:
        os.sched_setaffinity(0, cpus)
        cv2.setNumThreads(threads)


def _cpu_s() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def _camera_poses(a: dict, calib) -> tuple[np.ndarray, np.ndarray]:
    """Ground-truth camera centres and orientations (w x y z) from the body poses."""
    from scipy.spatial.transform import Rotation

    r_wb = Rotation.from_quat(a["gt_q"], scalar_first=True)
    centres = a["gt_pos"] + r_wb.apply(calib.t_body_cam)
    q = (r_wb * Rotation.from_matrix(calib.r_body_cam)).as_quat(scalar_first=True)
    return centres, q


def _run_baseline(a: dict, calib) -> tuple[object, float, float]:
    """The vision-only VO on the recording: (trajectory, ms per frame, CPU ms per frame)."""
    from companion.vio.frontend import FeatureTracker
    from companion.vio.offline import tracker_config_for
    from companion.vio.sources import Frame
    from companion.vio.vo_baseline import FrameToFrameVO

    tracker = FeatureTracker(calib, tracker_config_for(calib.width))
    vo = FrameToFrameVO(focal_px=0.5 * (calib.fx + calib.fy))
    lat = []
    cpu0 = _cpu_s()
    for i, (t, img) in enumerate(zip(a["frames_t"], a["frames"], strict=True)):
        t0 = time.perf_counter()
        vo.process(tracker.process(Frame(i, float(t), img)))
        lat.append((time.perf_counter() - t0) * 1e3)
    cpu_ms = (_cpu_s() - cpu0) * 1e3 / max(len(lat), 1)
    return vo, float(np.mean(lat)), cpu_ms


def _vio_on(a: dict, calib, relocalise: bool = True, run=None) -> tuple[object, dict, dict]:
    """VIO on a recording (or its ``run`` made before): the run, its evo scores, and its
    unaligned error over time."""
    from companion.vio.metrics import trajectory_errors
    from companion.vio.offline import run_vio

    r = run if run is not None else run_vio(a, calib, relocalise=relocalise)
    vt = np.array([s.t_s for s in r.states])
    vp = np.array([s.pos for s in r.states])
    vq = np.array([s.q for s in r.states])
    scores = trajectory_errors(vt, vp, vq, a["gt_t"], a["gt_pos"], a["gt_q"])
    err = np.linalg.norm(vp - np.stack(
        [np.interp(vt, a["gt_t"], a["gt_pos"][:, k]) for k in range(3)], axis=1), axis=1)
    return r, scores.as_dict("vio_"), {"vio_t": vt, "vio": vp, "vio_err": err}


def _timed_vio(a: dict, calib, same_as=None) -> tuple[object, dict[str, float]]:
    """VIO on a recording and its per-frame times (ms): pose latency mean and 95th
    percentile, all the work, process CPU; with ``same_as`` (an earlier run on the same
    recording) whether this run's estimates equal its to the bit."""
    from companion.vio.offline import run_vio

    cpu0 = _cpu_s()
    r = run_vio(a, calib)
    cpu_ms = (_cpu_s() - cpu0) * 1e3 / max(len(a["frames"]), 1)
    same = same_as is None or (len(same_as.states) == len(r.states) and all(
        np.array_equal(x.pos, y.pos) for x, y in zip(same_as.states, r.states, strict=True)))
    return r, {"vio_same_estimates": float(same),
               "vio_frame_ms_mean": r.frame_latency_ms_mean,
               "vio_frame_ms_p95": r.frame_latency_ms_p95,
               "vio_frame_work_ms_mean": r.frame_work_ms_mean, "vio_cpu_ms_per_frame": cpu_ms}


def _blacked_out(a: dict) -> dict:
    """The recording with the camera black over ``BLACKOUT_S`` (covered lens, lights out)."""
    t = a["frames_t"] - a["frames_t"][0]
    frames = a["frames"].copy()
    frames[(t >= BLACKOUT_S[0]) & (t < BLACKOUT_S[1])] = 0
    return {**a, "frames": frames}


def _blackout_metrics(a: dict, calib) -> dict[str, float]:
    """VIO through a camera blackout, with relocalisation and without."""
    m: dict[str, float] = {"blackout_from_s": BLACKOUT_S[0], "blackout_to_s": BLACKOUT_S[1]}
    b = _blacked_out(a)
    for tag, reloc in (("reloc", True), ("noreloc", False)):
        r, scores, f = _vio_on(b, calib, relocalise=reloc)
        after = f["vio_t"] - a["frames_t"][0] >= BLACKOUT_S[1]
        m.update({f"{tag}_vio_ate_se3_rmse_m": scores["vio_ate_se3_rmse_m"],
                  f"{tag}_vio_unaligned_rmse_m": scores["vio_unaligned_rmse_m"],
                  f"{tag}_err_after_mean_m": float(np.mean(f["vio_err"][after])),
                  f"{tag}_err_end_m": float(f["vio_err"][-1]),
                  f"{tag}_relocalisations": r.relocalisations,
                  f"{tag}_resets": r.resets})
    return m


def _score(scn: Scenario, w: int, h: int, seed: int,
           timing_runs: int = 1) -> tuple[dict[str, float], dict]:
    """Record one flight, run VIO and the baseline on it; metrics and what the figure needs."""
    from scipy.spatial.transform import Rotation

    from companion.vio.calibration import CameraCalibration
    from companion.vio.metrics import aligned_positions, trajectory_errors
    from sitl.record import record_flight

    rec = record_flight(seed=seed, width=w, height=h, workers=2, world=scn.world,
                        speed_m_s=scn.speed_m_s, max_s=FLIGHT_S)
    calib = CameraCalibration.model_validate(rec.calibration)
    a = rec.arrays()
    with _one_core():
        first, t0 = _timed_vio(a, calib)
        r, vio, fig = _vio_on(a, calib, run=first)
        # the times again on the same recording (the estimates are the same to the bit, the
        # time a frame is not: this VM's speed drifts by a fifth from one minute to the
        # next): the median of timing_runs runs is quoted
        times = [t0] + [_timed_vio(a, calib, same_as=r)[1] for _ in range(timing_runs - 1)]
        vo_runs = [_run_baseline(a, calib) for _ in range(timing_runs)]
    vo = vo_runs[0][0]
    vo_ms, vo_cpu_ms = (float(np.median([b[k] for b in vo_runs])) for k in (1, 2))
    t_med = {k: float(np.median([t[k] for t in times])) for k in times[0]}
    t_med["vio_same_estimates"] = float(min(t["vio_same_estimates"] for t in times))
    if not t_med["vio_same_estimates"]:
        print(f"{scn.name}: VIO's estimates differed between runs on the same recording")
    st = r.states
    cam_c, cam_q = _camera_poses(a, calib)
    ot, op = np.array(vo.traj.t_s), np.array(vo.traj.pos)
    oq = Rotation.from_matrix(np.array(vo.traj.rot)).as_quat(scalar_first=True)
    base = trajectory_errors(ot, op, oq, a["gt_t"], cam_c, cam_q, metric_scale=False)
    lost = sum(1 for p, c in itertools.pairwise(st)
               if c.tracking == "lost" and p.tracking != "lost")
    m = {"frames": len(a["frames"]), "duration_s": float(a["frames_t"][-1] - a["frames_t"][0]),
         "path_gt_m": r.path_gt_m, "keyframes": r.keyframes, "vio_resets": r.resets,
         "vio_tracking_losses": lost, "vio_relocalisations": r.relocalisations,
         "vio_reloc_ms_per_frame": r.reloc_ms / max(len(a["frames"]), 1),
         **t_med, "vio_core_pct_at_10hz": t_med["vio_cpu_ms_per_frame"] * CAMERA_HZ / 10.0,
         "timing_runs": timing_runs,
         "vio_frame_work_ms_spread": max(t["vio_frame_work_ms_mean"] for t in times)
         - min(t["vio_frame_work_ms_mean"] for t in times),
         "vo_frame_ms_mean": vo_ms, "vo_cpu_ms_per_frame": vo_cpu_ms,
         "vo_tracking_losses": vo.losses,
         **vio, **base.as_dict("vo_")}
    if scn.blackout:
        m.update({f"blackout_{k}": v for k, v in _blackout_metrics(a, calib).items()})
    fig.update({"gt": a["gt_pos"],
                "vo_sim3": aligned_positions(ot, op, oq, a["gt_t"], cam_c, cam_q,
                                             correct_scale=True)})
    return m, fig


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    """Record the scenarios, run VIO and the baseline, print the table, write JSON and figures."""
    w, h = (320, 240) if quick else (640, 480)
    scenarios = QUICK if quick else SCENARIOS
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    metrics: dict[str, float] = {"image_width_px": w, "image_height_px": h,
                                 "camera_hz": CAMERA_HZ, "flight_s_max": FLIGHT_S,
                                 "stage_offline_recording": 1}
    rows = []
    for scn in scenarios:
        m, fig = _score(scn, w, h, seed, timing_runs=1 if quick else TIMING_RUNS)
        metrics.update({f"{scn.name}_{k}": v for k, v in m.items()})
        rows.append(_row(scn, m))
        print(" | ".join(rows[-1]), flush=True)  # as it goes: the whole run takes a while
        out = RESULTS_DIR / "bench" / f"vio_{scn.name}.png"
        _figure(scn, m, fig, out)
        print(f"figure: {out}")
    metrics["peak_rss_growth_mb"] = (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
                                     - rss0) / 1024.0
    # the closed loop, then again without relocalisation (a shorter hover: the blackout
    # after it and the square are what differ)
    loops = {}
    for prefix, hover_s, reloc in (("loop_", 20.0 if quick else 60.0, True),
                                   ("loop_noreloc_", 10.0, False)):
        try:
            loops[prefix] = _closed_loop(w, h, seed, hover_s=hover_s, relocalise=reloc)
        except RuntimeError as err:  # a flight that could not go on is a result too
            loops[prefix] = None
            metrics[prefix + "completed"] = 0
            print(f"closed loop{'' if reloc else ' without relocalisation'}: FAILED: {err}")
        else:
            metrics[prefix + "completed"] = 1
            metrics.update(loops[prefix].as_dict(prefix))
    loop = loops["loop_"]
    for key in ("vio_ate_se3_rmse_m", "vio_ate_sim3_rmse_m", "vo_ate_sim3_rmse_m",
                "vio_frame_ms_mean", "vio_frame_work_ms_mean", "vio_rpe_trans_rmse_m",
                "vo_rpe_trans_rmse_m"):
        metrics[f"mean_{key}"] = float(np.mean([metrics[f"{s.name}_{key}"] for s in scenarios]))
    print_table(
        f"veg bench vio: survey flights recorded in SITL, {w}x{h} @ {CAMERA_HZ:.0f} Hz + "
        f"100 Hz IMU (first {FLIGHT_S:.0f} s); VIO vs vision-only VO on the same front end",
        ["scenario", "path", "VIO ATE SE3 / max", "VIO Sim3 / scale err", "VIO RPE 1 m",
         "VO Sim3", "VO RPE 1 m", "resets / relocs / VO losses",
         "ms/frame VIO: pose mean, p95 / all work (VO)", "core @10 Hz"], rows)
    _blackout_table(scenarios, metrics)
    print_table("paper (ORB-SLAM3 mono-inertial on a Pi 4; Tables 5 and 10)",
                ["metric", "paper", "Veg (this machine)"],
                [["rate", PAPER["rate"],
                  f"{1000.0 / metrics['mean_vio_frame_work_ms_mean']:.1f} Hz could be kept "
                  "up (mean over scenarios)"],
                 ["CPU", PAPER["cpu"], ", ".join(
                     f"{s.name} {metrics[f'{s.name}_vio_core_pct_at_10hz']:.0f} %"
                     for s in scenarios) + " of one core here"],
                 ["memory", PAPER["memory"], f"{metrics['peak_rss_growth_mb']:.0f} MB growth"],
                 ["relocalizations", PAPER["relocalizations"], ", ".join(
                     f"{s.name} {metrics[f'{s.name}_vio_relocalisations']:.0f}"
                     for s in scenarios) + " per flight"],
                 ["accuracy", PAPER["accuracy"], f"ATE SE3 mean "
                                                 f"{metrics['mean_vio_ate_se3_rmse_m']:.3f} m"]])
    if loop is not None:
        _loop_table(loop, loops["loop_noreloc_"], w, h)
    path = write_result("vio", metrics, seed)
    print_provenance(seed, path)
    return metrics


def _blackout_table(scenarios, metrics: dict[str, float]) -> None:
    rows = []
    for scn in (s for s in scenarios if s.blackout):
        for tag, label in (("reloc", "with relocalisation"), ("noreloc", "without")):
            k = f"{scn.name}_blackout_{tag}_"
            rows.append([scn.name, label, f"{metrics[k + 'vio_ate_se3_rmse_m']:.3f} m",
                         f"{metrics[k + 'err_after_mean_m']:.3f} m",
                         f"{metrics[k + 'err_end_m']:.3f} m",
                         f"{metrics[k + 'relocalisations']:.0f} / {metrics[k + 'resets']:.0f}"])
    if rows:
        print_table(f"camera black {BLACKOUT_S[0]:g}-{BLACKOUT_S[1]:g} s into each flight "
                    "(same recordings): VIO with and without relocalisation",
                    ["scenario", "VIO", "ATE SE3", "error after, mean", "error at end",
                     "relocs / resets"], rows)


def _loop_table(loop, off, w: int, h: int) -> None:
    """The closed loop's scores; beside them, those of the flight without relocalisation."""
    from companion.vio.closed_loop import BLACKOUT_RECOVERY_S

    def both(fmt):
        return [fmt(loop), fmt(off) if off is not None else "FAILED"]

    print_table(
        f"closed loop: VIO (no mocap) -> FC, {loop.world}, {w}x{h}: hover, the lens covered "
        f"{loop.blackout_s:g} s, a {loop.square_side_m:g} m square at {LOOP_SPEED_M_S} m/s, "
        "land (truth scores it)",
        ["metric", "Veg (this run)", "without relocalisation", "target (issue 6)"],
        [["hover", *both(lambda r: f"{r.hover_s:.0f} s"), "60 s"],
         ["take-off excursion (IMU-led climb)",
          *both(lambda r: f"{r.takeoff_excursion_m:.2f} m"), "-"],
         ["hover drift max / start-to-end", *both(lambda r: f"{r.hover_drift_max_m:.3f} / "
                                                           f"{r.hover_drift_end_m:.3f} m"),
          "<= 0.10 m"],
         [f"lens covered: VIO error before / worst / {BLACKOUT_RECOVERY_S:g} s after",
          *both(lambda r: f"{r.blackout_vio_err_before_m:.3f} / {r.blackout_vio_err_peak_m:.3f}"
                          f" / {r.blackout_vio_err_after_m:.3f} m"), "-"],
         ["  truth's drift from the hover point, relocalisations",
          *both(lambda r: f"{r.blackout_truth_drift_m:.3f} m, {r.relocalisations}"), "-"],
         ["square: deviation mean / max", *both(lambda r: f"{r.square_dev_mean_m:.3f} / "
                                                         f"{r.square_dev_max_m:.3f} m"),
          "flies it"],
         ["square: worst corner after hold",
          *both(lambda r: f"{r.square_corner_err_max_m:.3f} m"), "-"],
         ["VIO error vs truth mean / max", *both(lambda r: f"{r.vio_err_mean_m:.3f} / "
                                                          f"{r.vio_err_max_m:.3f} m"), "-"],
         ["landed / offset from home / hard touchdowns",
          *both(lambda r: f"{'yes' if r.landed else 'NO'} / {r.landing_offset_m:.2f} m / "
                          f"{r.hard_contacts}"), "-"],
         ["VIO resets / estimates sent", *both(lambda r: f"{r.vio_resets} / {r.vio_sent}"),
          "-"]])
    out = RESULTS_DIR / "bench" / "vio_closed_loop.png"
    _loop_figure(loop, out)
    print(f"figure: {out}")


LOOP_WORLD = "hall"
LOOP_SPEED_M_S = 0.5


def _closed_loop(w: int, h: int, seed: int, hover_s: float, relocalise: bool = True):
    from companion.vio.closed_loop import fly_hover_and_square

    return fly_hover_and_square(world=LOOP_WORLD, seed=seed, width=w, height=h,
                                hover_s=hover_s, speed_m_s=LOOP_SPEED_M_S, workers=2,
                                relocalise=relocalise)


def _loop_figure(loop, out) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr, sq, v = loop.tracks["truth"], loop.tracks["square"], loop.tracks["vio"]
    fig, ax = plt.subplots(figsize=(6, 6))
    ax.plot(sq[:, 1], sq[:, 0], "k--", lw=1, label="commanded square")
    ax.plot(v[:, 1], v[:, 0], "r-", lw=0.6, alpha=0.7, label="VIO (what the FC flies on)")
    ax.plot(tr[:, 1], tr[:, 0], "b-", lw=1, label="truth (hover + square)")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.axis("equal")
    ax.legend(fontsize=8)
    ax.set_title(f"VIO in the loop ({loop.world}): hover drift {loop.hover_drift_max_m:.3f} m, "
                 f"square dev {loop.square_dev_mean_m:.3f} m", fontsize=9)
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)


def _row(scn: Scenario, m: dict[str, float]) -> list[str]:
    return [f"{scn.name} ({scn.speed_m_s:g} m/s)", f"{m['path_gt_m']:.1f} m",
            f"{m['vio_ate_se3_rmse_m']:.3f} / {m['vio_ate_se3_max_m']:.3f} m",
            f"{m['vio_ate_sim3_rmse_m']:.3f} m / {m['vio_scale_error_pct']:.1f} %",
            f"{m['vio_rpe_trans_rmse_m']:.3f} m",
            f"{m['vo_ate_sim3_rmse_m']:.3f} m",
            f"{m['vo_rpe_trans_rmse_m']:.3f} m",
            f"{m['vio_resets']:.0f} / {m['vio_relocalisations']:.0f} / "
            f"{m['vo_tracking_losses']:.0f}",
            f"{m['vio_frame_ms_mean']:.0f}, {m['vio_frame_ms_p95']:.0f} / "
            f"{m['vio_frame_work_ms_mean']:.0f} ({m['vo_frame_ms_mean']:.0f})",
            f"{m['vio_core_pct_at_10hz']:.0f} %"]


def _figure(scn: Scenario, m: dict[str, float], f: dict, out) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    ax1.plot(f["gt"][:, 1], f["gt"][:, 0], "k-", lw=1.5, label="ground truth")
    ax1.plot(f["vio"][:, 1], f["vio"][:, 0], "r-", lw=0.8, label="VIO (as sent, unaligned)")
    ax1.plot(f["vo_sim3"][:, 1], f["vo_sim3"][:, 0], "b--", lw=0.8,
             label="vision-only VO (Sim3-aligned)")
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.axis("equal")
    ax1.legend(fontsize=8)
    ax1.set_title(f"{scn.name}: top view")
    ax2.plot(f["vio_t"], f["vio_err"], "r-")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("VIO position error, unaligned [m]")
    ax2.grid(True)
    ax2.set_title(f"ATE SE3 {m['vio_ate_se3_rmse_m']:.3f} m, unaligned "
                  f"{m['vio_unaligned_rmse_m']:.3f} m")
    fig.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=110)
    plt.close(fig)
