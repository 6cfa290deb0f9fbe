"""The ``veg`` command line.

Verb groups appear here only once they work; later issues add theirs (sim, companion,
mission, fw, faces, log). Errors a user can cause are printed as one line and exit with
code 2, with no traceback.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence

from companion import __version__
from companion.errors import VegError

EXIT_USAGE = 2


def _parse_speed(text: str) -> float:
    """``--speed``: a positive real-time factor, or 'max' (as fast as the CPU allows)."""
    import math

    try:
        speed = math.inf if text == "max" else float(text)
    except ValueError:
        speed = math.nan
    if not speed > 0:
        raise VegError(f"--speed {text!r}: give a positive number or 'max'")
    return speed


def _cmd_demo(args: argparse.Namespace) -> int:
    from pathlib import Path

    from companion import demo

    return demo.run(seed=args.seed, gcs=args.gcs, speed=_parse_speed(args.speed),
                    fault=args.fault, world_name=args.world, gui=args.gui, nav=args.nav,
                    faces_db=Path(args.faces_db) if args.faces_db else None)


TRIAL_BENCHES = ("maze", "faults")


def _cmd_bench(args: argparse.Namespace) -> int:
    from companion import bench

    kwargs = {"trials": args.trials} if args.trials else {}
    if args.trials and args.name not in TRIAL_BENCHES:
        raise VegError(f"--trials applies to `veg bench {'|'.join(TRIAL_BENCHES)}`, "
                       f"not to {args.name!r}")
    if args.clearance:
        if args.name not in TRIAL_BENCHES:
            raise VegError(f"--clearance applies to `veg bench {'|'.join(TRIAL_BENCHES)}`, "
                           f"not to {args.name!r}")
        if not 0.35 <= args.clearance <= 1.0:
            raise VegError(f"--clearance {args.clearance:g}: give metres from the "
                           "navigator's 0.35 m radius (shortest paths) to 1")
        kwargs["clearance_m"] = args.clearance
    if args.nav != "mocap":
        if args.name != "maze":
            raise VegError(f"--nav applies to `veg bench maze` (and `veg demo`), not to "
                           f"{args.name!r}")
        kwargs["nav_source"] = args.nav
    if args.no_reloc:
        if args.name != "maze" or args.nav != "vio":
            raise VegError("--no-reloc applies to `veg bench maze --nav vio`")
        kwargs["relocalise"] = False
    if args.objects:
        if args.name != "maze" or args.nav != "vio":
            raise VegError("--objects applies to `veg bench maze --nav vio`")
        kwargs["objects"] = True
    for opt in ("coco", "faces"):
        if getattr(args, opt):
            if args.name != "vision":
                raise VegError(f"--{opt} applies to `veg bench vision`, not to {args.name!r}")
            kwargs[opt] = getattr(args, opt)
    bench.get(args.name)(quick=args.quick, seed=args.seed, **kwargs)
    return 0


def _cmd_dialect_generate(args: argparse.Namespace) -> int:
    from companion.link import dialect

    if args.if_stale and dialect.is_fresh(dialect.PYTHON_OUT_DIR) and dialect.is_fresh(
        dialect.C_OUT_DIR
    ):
        return 0
    dialect.generate(c_output=True)
    print(f"generated {dialect.PYTHON_MODULE} and {dialect.C_OUT_DIR}")
    return 0


def _cmd_dialect_check(args: argparse.Namespace) -> int:
    from companion.link import dialect

    problems = dialect.check()
    for p in problems:
        print(p, file=sys.stderr)
    if not problems:
        print("generated dialect code is up to date")
    return 1 if problems else 0


def _cmd_dialect_ids(args: argparse.Namespace) -> int:
    from companion.link import dialect

    mav = dialect.load()
    used = dialect.used_message_ids_in_bundled_dialects()
    ours = sorted(i for i in mav.mavlink_map if i in dialect.VEG_MESSAGE_IDS)
    block = dialect.VEG_MESSAGE_IDS
    clashes = [i for i in block if i in used]
    print(f"Veg block {block.start}-{block.stop - 1}; messages: "
          + ", ".join(f"{i} {mav.mavlink_map[i].msgname}" for i in ours))
    print("clashes with bundled dialects: " + (", ".join(map(str, clashes)) or "none"))
    return 1 if clashes else 0


def _cmd_link_watch(args: argparse.Namespace) -> int:
    import time

    from companion.link.link import MavLink

    link = MavLink(args.connection)
    t_end = time.monotonic() + args.timeout
    count = 0
    try:
        while time.monotonic() < t_end and (args.count <= 0 or count < args.count):
            for msg in link.receive():
                count += 1
                print(f"{msg.get_srcSystem()}/{msg.get_srcComponent()} {msg}")
            time.sleep(0.005)
    finally:
        s = link.stats()
        print(
            f"{s.name}: rx {s.rx_msgs} msgs, bad CRC {s.bad_crc}, unknown id {s.unknown_id}, "
            f"dropped {s.dropped_bytes} B",
            file=sys.stderr,
        )
        link.close()
    return 0 if count or args.count <= 0 else 1


def _cmd_fw_build(args: argparse.Namespace) -> int:
    from companion.fw import build

    build.make("host")
    print(f"host library: {build.FW_DIR / 'build/host/libvegfc.so'}")
    size = build.avr_size()
    print(f"AVR: flash {size.flash_bytes} B / {build.FLASH_LIMIT_BYTES} B, "
          f"static RAM {size.ram_bytes} B / {build.RAM_LIMIT_BYTES} B")
    if not size.fits:
        print("AVR build refused by the size check (see `veg bench firmware`)", file=sys.stderr)
        return 1
    print(f"AVR: {build.AVR_HEX}")
    return 0


def _cmd_fw_size(args: argparse.Namespace) -> int:
    from companion.fw import build

    size = build.avr_size()
    print(f"flash_bytes {size.flash_bytes} (limit {build.FLASH_LIMIT_BYTES})")
    print(f"static_ram_bytes {size.ram_bytes} (limit {build.RAM_LIMIT_BYTES})")
    return 0 if size.fits else 1


def _cmd_fw_cycles(args: argparse.Namespace) -> int:
    from companion.fw import build

    cyc = build.avr_cycles()
    for row in cyc.rows:
        print(row)
    for name, value in cyc.segments.items():
        print(f"segment {name} {value:.0f}")
    print(f"max {cyc.max_cycles} cycles per step, flight mean {cyc.flight_mean_cycles:.0f} "
          f"({cyc.mcu} in simavr); budget at 100 Hz: {build.CYCLE_BUDGET_100HZ}")
    return 0 if cyc.max_cycles <= build.CYCLE_BUDGET_100HZ else 1


def _cmd_fw_gains(args: argparse.Namespace) -> int:
    from companion.fw import gains

    if args.check:
        if gains.is_current(args.airframe):
            print(f"{gains.GAINS_HEADER} is current")
            return 0
        print(f"{gains.GAINS_HEADER} differs from what `veg fw gains` generates", file=sys.stderr)
        return 1
    print(f"wrote {gains.generate(args.airframe)}")
    return 0


def _cmd_fw_flash(args: argparse.Namespace) -> int:
    from companion.fw import build

    print(build.flash(args.port, args.bootloader, dry_run=args.dry_run))
    return 0


def _cmd_sim(args: argparse.Namespace) -> int:
    import json
    import math
    from datetime import UTC, datetime
    from pathlib import Path

    from sitl.faults import parse_faults
    from sitl.scenario import load_scenario
    from sitl.session import SessionConfig, SimSession

    if args.scenario:  # a scenario file sets what the options would
        sc = load_scenario(args.scenario)
        args.world, args.seed, args.mocap, args.wind = sc.world, sc.seed, sc.mocap, sc.wind_m_s
        args.duration, args.airframe = sc.duration_s, sc.airframe
        args.fault = ";".join(sc.faults)

    speed = _parse_speed(args.speed)
    out = Path(args.out) if args.out else Path("results/sim") / datetime.now(UTC).strftime(
        "%Y%m%dT%H%M%SZ")
    cfg = SessionConfig(world=args.world, seed=args.seed, mocap=args.mocap, wind_m_s=args.wind,
                        faults=parse_faults(args.fault) if args.fault else [], speed=speed,
                        fc=args.fc, gui=args.gui, out_dir=out, airframe=args.airframe,
                        duration_s=args.duration if args.duration > 0 else math.inf)
    session = SimSession(cfg)
    print(f"veg sim: world {cfg.world} (seed {cfg.seed}), FC UART on {cfg.fc}, "
          f"speed {args.speed}, ground truth in {out}", flush=True)
    try:
        summary = session.run()
    finally:
        session.close()
    print(json.dumps(summary, indent=2))
    return 0


def _cmd_companion(args: argparse.Namespace) -> int:
    import json
    from pathlib import Path

    from companion.link.link import MavLink
    from companion.link.signing import Signer, load_key
    from companion.link.timesync import TimeSync
    from companion.node import CompanionNode
    from companion.runtime.component import WallClock
    from companion.runtime.heartbeat import Heartbeat

    key = load_key(args.signing_key) if args.signing_key else None
    links = {"fc": MavLink(args.fc, strip_signatures=True)}  # the FC link stays unsigned
    for i, conn in enumerate(args.gcs):
        signer = Signer(key, link_id=i + 1) if key is not None else None
        links[f"gcs{i}" if len(args.gcs) > 1 else "gcs"] = MavLink(conn, signer=signer)
    if args.api:
        links["api"] = MavLink(args.api)
    from companion.mission import protocol
    from companion.mission.executor import MissionExecutor
    from companion.mission.origin import OriginHome
    from companion.mission.schema import Origin

    server = protocol.MissionServer(1, 1, validate=lambda items, mtype: executor.validate(
        items, mtype))
    executor = MissionExecutor(server.store, Origin())

    def new_origin(origin: Origin) -> None:
        executor.origin = origin

    from companion.mission.executor import MissionStartProxy, is_mission_start
    from companion.params import ParamServer

    def param_changed(name: str, value: float) -> None:
        executor.apply_param(name, value)

    params = ParamServer(path=Path(args.params) if args.params else None,
                         on_change=param_changed)
    for name, value in params.values.items():
        executor.apply_param(name, value)
    from companion.airframe import load_airframe
    from companion.fdi.component import FdiComponent
    from companion.fdi.emergency import LandingZone
    from companion.fdi.model import RotorModel
    from companion.mission.convert import global_to_ned

    def landing_zones() -> list[LandingZone]:  # the rally points uploaded, in local NED
        return [LandingZone(f"rally{k}", *global_to_ned(executor.origin, it.x / 1e7,
                                                         it.y / 1e7))
                for k, it in enumerate(server.store.rally)]

    fdi = FdiComponent(RotorModel.from_airframe(load_airframe(args.airframe)),
                       on_fault=lambda rep: executor.abort(rep.describe()),
                       zones_provider=landing_zones)
    timesync = TimeSync(1, 191)
    comps = [Heartbeat(1, 191), Heartbeat(1, 197), Heartbeat(1, 100), timesync,
             server, OriginHome(Origin(), on_origin=new_origin), executor,
             MissionStartProxy(executor), params, fdi]
    clock = WallClock()
    camera = worker = vio = None
    if args.vio and not args.camera:
        raise VegError("--vio needs --camera (the camera VIO reads)")
    if args.camera:
        camera, worker, vision = _onboard_vision(args)
        comps.append(vision)
    if args.vio:
        vio = _onboard_vio(args, camera, clock, timesync)
        comps.append(vio)
    node = CompanionNode(clock, comps, links, Path(args.tlog_dir) if args.tlog_dir else None,
                         proxied={(1, 1): set(protocol.MESSAGE_TYPES)},
                         intercept=is_mission_start)
    print(f"veg companion: FC {args.fc}, GCS {', '.join(args.gcs) or '-'}"
          f"{' (signed)' if key is not None else ''}, API {args.api or '-'}", flush=True)
    import select

    next_status = 5.0
    try:
        while args.duration <= 0 or clock.now_s() < args.duration:
            fds = [fd for link in links.values() if (fd := link.transport.fileno()) is not None]
            select.select(fds, [], [], 0.002)  # wake on traffic, tick at least every 2 ms
            node.tick()
            if clock.now_s() >= next_status:
                next_status += 5.0
                print(json.dumps({"t_s": round(clock.now_s(), 1), "links": {
                    k: {f: v[f] for f in ("rx_msgs", "tx_msgs", "bad_crc", "dropped_bytes",
                                          "no_route", "bad_signature", "unsigned_refused")}
                    for k, v in node.router.stats().items()
                }}), flush=True)
    except KeyboardInterrupt:
        pass
    finally:
        final = {"final": node.router.stats()}
        if camera is not None:
            final["vision"] = {"frames": camera.frames, "submitted": vision.submitted,
                               "done": worker.done, "dropped": worker.dropped,
                               "no_pose": vision.no_pose, "wrong_size": vision.wrong_size,
                               "reported": vision.reported, "camera": camera.error or "ok"}
            camera.close()
            worker.close()
        if vio is not None:
            final["vio"] = vio.health()
            vio.close()
        print(json.dumps(final, default=str), flush=True)
        node.close()
    return 0


def _onboard_vio(args: argparse.Namespace, camera, clock, timesync):
    """The VIO component on ``camera`` (a CameraThread), its estimator in a worker process;
    frames are put on the companion clock (V4L2: the driver's monotonic stamp; a video file:
    when it is played) and on the FC's by TIMESYNC."""
    from companion.vio.calibration import load_calibration, sitl_calibration
    from companion.vio.component import VioComponent, WorkerVio
    from companion.vio.sources import Frame, V4L2Source

    calib = load_calibration(args.camera_calib) if args.camera_calib else sitl_calibration()
    newest = camera.reader()
    live = isinstance(camera.source, V4L2Source)

    def grab() -> Frame | None:
        f = newest()
        if f is None:
            return None
        t = clock.from_monotonic(f.t_s) if live else clock.now_s()
        return Frame(f.seq, t, f.image)

    comp = VioComponent(grab, WorkerVio(calib), timesync.fc_time_us,
                        time_offset_s=calib.time_offset_s)
    print(f"veg companion: VIO on {args.camera} -> VISION_POSITION_ESTIMATE to the FC",
          flush=True)
    return comp


