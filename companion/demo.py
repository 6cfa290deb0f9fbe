"""``veg demo``: the main job, at the stage the project has reached.

STAGE: the maze-survey mission (``missions/maze_survey.yaml``) is uploaded through the
MAVLink mission protocol to the companion's mission server and flown by the companion's
mission executor on the real firmware in the pybullet maze, through the FC's offboard
interface, and landed on the goal zone. Position comes from ground truth ("mocap") because
VIO is not built yet; mapping, the planner (waypoints are the corridor corners), FDI and
vision are not either: the output says so. The FC's telemetry is forwarded to a
ground-station UDP endpoint, so QGroundControl or MAVProxy can watch (at the demo's speed).
Writes ``results/demo/<run>/``: summary.json, flight.png, groundtruth.csv.
"""

from __future__ import annotations

import itertools
import json
import math
import time
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
from rich.console import Console

from companion.bench.results import print_table
from companion.link.transports import open_transport

MISSION_FILE = Path(__file__).resolve().parent.parent / "missions" / "maze_survey.yaml"


def _polyline_distance(p: np.ndarray, pts: np.ndarray) -> float:
    """Distance of point p (2-D) to the polyline through pts."""
    best = math.inf
    for a, b in itertools.pairwise(pts):
        ab = b - a
        t = 0.0 if not ab.any() else float(np.clip(np.dot(p - a, ab) / np.dot(ab, ab), 0, 1))
        best = min(best, float(np.linalg.norm(p - (a + t * ab))))
    return best


def _plot(out: Path, world, log, planned: np.ndarray) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s.t_s for s in log])
    pos = np.array([s.pos for s in log])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    occ = world.occupancy(0.05)
    ax1.imshow(occ, origin="lower", cmap="Greys", extent=(0, world.size_m[1], 0, world.size_m[0]))
    ax1.plot(pos[:, 1], pos[:, 0], "b-", lw=1, label="flown (ground truth)")
    ax1.plot(planned[:, 1], planned[:, 0], "r--", lw=1, label="mission (waypoints)")
    for pad in world.pads:
        ax1.plot(pad.center[1], pad.center[0], "s", color="orange", ms=6)
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.set_title("top view of the maze")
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
    """Fly the demo mission and print its summary; return an exit code."""
    from companion.link.framing import Codec, FrameScanner
    from companion.mission.client import upload_exchange
    from companion.mission.convert import mission_items, rally_items
    from companion.mission.executor import MissionExecutor
    from companion.mission.protocol import MissionServer
    from companion.mission.schema import load_mission
    from sitl.lockstep import Lockstep, LockstepConfig
    from sitl.session import GroundTruthWriter

    console = Console()
    console.rule("[bold]Veg demo — maze-survey mission, real firmware in SITL (stage: mocap)")
    console.print("Stubbed at this stage: VIO (ground-truth position is fed instead), mapping "
                  "and the planner (waypoints are the corridor corners), FDI and vision.")
    mission = load_mission(MISSION_FILE)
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
    steps = []

    def step(name: str, ok: bool) -> None:
        steps.append((name, ok, round(sim.t_s, 2)))
        console.print(f"  [{'green' if ok else 'red'}]{'ok ' if ok else 'FAIL'}[/] "
                      f"t={sim.t_s:5.1f} s  {name}")
        if not ok:
            raise RuntimeError(name)

    # the companion side: mission server (in the autopilot's name) and executor
    server = MissionServer(1, 1, validate=lambda items, mtype: executor.validate(items, mtype))
    gcs_codec, srv_codec, scan = Codec(255, 190), Codec(1, 1), FrameScanner()

    def exchange(msgs):  # a ground station uploading: every message packed and parsed
        inbox = scan.feed(b"".join(gcs_codec.pack(m) for m in msgs))
        return scan.feed(b"".join(srv_codec.pack(m) for m in server.step(sim.t_s, inbox)))

    executor = MissionExecutor(server.store, mission.origin, mission.speed_m_s)
    nav_codec = Codec(1, 191)
    ok = True
    try:
        step("estimator healthy (attitude settled, mocap position)", sim.wait_healthy(5))
        step(f"mission uploaded by the mission protocol ({len(mission_items(mission))} items)",
             upload_exchange(exchange, mission_items(mission)) == 0)
        step(f"landing zones uploaded as rally points ({len(mission.landing_zones)})",
             upload_exchange(exchange, rally_items(mission), 2) == 0)
        executor.start()
        seen = len(sim.messages)
        reached = 0
        deadline = sim.t_s + 180.0
        while sim.t_s < deadline:
            for msg in executor.step(sim.t_s, sim.messages[seen:]):
                sim.send(msg, nav_codec)
            seen = len(sim.messages)
            sim.step()
            while reached < len(executor.reached):
                console.print(f"       t={sim.t_s:5.1f} s  mission item {executor.reached[reached]}"
                              " reached")
                reached += 1
            if executor.state in ("done", "stopped") and not sim.fw.debug().armed:
                break
        step("mission flown", executor.state == "done")
        step("touched down and disarmed", not sim.fw.debug().armed)
    except RuntimeError:
        ok = False
    finally:
        gt.close()
        gcs_link.close()
    wall = time.monotonic() - wall0
    pos = np.array([s.pos for s in sim.log])
    planned = np.array([(w.n, w.e) for w in mission.waypoints])
    flying = np.array([p for p in pos if p[2] < -0.8])  # at mission altitude
    dev = [_polyline_distance(p[:2], planned) for p in flying] if len(flying) else []
    dist = float(np.sum(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1))) if len(pos) > 1 \
        else 0.0
    zone = mission.landing_zones[0]
    end = sim.vehicle.state.pos_m
    summary = {
        "stage": "mission protocol + executor + real firmware in SITL, mocap instead of VIO "
                 "(mapping/planner, FDI, vision not yet built)",
        "ok": ok, "steps": steps, "mission_items_reached": executor.reached,
        "sim_time_s": round(sim.t_s, 2), "wall_time_s": round(wall, 2),
        "distance_m": round(dist, 2),
        "path_deviation_mean_m": round(float(np.mean(dev)), 3) if dev else None,
        "path_deviation_max_m": round(float(np.max(dev)), 3) if dev else None,
        "landing_offset_m": round(float(math.hypot(end[0] - zone.n, end[1] - zone.e)), 3),
        "hard_contacts": sim.vehicle.hard_contacts, "collisions": sim.vehicle.collisions,
        "ate_m": None, "detections": None, "faults": [],
        "world": f"maze seed {seed}", "groundtruth": str(gt.path),
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    if len(sim.log) > 2:
        summary["plot"] = str(_plot(run_dir, world, sim.log, planned))
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print_table("Veg demo summary", ["item", "value"], [
        ["result", "OK" if ok else "FAILED"],
        ["simulated / wall time", f"{summary['sim_time_s']} s / {summary['wall_time_s']} s"],
        ["distance flown", f"{summary['distance_m']} m"],
        ["deviation from the mission path (mean / max)",
         f"{summary['path_deviation_mean_m']} / {summary['path_deviation_max_m']} m"],
        ["landing offset from the zone", f"{summary['landing_offset_m']} m"],
        ["hard contacts / collisions", f"{summary['hard_contacts']} / {summary['collisions']}"],
        ["ATE, detections, faults", "not yet (VIO, vision, FDI are later issues)"],
        ["outputs", str(run_dir)],
    ], console)
    sim.vehicle.close()
    return 0 if ok else 1
