"""``veg demo``: the main job, at the stage the project has reached.

STAGE: the maze-survey mission (``missions/maze_survey.yaml``) is uploaded through the
MAVLink mission protocol to the companion's mission server and flown by the companion's
mission executor on the real firmware in the pybullet maze, through the FC's offboard
interface, and landed on the goal zone. Every horizontal move goes through the planner
(A* on the occupancy grid, string pulling, timed trajectory, 1 Hz replanning), and the grid
is built while flying from the walls in the forward camera's field of view. Position and the
map points come from ground truth ("mocap" and SITL landmarks) because VIO is not built yet;
FDI and vision are not either: the output says so. The FC's telemetry is forwarded to a
ground-station UDP endpoint, so QGroundControl or MAVProxy can watch (at the demo's speed).
Writes ``results/demo/<run>/``: summary.json, flight.png, groundtruth.csv.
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

MISSION_FILE = Path(__file__).resolve().parent.parent / "missions" / "maze_survey.yaml"


def polyline_distances(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each 2-D point to the polyline through ``line`` (vectorised)."""
    p = np.asarray(points, dtype=float)[:, None, :]
    a, b = line[:-1][None], line[1:][None]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=2), 1e-12)
    t = np.clip(np.sum((p - a) * ab, axis=2) / denom, 0.0, 1.0)
    d = np.linalg.norm(p - (a + t[..., None] * ab), axis=2)
    return d.min(axis=1)