def _onboard_vision(args: argparse.Namespace):
    """(camera thread, worker process, component) for ``veg companion --camera``."""
    from pathlib import Path

    from companion.vio.calibration import load_calibration, sitl_calibration
    from companion.vision.camera import CameraThread, open_camera
    from companion.vision.component import VisionComponent
    from companion.vision.detector import DEFAULT_MODEL
    from companion.vision.worker import VisionWorker, WorkerSettings

    if args.camera_calib:
        calib = load_calibration(args.camera_calib)
    else:
        calib = sitl_calibration()
        print("veg companion: no --camera-calib, using the SITL camera's calibration "
              f"({calib.width}x{calib.height})", flush=True)
    model = Path(args.vision_model) if args.vision_model else DEFAULT_MODEL
    if not model.is_file():
        raise VegError(f"vision model {model}: no such file (--vision-model)")
    source = open_camera(args.camera, args.timestamps, calib.width, calib.height, calib.fps)
    worker = VisionWorker(WorkerSettings(str(model), tuple(map(tuple, calib.K.tolist())),
                                         args.survlog, args.faces_db or None))
    camera = CameraThread(source)
    vision = VisionComponent(camera.latest, worker, calib.r_body_cam, calib.t_body_cam,
                             args.vision_rate, image_size=(calib.width, calib.height))
    print(f"veg companion: vision on {args.camera} at {args.vision_rate:g} Hz, model "
          f"{model.name}, log {args.survlog}", flush=True)
    return camera, worker, vision


