"""``veg bench sitl``: real-time factor of the simulator, without and with the camera.

One run, same machine: physics (pybullet, 1 kHz) + the real firmware (100 Hz) + sensors +
mocap, hovering in the seeded maze, with nobody decoding the FC's output; then the same with
the camera rendered at 10 Hz by TinyRenderer in worker processes (one per core), every frame
consumed, at 640 x 480 and 320 x 240; and the NumPy reference backend for comparison.
Targets (issue 4): >= 50x real time without camera on one core, >= 1x with 640 x 480 at
10 Hz, >= 3x at 320 x 240.
"""

from __future__ import annotations

import os
import time

from companion.bench.results import print_provenance, print_table, write_result


def _hovering(backend: str, seed: int):
    from sitl.lockstep import Lockstep, LockstepConfig

    sim = Lockstep(LockstepConfig(seed=seed, backend=backend,
                                  world="maze" if backend == "pybullet" else None,
                                  decode_fc_output=True))
    sim.wait_healthy(5)
    sim.arm()
    sim.command(sim.mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, 1.0)
    sim.run(3.0)
    sim.cfg.decode_fc_output = False  # from here on nobody listens, as in a bare `veg sim`
    return sim


def _rtf_no_camera(backend: str, seed: int, sim_s: float) -> float:
    sim = _hovering(backend, seed)
    t0 = time.perf_counter()
    sim.run(sim_s)
    rtf = sim_s / (time.perf_counter() - t0)
    close = getattr(sim.vehicle, "close", None)
    if close:
        close()
    return rtf


def _rtf_camera(seed: int, sim_s: float, width: int, height: int, workers: int
                ) -> tuple[float, int]:
    from sitl.camera import CameraModel, CameraPool

    sim = _hovering("pybullet", seed)
    pool = CameraPool("maze", seed, CameraModel(width, height), workers=workers)
    try:
        pool.request(0.0, sim.vehicle.state.pos_m, sim.vehicle.state.q)  # warm the workers
        pool.frame(60.0)
        frames = 0
        t0 = time.perf_counter()
        period_steps = 10  # 100 Hz firmware steps per 10 Hz camera frame
        n_frames = int(sim_s * 10)
        for _ in range(n_frames):
            s = sim.vehicle.state
            while not pool.request(sim.t_s, s.pos_m, s.q):  # all workers busy: wait for one
                if pool.frame(30.0) is not None:
                    frames += 1
            for _ in range(period_steps):
                sim.step()
        while pool.in_flight:
            if pool.frame(30.0) is not None:
                frames += 1
        rtf = sim_s / (time.perf_counter() - t0)
    finally:
        pool.close()
        sim.vehicle.close()
    return rtf, frames


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    """Measure, print the table, write ``results/bench/sitl.json``."""
    sim_s = 5.0 if quick else 30.0
    cam_s = 2.0 if quick else 10.0
    workers = max(1, min(2, os.cpu_count() or 1))
    m: dict[str, float] = {}
    m["rtf_no_camera"] = _rtf_no_camera("pybullet", seed, sim_s)
    m["rtf_reference_backend_no_camera"] = _rtf_no_camera("reference", seed, sim_s)
    m["rtf_camera_640x480_10hz"], f1 = _rtf_camera(seed, cam_s, 640, 480, workers)
    m["rtf_camera_320x240_10hz"], f2 = _rtf_camera(seed, cam_s, 320, 240, workers)
    m["camera_frames_640x480"] = f1
    m["camera_frames_320x240"] = f2
    m["camera_workers"] = workers
    m["sim_seconds_no_camera"] = sim_s
    m["sim_seconds_camera"] = cam_s
    print_table(
        "veg bench sitl: real-time factor (simulated s per wall s), hovering in the maze",
        ["configuration", "RTF", "target"],
        [["pybullet + firmware, no camera", m["rtf_no_camera"], ">= 50"],
         ["NumPy reference body + firmware", m["rtf_reference_backend_no_camera"], "-"],
         [f"+ camera 640x480 @ 10 Hz ({workers} render workers)",
          m["rtf_camera_640x480_10hz"], ">= 1"],
         [f"+ camera 320x240 @ 10 Hz ({workers} render workers)",
          m["rtf_camera_320x240_10hz"], ">= 3"]],
    )
    path = write_result("sitl", m, seed)
    print_provenance(seed, path)
    return m
