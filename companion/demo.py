"""``veg demo``: the main job, at the stage the project has reached.

STAGE: the world's survey mission (``missions/<world>_survey.yaml``: the maze by default,
the open field or the hall) is uploaded through the MAVLink mission protocol to the
companion's mission server and flown by the companion's mission executor on the real
firmware in that pybullet world, through the FC's offboard interface, and landed on its
last zone. Every horizontal move goes through the planner (A* on the occupancy grid, string
pulling, timed trajectory, 1 Hz replanning), and the grid is built while flying. By default
(``nav="vio"``) no ground truth is in the loop: the companion's VIO component on the
rendered camera and the FC's IMU is the FC's only position source and its landmarks are
the map's only points (companion.vio.sitl_loop); the ground truth only scores the run
(ATE, collisions, objects found). ``nav="mocap"`` (``--nav mocap``) is the stage before
VIO: ground-truth position and the walls' true landmarks in the camera's field of view, and
the output says so. The forward camera is
rendered at 5 Hz in flight and its frames go through the vision pipeline
(companion/demo_vision.py: Veg's detector, tracker, ground positions, surveillance.sqlite),
scored against the world's true objects. The FDI component (rotor-fault detection and
emergency landing, companion/fdi) listens to the FC beside the executor on every flight;
``fault`` injects rotor faults (sitl.faults specs, e.g. ``motor=2,at=40``), and then the
emergency path runs: detection, mission abort, motor-loss mode, the zone (the mission's
landing zones, routed through the space the map has seen free; none reachable: where it
is), descent, disarm. The FC's telemetry is forwarded to a ground-station UDP endpoint, so
QGroundControl or MAVProxy can watch (at the demo's speed). Writes ``results/demo/<run>/``:
summary.json, report.html (self-contained), flight.png, groundtruth.csv,
surveillance.sqlite (and its crops).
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
from companion.demo_router import DemoRouterBridge
from companion.errors import VegError
from companion.interrupts import Interrupts
from companion.link.tlog import TlogStreams
from companion.link.transports import open_transport
from companion.missionrun import collision_points, collision_text, plot_flight, polyline_distances

MISSIONS_DIR = Path(__file__).resolve().parent.parent / "missions"
#: the router's per-link counters the summary and the report give
LINK_COUNTERS = ("rx_msgs", "tx_msgs", "rx_bytes", "tx_bytes", "bad_crc", "dropped_bytes",
                 "forwarded_in", "forwarded_out", "no_route")


def mission_file(world_name: str) -> Path:
    """The demo's mission for a world: ``missions/<world>_survey.yaml``."""
    return MISSIONS_DIR / f"{world_name}_survey.yaml"


MISSION_FILE = mission_file("maze")


def _face_model(path: Path | None):
    """(the face model to match against or None, a line saying which): the store at
    ``path`` (it must exist), else the default store when it holds anyone."""
    from companion.vision.facedb import DEFAULT_DB, FaceDB

    if path is not None and not Path(path).is_file():
        raise VegError(f"--faces-db {path}: no such face database (make one with `veg faces "
                       "enroll NAME DIR --db FILE`)")
    db = FaceDB(Path(path) if path is not None else DEFAULT_DB)
    if not db.names:
        return None, (f"no face stage: nobody enrolled in {db.path} (`veg faces enroll NAME "
                      "DIR`)")
    return db.model(), f"matching against {len(db.names)} enrolled people from {db.path}"


def _landed_on_zone(mission, fdi, end_ned) -> tuple[str, bool] | None:
    """The step "landed on the zone": the true touchdown point within the zone's radius
    (the mission's first landing zone, where its survey lands, as for the summary's landing
    offset; or the one the FDI chose); None after an emergency landing
    where the vehicle was (no zone to be on). A vehicle that believes it is on the pad can
    be metres off it on VIO (the field on VIO: 2.6 m off pad3, and it said OK)."""
    if fdi.landing is None:
        zone = mission.landing_zones[0] if mission.landing_zones else None
    else:
        chosen = fdi.landing.choice.zone.name
        zone = next((z for z in mission.landing_zones if z.name == chosen), None)
    if zone is None:
        return None
    off = math.hypot(end_ned[0] - zone.n, end_ned[1] - zone.e)
    return (f"landed on zone {zone.name} ({off:.2f} m from its centre, radius "
            f"{zone.radius_m:g} m)", off <= zone.radius_m)