def _cmd_mission(args: argparse.Namespace) -> int:
    from pathlib import Path

    import yaml

    from companion.mission import convert
    from companion.mission.schema import load_mission

    if args.action == "import-plan":
        m = convert.read_plan(args.file)
        out = Path(args.output or Path(args.file).with_suffix(".yaml"))
        out.write_text(yaml.safe_dump(m.model_dump(exclude_defaults=False), sort_keys=False))
        print(f"wrote {out} ({len(m.waypoints)} waypoints, {len(m.landing_zones)} zones)")
        return 0
    m = load_mission(args.file)  # nothing goes anywhere before the whole file is valid
    if args.action == "validate":
        print(f"{args.file}: valid: {len(m.waypoints)} waypoints, "
              f"{len(m.landing_zones)} landing zones, {len(convert.mission_items(m))} items")
    elif args.action == "export-plan":
        out = Path(args.output or Path(args.file).with_suffix(".plan"))
        convert.write_plan(m, out)
        print(f"wrote {out}")
    elif args.action == "upload":
        from companion.mission.client import upload

        n, r = upload(m, args.to)
        print(f"uploaded {n} mission items and {r} rally points to {args.to}")
    return 0


def _cmd_faces(args: argparse.Namespace) -> int:
    from pathlib import Path

    from companion.bench.results import print_table
    from companion.vision.facedb import FaceDB, crops_from_folder, evaluate
    from companion.vision.faces import (
        ENOUGH_BACKGROUND_PEOPLE,
        FEW_PEOPLE_FOR_CALIBRATION,
        FaceAligner,
    )

    if args.action == "eval":
        r = evaluate(Path(args.dir), args.enroll, args.unknown, args.splits, args.seed,
                     features=args.features)
        print_table(f"veg faces eval: {args.dir} ({r['people']} people, {r['images']} images, "
                    f"{r['splits']} splits, {r['enroll_per_person']} enrolled per person, "
                    f"{r['unknown_people']} left out; PCA on {r['features']})",
                    ["metric", "value"], [
                        ["faces detected (Haar)", f"{r['faces_detected']}/{r['images']}"],
                        ["accuracy (enrolled people, rejection = wrong)",
                         f"{r['accuracy_mean']:.3f} +- {r['accuracy_std']:.3f}"],
                        ["closed-set accuracy (nearest person)",
                         f"{r['closed_set_accuracy_mean']:.3f}"],
                        ["false-positive rate (people not enrolled)",
                         f"{r['false_positive_rate_mean']:.3f} +- "
                         f"{r['false_positive_rate_std']:.3f}"],
                        ["ms per face (detect + crop / identify)",
                         f"{r['ms_per_face']:.2f} ({r['align_ms_per_face']:.2f} / "
                         f"{r['identify_ms_per_face']:.3f})"]])
        return 0
    db = FaceDB(Path(args.db))
    if args.action == "enroll":
        crops, missed = crops_from_folder(Path(args.dir), FaceAligner())
        db.add(args.name, crops, background=True if args.background else None)
        db.model()  # refuses (clear error) before anything is written if it cannot fit
        db.save()
        role = " (background: calibrates, never named)" if args.name in db.background else ""
        print(f"enrolled {len(crops)} faces of {args.name}{role} into {db.path}"
              + (f"; no face found in {len(missed)}: " + ", ".join(p.name for p in missed)
                 if missed else ""))
        people = len(db.counts())
        if people < FEW_PEOPLE_FOR_CALIBRATION and len(db.background) < ENOUGH_BACKGROUND_PEOPLE:
            print(f"warning: {people} people enrolled, {len(db.background)} of them "
                  "background; the unknown-face threshold is calibrated by leaving each "
                  f"person out, and with fewer than {FEW_PEOPLE_FOR_CALIBRATION} it lets "
                  "through more strangers (ORL: 8-31 % with 3-12 people, 3 % with 20, none "
                  f"with {ENOUGH_BACKGROUND_PEOPLE} background people): enrol "
                  f"{ENOUGH_BACKGROUND_PEOPLE} or more people who are not on the watch list "
                  "with --background",
                  file=sys.stderr)
    elif args.action == "list":
        counts = db.counts()
        if not counts:
            print(f"nobody enrolled in {db.path}")
        for name, n in counts.items():
            print(f"{name}\t{n} faces" + ("\tbackground" if name in db.background else ""))
    elif args.action == "remove":
        n = db.remove(args.name)
        db.save()
        print(f"removed {args.name} ({n} faces) from {db.path}")
    return 0


