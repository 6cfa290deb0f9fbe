"""``veg demo``: the main job, at the stage the project has reached.

STAGE: the real firmware flies in the pybullet simulator in the embedded default world (the
seeded maze), with ground-truth position ("mocap") standing in for VIO, which is not built
yet; nor are the companion's mission executor, mapping, FDI and vision. The demo takes off,
flies a square inside the maze's start cell through SET_POSITION_TARGET_LOCAL_NED (as the
mission executor will), lands, and writes a summary, plots and the ground truth. The FC's
telemetry is forwarded to a ground-station UDP endpoint, so QGroundControl or MAVProxy can
watch (at the demo's speed). Everything shown is measured; the output says what is stubbed.
"""

from __future__ import annotations

import json
import math
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from rich.console import Console

from companion.bench.results import print_table
from companion.link.transports import open_transport

SQUARE_M = 0.5
ALT_M = 1.2


def _plot(out: Path, world, log, targets) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s.t_s for s in log])
    pos = np.array([s.pos for s in log])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    occ = world.occupancy(0.05)
    ax1.imshow(occ, origin="lower", cmap="Greys", extent=(0, world.size_m[1], 0, world.size_m[0]))
    ax1.plot(pos[:, 1], pos[:, 0], "b-", lw=1, label="flown (ground truth)")
    tg = np.array(targets)
    ax1.plot(tg[:, 1], tg[:, 0], "r--", lw=1, label="targets")
    ax1.set_xlim(0, 3.0)
    ax1.set_ylim(0, 3.0)
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.set_title("top view, maze start")
    ax1.legend(loc="upper right", fontsize=8)
    ax2.plot(t, -pos[:, 2], "b-")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("altitude [m]")
    ax2.set_title("altitude")
    ax2.grid(True)
    fig.tight_layout()
    path = out / "flight.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def run(seed: int = 0, gcs: str = "udpout:127.0.0.1:14550", speed: float = math.inf,
        out_root: Path = Path("results/demo")) -> int:
    """Fly the demo and print its summary; return an exit code."""
    from sitl.lockstep import Lockstep, LockstepConfig
    from sitl.session import GroundTruthWriter

    console = Console()
    console.rule("[bold]Veg demo — SITL flight of the real firmware (stage: mocap, no VIO yet)")
    console.print("Stubbed at this stage: VIO (ground-truth position is fed instead), the "
                  "companion's mission executor, mapping, FDI and vision.")
    run_dir = out_root / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    gcs_link = open_transport(gcs)
    sim = Lockstep(LockstepConfig(seed=seed, backend="pybullet", world="maze"))
    world = sim.vehicle.world
    forward = sim.fc_tx

    def fc_tx(data: bytes) -> None:
        forward(data)
        gcs_link.write(data)  # the FC's telemetry, as a ground station would see it

    sim.fc_tx = fc_tx
    gt = GroundTruthWriter(run_dir / "groundtruth.csv")
    sim.ticks_hook.append(lambda s: gt.write(s) if s.step_count % 100 == 0 else None)
    wall0 = time.monotonic()

    def pace() -> None:
        if math.isfinite(speed):
            ahead = sim.t_s / speed - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)

    sim.ticks_hook.append(lambda s: pace())
    mav = sim.mav
    steps = []

    def step(name: str, ok: bool) -> None:
        steps.append((name, ok, round(sim.t_s, 2)))
        console.print(f"  [{'green' if ok else 'red'}]{'ok ' if ok else 'FAIL'}[/] "
                      f"t={sim.t_s:5.1f} s  {name}")
        if not ok:
            raise RuntimeError(name)

    n0, e0 = world.start[0], world.start[1]
    corners = [(n0 - SQUARE_M / 2, e0 - SQUARE_M / 2), (n0 + SQUARE_M / 2, e0 - SQUARE_M / 2),
               (n0 + SQUARE_M / 2, e0 + SQUARE_M / 2), (n0 - SQUARE_M / 2, e0 + SQUARE_M / 2),
               (n0 - SQUARE_M / 2, e0 - SQUARE_M / 2)]
    targets: list[tuple[float, float]] = []
    deviation: list[float] = []
    ok = True
    try:
        step("estimator healthy (attitude settled, mocap position)", sim.wait_healthy(5))
        step("armed", sim.arm() == mav.MAV_RESULT_ACCEPTED)
        step(f"take off to {ALT_M} m", sim.command(
            mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, ALT_M) == 0 and
            sim.run_until(lambda: sim.mode() == "HOLD", 15))
        here = sim.vehicle.state.pos_m
        sim.stream_target(here[0], here[1], -ALT_M, 0.3)
        step("offboard", sim.set_mode("OFFBOARD") == mav.MAV_RESULT_ACCEPTED)
        sim.stream_target(corners[0][0], corners[0][1], -ALT_M, 2.0)  # to the first corner
        for k in range(1, len(corners)):
            (a_n, a_e), (b_n, b_e) = corners[k - 1], corners[k]
            side_s = 2.0
            vel = ((b_n - a_n) / side_s, (b_e - a_e) / side_s, 0.0)
            for i in range(41):  # 2 s per side, targets at 20 Hz along the edge
                f = i / 40
                tn, te = a_n + f * (b_n - a_n), a_e + f * (b_e - a_e)
                targets.append((tn, te))
                sim.goto(tn, te, -ALT_M, vel=vel if i < 40 else None)
                sim.run(0.05)
                p = sim.vehicle.state.pos_m
                deviation.append(math.hypot(p[0] - tn, p[1] - te))
            sim.stream_target(b_n, b_e, -ALT_M, 1.0)
        step(f"flew a {SQUARE_M} m square", True)
        step("land", sim.command(mav.MAV_CMD_NAV_LAND) == 0)
        step("touched down and disarmed", sim.run_until(lambda: not sim.fw.debug().armed, 15))
    except RuntimeError:
        ok = False
    finally:
        gt.close()
        gcs_link.close()
    wall = time.monotonic() - wall0
    pos = np.array([s.pos for s in sim.log])
    dist = float(np.sum(np.linalg.norm(np.diff(pos, axis=0), axis=1))) if len(pos) > 1 else 0.0
    summary = {
        "stage": "SITL + real firmware + mocap (VIO, mission executor, mapping, FDI, vision "
                 "not yet built)",
        "ok": ok, "steps": steps, "sim_time_s": round(sim.t_s, 2), "wall_time_s": round(wall, 2),
        "distance_m": round(dist, 2),
        "path_deviation_mean_m": round(float(np.mean(deviation)), 3) if deviation else None,
        "path_deviation_max_m": round(float(np.max(deviation)), 3) if deviation else None,
        "hard_contacts": sim.vehicle.hard_contacts, "collisions": sim.vehicle.collisions,
        "ate_m": None, "detections": None, "faults": [],
        "world": f"maze seed {seed}", "groundtruth": str(gt.path),
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    if len(sim.log) > 2 and targets:
        summary["plot"] = str(_plot(run_dir, world, sim.log, targets))
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print_table("Veg demo summary", ["item", "value"], [
        ["result", "OK" if ok else "FAILED"],
        ["simulated / wall time", f"{summary['sim_time_s']} s / {summary['wall_time_s']} s"],
        ["distance flown", f"{summary['distance_m']} m"],
        ["deviation from targets (mean / max)",
         f"{summary['path_deviation_mean_m']} / {summary['path_deviation_max_m']} m"],
        ["hard contacts / collisions", f"{summary['hard_contacts']} / {summary['collisions']}"],
        ["ATE, detections, faults", "not yet (VIO, vision, FDI are later issues)"],
        ["outputs", str(run_dir)],
    ], console)
    sim.vehicle.close()
    return 0 if ok else 1