def run(seed: int = 0, gcs: str = "udpout:127.0.0.1:14550", speed: float = math.inf,
        out_root: Path = Path("results/demo"), fault: str = "", world_name: str = "maze",
        gui: bool = False, nav: str = "vio", faces_db: Path | None = None) -> int:
    """Fly the demo mission and print its summary; return an exit code.

    ``fault``: sitl.faults spec(s) to inject (rotor index 0-3, sim time in s); a bad spec
    raises VegError before anything starts. ``nav``: ``mocap`` (ground-truth position and
    landmarks) or ``vio`` (the companion's VIO component on the rendered camera: the FC's
    only position source and the map's only points). ``faces_db``: the enrolled people
    (``veg faces enroll``) the vision stage matches faces against; None: the default store
    (companion.vision.facedb.DEFAULT_DB) when it holds anyone, else no face stage.
    """
    from companion.fdi.component import FdiComponent
    from companion.fdi.emergency import LandingZone, navigator_planner, navigator_spot_check
    from companion.fdi.model import RotorModel
    from companion.link.framing import Codec, FrameScanner
    from companion.mission.client import upload_exchange
    from companion.mission.convert import mission_items, rally_items
    from companion.mission.executor import MissionExecutor
    from companion.mission.protocol import MissionServer
    from companion.mission.schema import load_mission
    from sitl.faults import parse_faults
    from sitl.lockstep import Lockstep, LockstepConfig
    from sitl.session import GroundTruthWriter

    faults = parse_faults(fault) if fault else []
    if nav not in ("mocap", "vio"):
        raise VegError(f"--nav {nav!r}: give mocap or vio")
    from sitl.worlds import make_world

    make_world(world_name, seed)  # an unknown name: VegError naming the valid ones
    path = mission_file(world_name)
    if not path.is_file():
        raise VegError(f"--world {world_name}: no demo mission {path} (write one: `veg "
                       "mission validate` checks it), or fly the world by hand with `veg sim "
                       f"--world {world_name}`")

    console = Console()
    console.rule(f"[bold]Veg demo — {world_name}-survey mission, real firmware in SITL "
                 f"(navigation: {nav})")
    if nav == "mocap":
        console.print("Stubbed at this stage: VIO (ground-truth position and wall landmarks "
                      "are fed instead; the default, --nav vio, flies on VIO). Real: mission "
                      "protocol, executor, mapping + planner, FDI + emergency landing, vision "
                      "(rendered camera, Veg's detector, tracker, surveillance log), firmware.")
    else:
        console.print("No ground truth in the loop: VIO (rendered camera + the FC's IMU) is "
                      "the FC's position and the map's points. Real: mission protocol, "
                      "executor, mapping + planner, FDI + emergency landing, vision, firmware.")
    for f in faults:
        console.print(f"  [yellow]fault to inject:[/] {f.describe()}")
    mission = load_mission(path)
    faces, faces_text = _face_model(faces_db)  # a bad --faces-db fails before the flight
    run_dir = out_root / datetime.now(UTC).strftime("%Y%m%dT%H%M%SZ")
    gcs_link = open_transport(gcs)
    sim = Lockstep(LockstepConfig(seed=seed, backend="pybullet", world=world_name, faults=faults,
                                  gui=gui, mocap=nav == "mocap"))
    world = sim.vehicle.world
    # the companion's router between the FC's UART, the components and the GCS, which can
    # watch and command the same flight (companion/demo_router.py)
    bridge = DemoRouterBridge(gcs_link)
    sim.uart_bridge = bridge
    # the raw log: every frame on the FC's UART, both ways, and the vision component's
    # reports to the GCS, on the flight's own timeline from the wall-clock start
    tlog = TlogStreams(run_dir / "flight.tlog", epoch_us=int(time.time() * 1e6))
    sim.uart_tap = lambda t_us, rx, tx: (tlog.feed("to FC", t_us, rx),
                                         tlog.feed("from FC", t_us, tx))
    gt = GroundTruthWriter(run_dir / "groundtruth.csv")
    sim.ticks_hook.append(lambda s: gt.write(s) if s.step_count % 100 == 0 else None)
    wall0 = time.monotonic()
    stop = Interrupts().__enter__()  # left in the finally clause below

    def pace() -> None:
        stop.check()  # a Ctrl-C that an extension swallowed is raised here, at a tick
        if math.isfinite(speed):
            ahead = sim.t_s / speed - (time.monotonic() - wall0)
            if ahead > 0:
                time.sleep(ahead)

    sim.ticks_hook.append(lambda s: pace())
    camera = None
    from companion.demo_vision import MODEL, DemoCamera

    if MODEL.is_file():
        run_dir.mkdir(parents=True, exist_ok=True)
        vis_codec = Codec(1, 100)  # the vision component (DESIGN.md §3)

        def vision_out(msg) -> None:
            data = vis_codec.pack(msg)
            bridge.gcs_write(data)
            tlog.feed("vision", sim.t_us, data)
            if msg.get_type() == "VEG_DETECTION":  # as the router gives it to nav (191)
                fdi.note_detection(sim.t_s, msg)

        console.print(f"  faces: {faces_text}")
        camera = DemoCamera(sim, run_dir, vision_out, mission.surveillance, faces=faces)
        sim.ticks_hook.append(camera)
    else:
        console.print(f"  [yellow]vision off:[/] {MODEL} absent (python -m "
                      "companion.vision.train_detector)")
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

    from companion.mapping.navigator import Navigator
    from companion.missionrun import MappedFlight, world_grid

    grid, options = world_grid(world), {}
    if nav == "vio":
        from companion.vio.sitl_loop import vio_grid, vio_navigator_options

        grid, options = vio_grid(grid), vio_navigator_options()
    navigator = Navigator(grid, v_max_m_s=mission.speed_m_s, **options)
    executor = MissionExecutor(server.store, mission.origin, mission.speed_m_s,
                               navigator=navigator)
    fdi = FdiComponent(RotorModel.from_airframe(sim.af),
                       zones=[LandingZone(z.name, z.n, z.e) for z in mission.landing_zones],
                       planner=navigator_planner(navigator),
                       spot_check=navigator_spot_check(navigator),
                       on_fault=lambda rep: executor.abort(rep.describe()))
    flight = MappedFlight(sim, executor, navigator, seed, fdi=fdi, truth_map=nav == "mocap")
    vio = None
    if nav == "vio":
        from companion.vio.sitl_loop import SitlVio

        vio = SitlVio(sim, world_name, seed, navigator=navigator)
        sim.ticks_hook.insert(0, vio)  # before the pace hook: its frame time is sim time
    ok = True
    outcome = None
    interrupted = False
    try:
        if vio is None:
            step("estimator healthy (attitude settled, mocap position)", sim.wait_healthy(5))
        else:
            from companion.vio.sitl_loop import wait_vio_position

            step("estimator healthy (attitude settled, VIO position)", wait_vio_position(sim))
        flight.look()
        step(f"mission uploaded by the mission protocol ({len(mission_items(mission))} items)",
             upload_exchange(exchange, mission_items(mission)) == 0)
        step(f"landing zones uploaded as rally points ({len(mission.landing_zones)})",
             upload_exchange(exchange, rally_items(mission), 2) == 0)
        from companion.demo_live import LiveView

        live = LiveView(console, sim, executor, navigator, fdi, camera,
                        len(mission_items(mission)), vio=vio)
        sim.ticks_hook.append(live)
        with live:
            outcome = flight.fly(180.0, lambda t, text: console.print(f"       t={t:5.1f} s  "
                                                                       f"{text}"))
        if faults:
            step(f"fault detected and identified ({len(fdi.reports)} report(s))",
                 _identified(faults, fdi.reports))
            step(f"emergency landing on zone "
                 f"{fdi.landing.choice.zone.name if fdi.landing else '(none)'}",
                 fdi.landing is not None)
        else:
            step("no fault reported by FDI", not fdi.reports)
            step("mission flown" + (f" (stopped: {outcome.reason})" if outcome.stopped_at_s
                                    else ""), outcome.state == "done")
        step("touched down and disarmed", outcome.landed)
        # a flight that struck something, or an FDI that reported rotors nobody broke, is not
        # a result to call OK even when every other step held
        hits = collision_points(sim.vehicle, world)
        step("no collision" + (f" (hit {collision_text(hits)})" if hits else ""), not hits)
        if faults:
            extra = len(fdi.reports) - sum(f.kind == "motor" for f in faults)
            step("no fault report beyond the injected" + (f" ({extra} more)" if extra > 0
                                                          else ""), extra <= 0)
        on_zone = _landed_on_zone(mission, fdi, sim.vehicle.state.pos_m)
        if on_zone is not None:  # the vehicle's belief is not enough: where it truly is
            step(*on_zone)
    except RuntimeError:
        ok = False
    except KeyboardInterrupt:  # Ctrl-C (or SIGTERM): land, then write what ran
        stop.acknowledge()
        ok, interrupted = False, True
        console.print(f"  [yellow]interrupted[/] at t={sim.t_s:5.1f} s: landing where it is")
        executor.abort("interrupted by the user")
        try:
            if sim.fw.debug().armed:
                sim.command(sim.mav.MAV_CMD_NAV_LAND)
                sim.run_until(lambda: not sim.fw.debug().armed, 30.0)
            steps.append(("interrupted; landed and disarmed", not sim.fw.debug().armed,
                          round(sim.t_s, 2)))
        except KeyboardInterrupt:  # a second Ctrl-C: stop at once, still write the report
            stop.acknowledge()
            steps.append(("interrupted twice: stopped in the air", False, round(sim.t_s, 2)))
    finally:
        stop.__exit__(None, None, None)
        gt.close()
        tlog.close()
        if camera is not None:
            camera.close()
        if vio is not None:
            vio.close()
        bridge.router.close()  # and the GCS transport with it
    wall = time.monotonic() - wall0
    pos = np.array([s.pos for s in sim.log])
    planned = np.array([(w.n, w.e) for w in mission.waypoints])
    flying = np.array([p for p in pos if p[2] < -0.8])  # at mission altitude
    dev = polyline_distances(flying[:, :2], planned) if len(flying) else []
    track = outcome.commanded if outcome is not None else np.zeros((0, 2))
    dev_plan = polyline_distances(flying[:, :2], track) if len(flying) and len(track) > 1 \
        else []
    dist = float(np.sum(np.linalg.norm(np.diff(pos[:, :2], axis=0), axis=1))) if len(pos) > 1 \
        else 0.0
    first = mission.landing_zones[0]
    zone = (LandingZone(first.name, first.n, first.e) if fdi.landing is None
            else fdi.landing.choice.zone)  # the FDI's choice, or "here" when none was reachable
    fault_rows = [{"injected": f.describe(), "rotor": f.motor, "at_s": f.at_s} for f in faults]
    for i, rep in enumerate(fdi.reports):
        refined = float(fdi.detector.loss[rep.motor])  # after the refinement intervals
        row = {"reported": rep.describe(), "rotor_reported": rep.motor,
               "thrust_loss_at_alarm": None if math.isnan(rep.thrust_loss) else
               round(rep.thrust_loss, 3), "thrust_loss_est": round(refined, 3),
               "t_s": round(fdi.report_times_s[i], 3)}
        if i < len(fault_rows):
            row["detection_s"] = round(row["t_s"] - fault_rows[i]["at_s"], 3)
            fault_rows[i].update(row)
        else:
            fault_rows.append(row)  # reported without an injected fault: a false alarm
    end = sim.vehicle.state.pos_m
    vio_err = np.array(vio.errors_m) if vio is not None and vio.errors_m else None
    summary = {
        "stage": "mission protocol + executor + mapping/planner + FDI + vision + real firmware "
                 "in SITL; " + ("mocap and ground-truth landmarks instead of VIO"
                                if vio is None else "VIO in the loop, no ground truth"),
        "navigation": nav,
        "planner": {"replans": navigator.replans, "path_switches": navigator.switches,
                    "map_cells_known": int(grid.known().sum()),
                    "map_cells_occupied": int(grid.occupied().sum())},
        "ok": ok, "interrupted": interrupted, "steps": steps,
        "mission_items_reached": executor.reached,
        "sim_time_s": round(sim.t_s, 2), "wall_time_s": round(wall, 2),
        "distance_m": round(dist, 2),
        "path_deviation_mean_m": round(float(np.mean(dev)), 3) if len(dev) else None,
        "path_deviation_max_m": round(float(np.max(dev)), 3) if len(dev) else None,
        "planned_deviation_mean_m": round(float(np.mean(dev_plan)), 3) if len(dev_plan)
        else None,
        "planned_deviation_max_m": round(float(np.max(dev_plan)), 3) if len(dev_plan)
        else None,
        "landing_offset_m": round(math.hypot(end[0] - zone.north_m, end[1] - zone.east_m), 3),
        "hard_contacts": sim.vehicle.hard_contacts, "collisions": sim.vehicle.collisions,
        "collision_points": collision_points(sim.vehicle, world),
        "ate_m": round(float(np.sqrt(np.mean(vio_err ** 2))), 3) if vio_err is not None
        else None,
        "vio": None if vio is None else {
            "estimates_sent": vio.sent, "resets": vio.vio.reset_counter,
            "relocalisations": vio.relocalisations,
            "error_mean_m": round(float(np.mean(vio_err)), 3) if vio_err is not None else None,
            "error_max_m": round(float(np.max(vio_err)), 3) if vio_err is not None else None,
            "frame_ms_mean": round(1e3 * float(np.mean(vio.latencies_s)), 1)
            if vio.latencies_s else None, "statustexts": vio.statustexts[-10:]},
        "faults": fault_rows,
        "vision": ({**camera.summary(world), "faces": faces_text} if camera is not None
                   else None),
        "landing_zone": zone.name,
        "world": f"{world_name} seed {seed}", "groundtruth": str(gt.path),
        "tlog": str(tlog.path), "tlog_frames": dict(tlog.frames),
        "links": {name: {k: v for k, v in st.items() if k in LINK_COUNTERS}
                  for name, st in bridge.stats().items()},
    }
    run_dir.mkdir(parents=True, exist_ok=True)
    if len(sim.log) > 2:
        summary["plot"] = str(plot_flight(run_dir / "flight.png", world, sim.log, planned, grid,
                                          track, collisions=summary["collision_points"]))
    from collections import Counter

    from companion.demo_report import write_report

    events = [(t, f"{'ok' if good else 'FAILED'}: {name}") for name, good, t in steps]
    events += outcome.events if outcome is not None else []
    summary["report"] = str(write_report(
        run_dir, summary, sim.log, sorted(events),
        dict(Counter(m.get_type() for m in sim.messages)),
        None if vio is None else (np.array(vio.error_times_s), np.array(vio.errors_m))))
    (run_dir / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print_table("Veg demo summary", ["item", "value"], [
        ["result", "OK" if ok else "FAILED"],
        ["simulated / wall time", f"{summary['sim_time_s']} s / {summary['wall_time_s']} s"],
        ["distance flown", f"{summary['distance_m']} m"],
        ["deviation from the planned path (mean / max)",
         f"{summary['planned_deviation_mean_m']} / {summary['planned_deviation_max_m']} m"],
        ["deviation from the waypoint lines (mean / max)",
         f"{summary['path_deviation_mean_m']} / {summary['path_deviation_max_m']} m"],
        ["landing offset from the zone", f"{summary['landing_offset_m']} m ({zone.name})"],
        ["faults (FDI)", "; ".join(
            f"{r.get('injected', 'none injected')} -> "
            + (f"{r['reported']} after {r['detection_s'] * 1e3:.0f} ms" if "detection_s" in r
               else r.get("reported", "NOT detected")) for r in fault_rows) or "none"],
        ["hard contacts / collisions", f"{summary['hard_contacts']} / {summary['collisions']}"
         + (f": {collision_text(summary['collision_points'])}"
            if summary["collision_points"] else "")],
        ["planner: replans / path switches", f"{navigator.replans} / {navigator.switches}"],
        ["map: cells seen / occupied", f"{summary['planner']['map_cells_known']} / "
                                       f"{summary['planner']['map_cells_occupied']}"],
        ["vision: frames / detections / tracks", "off" if camera is None else
         f"{summary['vision']['frames']} / {summary['vision']['detections']} / "
         f"{summary['vision']['tracks']}"],
        ["objects found (track within 1 m)", "-" if camera is None else
         f"{summary['vision']['objects_found']}/{summary['vision']['objects_in_world']} "
         f"(position error {summary['vision']['position_error_mean_m']} m)"],
        ["ATE (VIO vs ground truth, unaligned RMSE)",
         "mocap in the loop (the default, --nav vio, flies on VIO)" if vio is None else
         f"{summary['ate_m']} m (max {summary['vio']['error_max_m']} m, "
         f"{summary['vio']['resets']} resets, "
         f"{summary['vio']['relocalisations']} relocalisations)"],
        ["outputs", str(run_dir)],
    ], console)
    sim.vehicle.close()
    return 130 if interrupted else (0 if ok else 1)


def _identified(faults, reports) -> bool:
    """Was every injected rotor fault reported, rotor right, in order?"""
    rotors = [f.motor for f in faults if f.kind == "motor"]
    return len(reports) >= len(rotors) and all(
        r.motor == m for r, m in zip(reports, rotors, strict=False))