def _cmd_log_export(args: argparse.Namespace) -> int:
    from pathlib import Path

    from companion.vision.survlog import export

    if not args.csv and not args.geojson:
        raise VegError("veg log export: give --csv FILE and/or --geojson FILE")
    origin = None
    if args.mission:
        from companion.mission.schema import load_mission

        origin = load_mission(Path(args.mission)).origin
    n = export(Path(args.db), Path(args.csv) if args.csv else None,
               Path(args.geojson) if args.geojson else None, origin)
    print(f"exported {n} rows of {args.db}"
          + (f" to {args.csv}" if args.csv else "") + (f" to {args.geojson}" if args.geojson
                                                       else ""))
    return 0


def _cmd_vision_detect(args: argparse.Namespace) -> int:
    from pathlib import Path

    import cv2

    from companion.vision.detector import CLASSES, DEFAULT_MODEL, Detector, DetectorConfig

    classes = tuple(c.strip() for c in args.classes.split(",")) if args.classes else CLASSES
    model = Path(args.model) if args.model else DEFAULT_MODEL
    det = Detector.load(model, args.names or None,
                        DetectorConfig(conf_threshold=args.conf, nms_iou=args.nms,
                                       classes=classes))
    for path in args.images:
        img = cv2.imread(path, cv2.IMREAD_COLOR)
        if img is None:
            print(f"{path}: cannot read an image, skipped", file=sys.stderr)
            continue
        for d in det.detect(img):
            x1, y1, x2, y2 = d.box
            print(f"{path}\t{d.cls}\t{d.conf:.3f}\t{x1:.0f} {y1:.0f} {x2:.0f} {y2:.0f}")
    return 0