def _plot(out: Path, world, log, planned: np.ndarray, grid=None, commanded=None) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s.t_s for s in log])
    pos = np.array([s.pos for s in log])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    occ = world.occupancy(0.05)
    ax1.imshow(occ, origin="lower", cmap="Greys", extent=(0, world.size_m[1], 0, world.size_m[0]),
               alpha=0.35)
    if grid is not None:  # the map built in flight: occupied red, seen-free light
        o, (sn, se) = grid.spec.origin_ne, grid.spec.size_m
        shown = np.where(grid.occupied(), 1.0, np.where(grid.known(), 0.15, np.nan))
        ax1.imshow(shown, origin="lower", cmap="Reds", vmin=0, vmax=1, alpha=0.6,
                   extent=(o[1], o[1] + se, o[0], o[0] + sn))
    ax1.plot(pos[:, 1], pos[:, 0], "b-", lw=1, label="flown (ground truth)")
    ax1.plot(planned[:, 1], planned[:, 0], "r--", lw=1, label="mission (waypoints)")
    if commanded is not None and len(commanded) > 1:
        ax1.plot(commanded[:, 1], commanded[:, 0], "g-", lw=0.8, label="planned (setpoints)")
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
    console.print("Stubbed at this stage: VIO (ground-truth position and wall landmarks are "
                  "fed instead), FDI and vision. Real: mission protocol, executor, mapping + "
                  "planner, firmware.")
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

    from companion.mapping.grid import GridSpec, OccupancyGrid
    from companion.mapping.navigator import Navigator
    from sitl.mappoints import visible_wall_points
    from sitl.rigid_body import quat_to_euler

    grid = OccupancyGrid(GridSpec(origin_ne=(-0.5, -0.5),
                                  size_m=(world.size_m[0] + 1.0, world.size_m[1] + 1.0)))
    navigator = Navigator(grid, v_max_m_s=mission.speed_m_s)
    map_rng = np.random.default_rng(seed)
    next_map_s = 0.0

    def look() -> None:  # what the forward camera's landmarks would add to the map, at 2 Hz
        s = sim.vehicle.state
        yaw = float(quat_to_euler(s.q)[2])
        pts = visible_wall_points(world, (s.pos_m[0], s.pos_m[1]), yaw, map_rng,
                                  fov_rad=math.radians(62.2))
        navigator.update_map(pts, tuple(s.pos_m))

    executor = MissionExecutor(server.store, mission.origin, mission.speed_m_s,
                               navigator=navigator)
    nav_codec = Codec(1, 191)
    ok = True
    try:
        step("estimator healthy (attitude settled, mocap position)", sim.wait_healthy(5))
        look()
        step(f"mission uploaded by the mission protocol ({len(mission_items(mission))} items)",
             upload_exchange(exchange, mission_items(mission)) == 0)
        step(f"landing zones uploaded as rally points ({len(mission.landing_zones)})",
             upload_exchange(exchange, rally_items(mission), 2) == 0)
        executor.start()
        seen = len(sim.messages)
        reached = 0
        stopped_at = 0.0
        commanded: list[tuple[float, float]] = []
        deadline = sim.t_s + 180.0
        while sim.t_s < deadline:
            for msg in executor.step(sim.t_s, sim.messages[seen:]):
                sim.send(msg, nav_codec)
                if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and executor.state == "fly":
                    commanded.append((msg.x, msg.y))
            seen = len(sim.messages)
            sim.step()
            if sim.t_s >= next_map_s:
                next_map_s = sim.t_s + 0.5
                look()
            while reached < len(executor.reached):
                console.print(f"       t={sim.t_s:5.1f} s  mission item {executor.reached[reached]}"
                              " reached")
                reached += 1
            if executor.state == "stopped" and not stopped_at:
                stopped_at = sim.t_s  # the mission cannot go on: say why and land here
                console.print(f"       t={sim.t_s:5.1f} s  mission stopped: {executor.reason}")
                sim.command(sim.mav.MAV_CMD_NAV_LAND)
            if executor.state in ("done", "stopped") and not sim.fw.debug().armed:
                break
        step("mission flown" + (f" (stopped: {executor.reason})" if stopped_at else ""),
             executor.state == "done")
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
    dev = polyline_distances(flying[:, :2], planned) if len(flying) else []
    track = np.array(commanded)
    dev_plan = polyline_distances(flying[:, :2], track) if len(flying) and len(track) > 1 \
        else []
    dist = float(np.sum(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1))) if len(pos) > 1 \
        else 0.0
    zone = mission.landing_zones[0]
    end = sim.vehicle.state.pos_m
    summary = {
        "stage": "mission protocol + executor + mapping/planner + real firmware in SITL; mocap "
                 "and ground-truth landmarks instead of VIO (FDI, vision not yet built)",
        "planner": {"replans": navigator.replans, "path_switches": navigator.switches,
                    "map_cells_known": int(grid.known().sum()),
                    "map_cells_occupied": int(grid.occupied().sum())},
        "ok": ok, "steps": steps, "mission_items_reached": executor.reached,
        "sim_time_s": round(sim.t_s, 2), "wall_time_s": round(wall, 2),
        "distance_m": round(dist, 2),
        "path_deviation_mean_m": round(float(np.mean(dev)), 3) if len(dev) else None,
        "path_deviation_max_m": round(float(np.max(dev)), 3) if len(dev) else None,
        "planned_deviation_mean_m": round(float(np.mean(dev_plan)), 3) if len(dev_plan)
        else None,
        "planned_deviation_max_m": round(float(np.max(dev_plan)), 3) if len(dev_plan)
        else None,
        "landing_offset_m": round(float(math.hypot(end[0] - zone.n, end[1] - zone.e)), 3),
        "hard_contacts": sim.vehicle.hard_contacts, "collisions": sim.vehicle.collisions,
        "ate_m": None, "detections": None, "faults": [],
        "world": f"maze seed {seed}", "groundtruth": str(gt.path),
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    if len(sim.log) > 2:
        summary["plot"] = str(_plot(run_dir, world, sim.log, planned, grid, track))
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print_table("Veg demo summary", ["item", "value"], [
        ["result", "OK" if ok else "FAILED"],
        ["simulated / wall time", f"{summary['sim_time_s']} s / {summary['wall_time_s']} s"],
        ["distance flown", f"{summary['distance_m']} m"],
        ["deviation from the planned path (mean / max)",
         f"{summary['planned_deviation_mean_m']} / {summary['planned_deviation_max_m']} m"],
        ["deviation from the waypoint lines (mean / max)",
         f"{summary['path_deviation_mean_m']} / {summary['path_deviation_max_m']} m"],
        ["landing offset from the zone", f"{summary['landing_offset_m']} m"],
        ["hard contacts / collisions", f"{summary['hard_contacts']} / {summary['collisions']}"],
        ["planner: replans / path switches", f"{navigator.replans} / {navigator.switches}"],
        ["map: cells seen / occupied", f"{summary['planner']['map_cells_known']} / "
                                       f"{summary['planner']['map_cells_occupied']}"],
        ["ATE, detections, faults", "not yet (VIO, vision, FDI are later issues)"],
        ["outputs", str(run_dir)],
    ], console)
    sim.vehicle.close()
    return 0 if ok else 1