def build_parser() -> argparse.ArgumentParser:
    """The argument parser with every working verb."""
    from companion import bench

    parser = argparse.ArgumentParser(
        prog="veg",
        description="Veg: GPS-free autonomy for a low-cost quadcopter (companion, firmware, SITL).",
    )
    parser.add_argument("--version", action="version", version=f"veg {__version__}")
    sub = parser.add_subparsers(dest="verb", metavar="VERB")
    sub.required = True

    p = sub.add_parser("demo", help="run the main demo (stage: SITL flight of the real firmware)")
    p.add_argument("--world", default="maze",
                   help="world of the demo mission: maze, field or hall "
                        "(missions/<world>_survey.yaml)")
    p.add_argument("--seed", type=int, default=0, help="world seed (default 0)")
    p.add_argument("--speed", default="max", help="real-time factor or 'max' (default max)")
    p.add_argument("--gui", action="store_true", help="open pybullet's 3-D view (a display)")
    p.add_argument("--nav", choices=("mocap", "vio"), default="vio",
                   help="the FC's position and the map: vio (default): VIO on the rendered "
                        "camera and the FC's IMU, no ground truth in the loop; or mocap: "
                        "ground-truth position and true landmarks (the stage before VIO)")
    p.add_argument("--gcs", default="udpout:127.0.0.1:14550",
                   help="ground-station endpoint (default udpout:127.0.0.1:14550)")
    p.add_argument("--fault", default="",
                   help="inject rotor faults, e.g. motor=2,at=40 (rotor 0-3, sim time s; "
                        "thrust=K for a partial loss; ';' for several): the emergency path runs")
    p.add_argument("--faces-db", default="",
                   help="face database the vision stage matches faces against (veg faces "
                        "enroll); default: the default store when anyone is enrolled in it")
    p.set_defaults(func=_cmd_demo)

    p = sub.add_parser("bench", help="run a benchmark; writes results/bench/NAME.json")
    p.add_argument("name", choices=sorted(bench.BENCHES),
                   help="; ".join(f"{k}: {v[1]}" for k, v in sorted(bench.BENCHES.items())))
    p.add_argument("--quick", action="store_true", help="small version for smoke tests (< 1 min)")
    p.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    p.add_argument("--trials", type=int, default=0,
                   help="maze: seeded mazes (20); faults: trials per scenario and FDI (10)")
    p.add_argument("--nav", choices=("mocap", "vio"), default="mocap",
                   help="maze: the FC's position and the map from mocap + true landmarks "
                        "(default) or from VIO (no ground truth in the loop)")
    p.add_argument("--no-reloc", action="store_true",
                   help="maze --nav vio: VIO without its keyframe database (no "
                        "relocalisation), for comparison")
    p.add_argument("--objects", action="store_true",
                   help="maze --nav vio: the people the detector sees are obstacles in the "
                        "map too (companion.mapping.objects)")
    p.add_argument("--clearance", type=float, default=0.0,
                   help="maze, faults: the mission legs' preferred clearance from obstacles "
                        "[m] (default the navigator's 0.5; 0.35: shortest paths at its radius)")
    p.add_argument("--coco", default="",
                   help="vision: a YOLO-format real-image set (default shared/data/coco128)")
    p.add_argument("--faces", default="",
                   help="vision: faces, one folder per person (default shared/data ORL)")
    p.set_defaults(func=_cmd_bench)

    p = sub.add_parser("dialect", help="the Veg MAVLink dialect (veg.xml)")
    dsub = p.add_subparsers(dest="action", metavar="ACTION")
    dsub.required = True
    g = dsub.add_parser("generate", help="generate Python and C code with mavgen")
    g.add_argument("--if-stale", action="store_true", help="only when inputs changed")
    g.set_defaults(func=_cmd_dialect_generate)
    dsub.add_parser("check", help="fail if generated code is stale or edited").set_defaults(
        func=_cmd_dialect_check)
    dsub.add_parser("ids", help="show Veg's message ids and check them against bundled dialects"
                    ).set_defaults(func=_cmd_dialect_ids)

    p = sub.add_parser("fw", help="flight-controller firmware: build, size, cycles, gains, flash")
    fsub = p.add_subparsers(dest="action", metavar="ACTION")
    fsub.required = True
    fsub.add_parser("build", help="build the host library and the ATmega328P firmware"
                    ).set_defaults(func=_cmd_fw_build)
    fsub.add_parser("size", help="flash and static RAM of the AVR build against the limits"
                    ).set_defaults(func=_cmd_fw_size)
    fsub.add_parser("cycles", help="CPU cycles per control step on the AVR, run in simavr"
                    ).set_defaults(func=_cmd_fw_cycles)
    g = fsub.add_parser("gains", help="generate fc_firmware/generated/gains.h from the airframe")
    g.add_argument("--airframe", default="veg_quad", help="airframe name or YAML path")
    g.add_argument("--check", action="store_true", help="fail if the committed header is stale")
    g.set_defaults(func=_cmd_fw_gains)
    fl = fsub.add_parser("flash", help="program an Arduino Nano through its bootloader (avrdude)")
    fl.add_argument("--port", required=True, help="serial port of the Nano, e.g. /dev/ttyUSB0")
    fl.add_argument("--bootloader", default="optiboot", choices=["optiboot", "old"],
                    help="optiboot (115200 baud, default) or old ATmegaBOOT (57600)")
    fl.add_argument("--dry-run", action="store_true", help="print the avrdude command only")
    fl.set_defaults(func=_cmd_fw_flash)

    p = sub.add_parser("sim", help="run the pybullet simulator with the real firmware (FC on TCP)")
    p.add_argument("--world", default="maze", help="maze, field or hall (default maze)")
    p.add_argument("--seed", type=int, default=0, help="world and noise seed (default 0)")
    p.add_argument("--mocap", action="store_true",
                   help="feed ground-truth VISION_POSITION_ESTIMATE")
    p.add_argument("--wind", type=float, default=0.0, help="steady wind m/s (+ Dryden turbulence)")
    p.add_argument("--fault", default="", help="e.g. motor=2,at=20,thrust=0 (';' for several)")
    p.add_argument("--speed", default="1", help="real-time factor, or 'max' (default 1)")
    p.add_argument("--duration", type=float, default=0.0,
                   help="simulated seconds (0: until Ctrl-C)")
    p.add_argument("--fc", default="tcpin:0.0.0.0:5760", help="where the FC's UART listens")
    p.add_argument("--gui", action="store_true", help="open pybullet's GUI")
    p.add_argument("--out", default="", help="output folder (default results/sim/<time>)")
    p.add_argument("--airframe", default="veg_quad", help="airframe name or YAML path")
    p.add_argument("--scenario", default="", help="YAML scenario (world, seed, wind, faults...)")
    p.set_defaults(func=_cmd_sim)

    p = sub.add_parser("companion", help="run the companion: MAVLink router and components")
    p.add_argument("--fc", required=True,
                   help="FC link, e.g. /dev/serial0,500000 or tcp:127.0.0.1:5760 (SITL)")
    p.add_argument("--gcs", action="append", default=[],
                   help="ground-station link, e.g. udpout:192.168.1.10:14550 (repeatable)")
    p.add_argument("--api", default="", help="API link for MAVSDK, e.g. udpin:0.0.0.0:14540")
    p.add_argument("--tlog-dir", default="", help="write a .tlog of every link here")
    p.add_argument("--params", default="", help="YAML file that keeps the companion's params")
    p.add_argument("--airframe", default="veg_quad",
                   help="airframe name or YAML for the rotor-fault detector (veg_quad)")
    p.add_argument("--signing-key", default="",
                   help="MAVLink 2 signing on the GCS links: key file (32 bytes, 64 hex digits "
                        "or a passphrase line, as MAVProxy's `signing setup`)")
    p.add_argument("--camera", default="",
                   help="onboard vision from this camera: a V4L2 device (/dev/video0 or 0) or "
                        "a video file (with --timestamps); none: no vision")
    p.add_argument("--vio", action="store_true",
                   help="run VIO on --camera and send its VISION_POSITION_ESTIMATE to the FC "
                        "(the FC's position source without mocap)")
    p.add_argument("--timestamps", default=None,
                   help="a video file's frame times (one per line, seconds)")
    p.add_argument("--camera-calib", default="",
                   help="camera calibration YAML (intrinsics, body-camera extrinsics; the file "
                        "VIO reads); default: the SITL camera's")
    p.add_argument("--vision-model", default="",
                   help="detector (ONNX or Darknet .cfg); default: Veg's own")
    p.add_argument("--vision-rate", type=float, default=5.0, help="frames per second to detect")
    p.add_argument("--faces-db", default="", help="face database to match against (veg faces)")
    p.add_argument("--survlog", default="surveillance.sqlite",
                   help="the surveillance log (SQLite) the vision worker writes")
    p.add_argument("--duration", type=float, default=0.0, help="seconds (0: until Ctrl-C)")
    p.set_defaults(func=_cmd_companion)

    p = sub.add_parser("mission", help="mission files: validate, export/import plans, upload")
    msub = p.add_subparsers(dest="action", metavar="ACTION")
    msub.required = True
    for name, text in (("validate", "check a mission YAML (errors name file, line, field)"),
                       ("export-plan", "write a QGroundControl .plan"),
                       ("import-plan", "read a QGroundControl .plan into a mission YAML")):
        q = msub.add_parser(name, help=text)
        q.add_argument("file")
        if name != "validate":
            q.add_argument("-o", "--output", default="")
        q.set_defaults(func=_cmd_mission)
    q = msub.add_parser("upload", help="upload over the MAVLink mission protocol")
    q.add_argument("file")
    q.add_argument("--to", required=True, help="connection, e.g. udpout:127.0.0.1:14540")
    q.set_defaults(func=_cmd_mission)

    from companion.vision.facedb import DEFAULT_DB
    from companion.vision.faces import DEFAULT_FEATURES, FEATURE_KINDS

    p = sub.add_parser("faces", help="face recognition: enroll, list, remove people; evaluate")
    fsub = p.add_subparsers(dest="action", metavar="ACTION")
    fsub.required = True
    q = fsub.add_parser("enroll", help="add a person from a folder of their images")
    q.add_argument("name")
    q.add_argument("dir")
    q.add_argument("--background", action="store_true",
                   help="a person not on the watch list: calibrates the unknown-face "
                        "threshold, never named")
    q2 = fsub.add_parser("list", help="the people enrolled")
    q3 = fsub.add_parser("remove", help="remove a person")
    q3.add_argument("name")
    for q_ in (q, q2, q3):
        q_.add_argument("--db", default=str(DEFAULT_DB),
                        help=f"face database file (default {DEFAULT_DB}; env VEG_FACES_DB)")
        q_.set_defaults(func=_cmd_faces)
    q = fsub.add_parser("eval", help="accuracy, false positives and ms/face on a folder of "
                                     "people (one sub-folder each, e.g. the ORL faces)")
    q.add_argument("dir")
    q.add_argument("--enroll", type=int, default=5, help="images enrolled per person (5)")
    q.add_argument("--unknown", type=int, default=10, help="people left out of enrolment (10)")
    q.add_argument("--splits", type=int, default=10, help="random splits (10)")
    q.add_argument("--seed", type=int, default=0, help="split seed (0)")
    q.add_argument("--features", choices=FEATURE_KINDS, default=DEFAULT_FEATURES,
                   help=f"what the PCA is fitted on: HOG descriptors of the crop or its "
                        f"pixels (classic eigenfaces) (default {DEFAULT_FEATURES})")
    q.set_defaults(func=_cmd_faces)

    p = sub.add_parser("log", help="the surveillance log: export")
    lgs = p.add_subparsers(dest="action", metavar="ACTION")
    lgs.required = True
    q = lgs.add_parser("export", help="write a surveillance log as CSV and/or GeoJSON")
    q.add_argument("db", help="the SQLite surveillance log")
    q.add_argument("--csv", default="", help="CSV file to write")
    q.add_argument("--geojson", default="", help="GeoJSON file to write")
    q.add_argument("--mission", default="",
                   help="mission YAML whose origin turns NED into WGS-84 (default: local m)")
    q.set_defaults(func=_cmd_log_export)

    p = sub.add_parser("vision", help="onboard vision tools: run a detector on images")
    vs = p.add_subparsers(dest="action", metavar="ACTION")
    vs.required = True
    q = vs.add_parser("detect", help="print the detections in image files")
    q.add_argument("images", nargs="+")
    q.add_argument("--model", default="", help="Darknet .cfg (with .weights) or .onnx "
                   "(YOLOv5/YOLOv8 layouts); default Veg's own detector")
    q.add_argument("--names", default="", help="class-names file (default <model>.names or "
                   "coco.names beside the model)")
    q.add_argument("--conf", type=float, default=0.25, help="confidence threshold (0.25)")
    q.add_argument("--nms", type=float, default=0.45, help="NMS IoU (0.45)")
    q.add_argument("--classes", default="", help="class filter, e.g. person,car")
    q.set_defaults(func=_cmd_vision_detect)

    p = sub.add_parser("link", help="MAVLink link tools")
    lsub = p.add_subparsers(dest="action", metavar="ACTION")
    lsub.required = True
    w = lsub.add_parser("watch", help="print the messages arriving on a connection")
    w.add_argument(
        "connection", help="e.g. udpin:0.0.0.0:14550, tcp:127.0.0.1:5760, /dev/ttyUSB0,500000"
    )
    w.add_argument("--count", type=int, default=0, help="stop after N messages (0: no limit)")
    w.add_argument("--timeout", type=float, default=10.0, help="stop after S seconds (default 10)")
    w.set_defaults(func=_cmd_link_watch)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point of the ``veg`` console script."""
    parser = build_parser()
    args = parser.parse_args(argv)
    from companion.interrupts import Interrupts

    try:  # SIGTERM stops a run like Ctrl-C does: summaries, logs and ground truth get written
        with Interrupts():
            return int(args.func(args) or 0)
    except VegError as err:
        print(f"veg: error: {err}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        print("veg: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
