"""The ``veg`` command line as a user runs it (a real subprocess)."""

from __future__ import annotations

import itertools
import json
import re
import socket
import subprocess
import sys

import pytest

VEG = [sys.executable, "-m", "companion.cli.main"]


def veg(*args: str, timeout: float = 120, env=None, cwd=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*VEG, *args], capture_output=True, text=True, timeout=timeout, env=env, check=False,
        cwd=cwd,
    )


def _listed_verbs() -> list[str]:
    out = veg("--help").stdout
    block = out.split("positional arguments:")[1].split("options:")[0]
    return re.findall(r"^    (\w[\w-]*)\s", block, flags=re.M)


def test_version():
    r = veg("--version")
    assert r.returncode == 0 and re.match(r"veg \d+\.\d+", r.stdout)


VERBS = ["bench", "companion", "demo", "dialect", "faces", "fw", "link", "log", "mission", "sim",
         "vision"]


def test_help_lists_exactly_the_working_verbs():
    assert sorted(_listed_verbs()) == VERBS


@pytest.mark.parametrize("verb", VERBS)
def test_every_listed_verb_has_working_help(verb):
    r = veg(verb, "--help")
    assert r.returncode == 0, r.stderr
    assert "usage: veg " + verb in r.stdout


def test_unknown_connection_string_is_one_line_exit_2():
    r = veg("link", "watch", "bogus:thing", "--timeout", "1")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert "'bogus:thing'" in lines[0] and "udpin:HOST:PORT" in lines[0]
    assert "Traceback" not in r.stderr


def test_port_in_use_is_one_line_exit_2():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = veg("link", "watch", f"udpin:127.0.0.1:{port}", "--timeout", "1")
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and f"port {port} is already in use" in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_dialect_ids_reports_no_clash():
    r = veg("dialect", "ids")
    assert r.returncode == 0, r.stderr
    assert "53000 VEG_DETECTION" in r.stdout and "clashes with bundled dialects: none" in r.stdout


def test_bench_link_quick_writes_design_json(tmp_path):
    import os

    env = {**os.environ, "VEG_RESULTS_DIR": str(tmp_path)}
    r = veg("bench", "link", "--quick", "--seed", "7", env=env)
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "bench" / "link.json").read_text())
    assert set(doc) == {"bench", "commit", "machine", "seed", "created", "metrics"}
    assert doc["bench"] == "link" and doc["seed"] == 7
    for kind in ("inproc", "udp", "tcp", "serial_pty"):
        assert doc["metrics"][f"{kind}_msgs_per_s"] > 100
        assert doc["metrics"][f"{kind}_loss_frac"] == 0.0
    assert "msgs/s" in r.stdout and "machine:" in r.stdout


@pytest.mark.slow
def test_bench_planner_quick_compares_costs_and_writes_a_figure(tmp_path):
    import os

    env = {**os.environ, "VEG_RESULTS_DIR": str(tmp_path)}
    r = veg("bench", "planner", "--quick", "--seed", "2", env=env)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "bench" / "planner.json").read_text())["metrics"]
    for grid in ("maze100", "random100", "maze1000", "random1000"):
        assert m[f"{grid}_cost_equal_skimage"] == 1
        assert m[f"{grid}_astar_cost_cells"] >= m[f"{grid}_skimage_mcp_cost_cells"] - 1e-6
    assert m["maze100_cost_equal_reference"] == 1 and m["random100_cost_equal_reference"] == 1
    assert (tmp_path / "bench" / "planner.png").stat().st_size > 10_000


def _bench(tmp_path, name: str, *args: str):
    """Run ``veg bench NAME ARGS`` with results under ``tmp_path``; (process, metrics)."""
    import os

    env = {**os.environ, "VEG_RESULTS_DIR": str(tmp_path)}
    # a hang guard, not a timing check: `bench faults --quick` takes 2-3 min on a 2-core VM
    r = veg("bench", name, *args, env=env, timeout=840)
    assert r.returncode == 0, r.stderr
    return r, json.loads((tmp_path / "bench" / f"{name}.json").read_text())["metrics"]


@pytest.mark.slow
@pytest.mark.sitl
def test_bench_controllers_quick_steps_the_firmware_controllers(tmp_path):
    _, m = _bench(tmp_path, "controllers", "--quick")
    for kind in ("model", "sitl"):
        lqr, pid = m[f"lqr_veg_{kind}_5deg_rise_s"], m[f"pid_paper_{kind}_5deg_rise_s"]
        assert 0.02 < lqr < 0.2 and lqr < m[f"fbl_pd_veg_{kind}_5deg_rise_s"] < pid
        assert abs(m[f"lqr_veg_{kind}_5deg_final_deg"] - 5.0) < 0.3
    assert 0.02 < m["limit_rise_10_90_s"] < m["lqr_veg_sitl_5deg_rise_s"]  # none beats physics
    md = (tmp_path / "bench" / "controllers.md").read_text()
    assert "Paper Table 7 beside ours" in md and "Why the numbers differ" in md
    assert (tmp_path / "bench" / "controllers.png").stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.sitl
def test_bench_maze_flies_seeded_mazes_through_the_planner(tmp_path):
    import os

    env = {**os.environ, "VEG_RESULTS_DIR": str(tmp_path)}
    r = veg("bench", "maze", "--trials", "2", "--seed", "4", env=env)
    assert r.returncode == 0, r.stderr
    m = json.loads((tmp_path / "bench" / "maze.json").read_text())["metrics"]
    assert m["trials"] == 2 and m["stage_ground_truth_in_loop"] == 1
    assert m["successes"] == 2 and m["collisions_mean"] == 0  # generous: the bench has 20/20
    assert m["deviation_mean_m_mean"] < 0.3
    assert len(list((tmp_path / "bench" / "maze").glob("trial_*.png"))) == 2
    assert "paper Table 12" in r.stdout and "STAGE" in r.stdout
    assert m["success_ci95_high"] == 1.0 and m["success_ci95_low"] < 0.5  # 2/2 says little
    assert "2/2 (95 % CI" in r.stdout
    bad = veg("bench", "planner", "--trials", "3", env=env)
    assert bad.returncode == 2 and "--trials applies to `veg bench maze|faults`" in bad.stderr
    bad = veg("bench", "maze", "--no-reloc", env=env)  # mocap: there is no VIO to change
    assert bad.returncode == 2 and "--no-reloc applies to `veg bench maze --nav vio`" in bad.stderr
    bad = veg("bench", "maze", "--objects", env=env)  # mocap: the map has the true objects
    assert bad.returncode == 2 and "--objects applies to `veg bench maze --nav vio`" in bad.stderr


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(900)  # a recorded flight, VIO on it, and a closed-loop flight: ~5 min
def test_bench_vio_quick_scores_vio_against_vision_only_and_closes_the_loop(tmp_path):
    r, m = _bench(tmp_path, "vio", "--quick")
    # generous bounds: the bench's figures are in the README and the issue notes
    assert m["maze_path_gt_m"] > 12.0 and m["maze_vio_resets"] == 0
    assert m["maze_vio_ate_se3_rmse_m"] < 0.5 and m["maze_vio_scale_error_pct"] < 20.0
    assert m["maze_vio_ate_sim3_rmse_m"] <= m["maze_vio_ate_se3_rmse_m"] + 1e-9  # Sim3 fits more
    assert m["maze_vio_ate_sim3_rmse_m"] < m["maze_vo_ate_sim3_rmse_m"]  # what the IMU buys
    assert m["maze_vo_scale_error_pct"] is None  # no metric scale to be wrong about: null
    # a 3 s camera blackout on the recording: VIO carries on (no divergence); there is no
    # place seen again in a maze corridor, so no relocalisation is required here
    for tag in ("reloc", "noreloc"):
        assert m[f"maze_blackout_{tag}_err_after_mean_m"] < 3.0
    assert m["maze_blackout_noreloc_relocalisations"] == 0
    # closed loop on VIO alone: it hovered, flew the square and landed
    assert m["loop_landed"] == 1 and m["loop_vio_resets"] == 0
    assert m["loop_hover_drift_max_m"] < 0.3 and m["loop_square_dev_mean_m"] < 0.3
    # the lens covered 3 s in the hover: the hover's view is recognised when it comes back
    assert m["loop_relocalisations"] >= 1 and m["loop_blackout_vio_err_after_m"] < 0.15
    # and the same flight without relocalisation, for comparison (it may fail: a result)
    assert m["loop_noreloc_completed"] == 0 or m["loop_noreloc_relocalisations"] == 0
    for png in ("vio_maze.png", "vio_closed_loop.png"):
        assert (tmp_path / "bench" / png).stat().st_size > 10_000
    assert "vision-only" in r.stdout and "closed loop" in r.stdout


@pytest.mark.slow
def test_bench_vision_quick_scores_every_detector_present(tmp_path):
    from companion.vision.data import shared_data

    r, m = _bench(tmp_path, "vision", "--quick")
    assert 0.3 < m["held_out_veg_map50"] <= 1.0  # generous: the full run measures it
    assert "paper" in r.stdout and "Tables 9 and 14" in r.stdout
    if (shared_data() / "models" / "yolo-fastest-1.1").is_dir():
        assert m["coco128_yolo_fastest_1.1_xl_person_ap50"] > 0.2  # a real detector, real images
    else:
        assert "absent" in r.stdout
    bad = veg("bench", "planner", "--coco", "/x")
    assert bad.returncode == 2 and "--coco applies to `veg bench vision`" in bad.stderr


@pytest.mark.slow
@pytest.mark.sitl
def test_bench_faults_quick_compares_both_detectors(tmp_path):
    r, m = _bench(tmp_path, "faults", "--quick")
    assert m["trials_per_scenario"] == 2 and m["false_alarm_minutes"] == 1.0
    for scenario in ("hover", "line", "turn", "maze"):  # generous: the full run is < 0.1 s
        assert m[f"{scenario}_model_identified_correct"] == 2
        assert m[f"{scenario}_model_detection_s_max"] < 0.2
    assert m["maze_model_collisions"] == 0
    assert m["model_false_alarms"] == 0
    assert "paper Table 8" in r.stdout and "paper Table 13" in r.stdout
    assert len(list((tmp_path / "bench" / "faults").glob("timeline_*.png"))) == 4
    import csv

    with (tmp_path / "bench" / "faults" / "trials.csv").open() as f:
        trials = list(csv.DictReader(f))
    assert len(trials) == 4 * 2 * 2  # scenarios x detectors x trials: one row each
    assert {t["scenario"] for t in trials} == {"hover", "line", "turn", "maze"}
    assert sum(int(t["recovered"]) for t in trials if t["detector"] == "model") == \
        sum(m[f"{s}_model_recovered"] for s in ("hover", "line", "turn", "maze"))


@pytest.mark.slow
@pytest.mark.sitl
def test_demo_on_mocap_flies_every_step(tmp_path):
    """`veg demo --nav mocap`, the stage before VIO (ground-truth position and landmarks):
    every step holds, on a path within 0.3 m of the plan."""
    r = veg("demo", "--nav", "mocap", "--gcs", "udpout:127.0.0.1:9", cwd=tmp_path,
            timeout=300)
    out = r.stdout
    assert r.returncode == 0, r.stdout + r.stderr
    assert "touched down and disarmed" in out and "Stubbed at this stage" in out
    assert "ok  t=" in out and "no collision" in out  # a step of its own: a hit fails the run
    (summary,) = (tmp_path / "results" / "demo").glob("*/summary.json")
    doc = json.loads(summary.read_text())
    assert doc["ok"] and doc["distance_m"] > 2.0 and doc["planned_deviation_max_m"] < 0.3
    assert doc["collisions"] == 0 and doc["planner"]["replans"] > 0
    assert doc["collision_points"] == []
    assert doc["faults"] == []  # the FDI listened to the whole mission: no false alarm
    vision = doc["vision"]  # Veg's detector ships with the repository
    assert vision["frames"] > 50 and vision["bad_frames"] == 0 and vision["detections"] > 0
    assert vision["objects_found"] >= 1 and vision["position_error_mean_m"] < 0.5
    assert (tmp_path / vision["surveillance_log"]).is_file()
    assert (summary.parent / "flight.png").stat().st_size > 10_000
    _report_loads_in_a_browser(tmp_path / doc["report"], tmp_path)


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(600)  # ~45 s of wall time here; VIO runs at every camera frame
def test_demo_flies_on_vio_by_default_and_a_ground_station_hears_it(tmp_path):
    """`veg demo` (VIO, no ground truth in the loop): whether a mission succeeds on VIO is a
    benchmark's question (README: at 9323388 seeds 0-4 fly every step and seed 5 strikes a
    wall; at f92406f seed 0 grazed a person the map did not hold); here the run must
    complete, say its stage, be heard on the GCS port, and report VIO's error against the
    truth in the summary and in a report that loads in a browser."""
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as gcs:
        gcs.bind(("127.0.0.1", 0))
        gcs.settimeout(30)
        port = gcs.getsockname()[1]
        proc = subprocess.Popen([*VEG, "demo", "--gcs", f"udpout:127.0.0.1:{port}"],
                                stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                cwd=tmp_path)
        data, vehicle = gcs.recvfrom(4096)  # a ground station on the GCS port hears it
        ack = _command_through_the_router(gcs, vehicle)
        out, err = proc.communicate(timeout=580)
    r = subprocess.CompletedProcess(proc.args, proc.returncode, out, err)
    assert data[0] == 0xFD
    # ... and commands it: the companion's router took the GCS's command to the FC
    assert ack is not None and (ack.get_srcSystem(), ack.get_srcComponent()) == (1, 1)
    assert r.returncode in (0, 1), r.stdout + r.stderr  # 1: the mission failed, said so
    assert "Traceback" not in r.stderr, r.stderr
    assert "No ground truth in the loop" in r.stdout and "Stubbed" not in r.stdout
    (summary,) = (tmp_path / "results" / "demo").glob("*/summary.json")
    doc = json.loads(summary.read_text())
    assert doc["navigation"] == "vio" and doc["ok"] == (r.returncode == 0)
    assert not (doc["ok"] and doc["collisions"])  # a flight that struck something is no OK
    assert doc["vio"]["estimates_sent"] > 100 and doc["distance_m"] > 2.0  # it flew on VIO
    assert len(doc["collision_points"]) == doc["collisions"]  # where, and what was hit
    assert all(kind in ("wall", "person", "car", "backpack", "cell phone")
               for _, _, kind in doc["collision_points"])
    assert doc["vio"]["relocalisations"] >= 0 and "relocalisations" in r.stdout
    assert isinstance(doc["ate_m"], float) and doc["ate_m"] > 0.0
    html = (tmp_path / doc["report"]).read_text()
    assert "VIO error against the ground truth" in html and "Raw logs" in html
    _report_loads_in_a_browser(tmp_path / doc["report"], tmp_path)
    _tlog_holds_the_flight(tmp_path / doc["tlog"], doc)


def _command_through_the_router(gcs, vehicle):
    """Send the vehicle a MAV_CMD_REQUEST_MESSAGE from a GCS (255, 190) on the demo's GCS
    port; return the COMMAND_ACK that comes back for it (None if none in 2000 frames)."""
    from companion.link import dialect
    from companion.link.framing import Codec, FrameScanner

    codec = Codec(255, 190)
    mav = dialect.load()
    cmd = mav.MAV_CMD_REQUEST_MESSAGE
    gcs.sendto(codec.pack(mav.MAVLink_command_long_message(1, 1, cmd, 0, 0, 0, 0, 0, 0, 0,
                                                           0)), vehicle)
    scanner = FrameScanner(Codec())
    for _ in range(2000):
        for msg in scanner.feed(gcs.recvfrom(4096)[0]):
            if msg.get_type() == "COMMAND_ACK" and msg.command == cmd:
                return msg
    return None


def _tlog_holds_the_flight(path, doc):
    """The raw log: pymavlink reads the FC's telemetry, VIO's estimates and the executor's
    setpoints from it, on the flight's own timeline."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    seen, stamps = set(), []
    while (msg := log.recv_match()) is not None:
        seen.add((msg.get_type(), msg.get_srcSystem(), msg.get_srcComponent()))
        stamps.append(msg._timestamp)
    assert {("HEARTBEAT", 1, 1), ("VISION_POSITION_ESTIMATE", 1, 197),
            ("SET_POSITION_TARGET_LOCAL_NED", 1, 191)} <= seen
    assert all(b >= a for a, b in itertools.pairwise(stamps))
    assert abs((stamps[-1] - stamps[0]) - doc["sim_time_s"]) < 1.0
    assert sum(doc["tlog_frames"].values()) == len(stamps)


def _report_loads_in_a_browser(report, tmp_path):
    """Debian's chromium, headless: the page loads with no console error and shows the
    plots (the screenshot is far from blank where they are)."""
    import shutil

    import cv2

    browser = shutil.which("chromium")
    if browser is None:
        pytest.skip("chromium absent (./run installs Debian's chromium)")
    shot = tmp_path / "report.png"
    common = [browser, "--headless=new", "--no-sandbox", "--disable-gpu",
              "--enable-logging=stderr", "--v=0"]
    r = subprocess.run([*common, "--window-size=1000,2600", f"--screenshot={shot}",
                        report.as_uri()], capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    console = [ln for ln in r.stderr.splitlines() if "CONSOLE" in ln or "Uncaught" in ln]
    assert console == [], console
    dom = subprocess.run([*common, "--dump-dom", report.as_uri()], capture_output=True,
                         text=True, timeout=120).stdout
    assert dom.count("<img") >= 3 and "Detections" in dom and "Faults (FDI)" in dom
    img = cv2.imread(str(shot), cv2.IMREAD_GRAYSCALE)
    plots = img[500:1700]  # the trajectory and time plots
    assert img.shape == (2600, 1000) and float(plots.std()) > 20.0


@pytest.mark.slow
@pytest.mark.sitl
def test_demo_with_a_rotor_fault_runs_the_emergency_path(tmp_path):
    r = veg("demo", "--nav", "mocap", "--fault", "motor=3,at=26", "--gcs",
            "udpout:127.0.0.1:9", cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert "fault detected and identified" in r.stdout
    assert "no fault report beyond the injected" in r.stdout and "no collision" in r.stdout
    (summary,) = (tmp_path / "results" / "demo").glob("*/summary.json")
    doc = json.loads(summary.read_text())
    (fault,) = doc["faults"]  # exactly the injected one: no second, false, report
    assert fault["rotor_reported"] == 3 and fault["detection_s"] <= 0.1
    assert fault["thrust_loss_est"] > 0.8  # a total loss, refined after the alarm
    # the goal zone when a route there runs through space the map has seen free at the
    # fault, else where the vehicle is ("no zone reachable"): which, depends on how much of
    # the last corridor the camera has seen by 26 s (runs that differ by 0.3 mm at 22 s
    # turned different ways at 23 s); the routing itself: tests/sitl/test_fdi_sitl.py
    assert doc["landing_zone"] in ("goal", "here") and doc["landing_offset_m"] <= 0.3
    assert doc["collisions"] == 0


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(600)  # on VIO
def test_demo_ctrl_c_lands_and_still_writes_the_report(tmp_path):
    import os
    import signal

    proc = subprocess.Popen([*VEG, "demo", "--speed", "2", "--gcs", "udpout:127.0.0.1:9"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            cwd=tmp_path, env={**os.environ, "PYTHONUNBUFFERED": "1"})
    for line in proc.stdout:  # in flight, on the first corridor
        if "mission item 1 reached" in line:
            break
    proc.send_signal(signal.SIGINT)
    out, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, out + err
    assert "interrupted" in out and "Traceback" not in err
    (summary,) = (tmp_path / "results" / "demo").glob("*/summary.json")
    doc = json.loads(summary.read_text())
    assert doc["interrupted"] and not doc["ok"]
    assert doc["steps"][-1][:2] == ["interrupted; landed and disarmed", True]
    assert (summary.parent / "report.html").stat().st_size > 10_000


@pytest.mark.slow
@pytest.mark.sitl
@pytest.mark.timeout(900)  # two VIO demos, ~45 s each here
def test_demo_is_deterministic_for_a_seed(tmp_path):
    docs = []
    for k in range(2):
        run = tmp_path / str(k)
        run.mkdir()
        r = veg("demo", "--seed", "0", "--gcs", "udpout:127.0.0.1:9", cwd=run, timeout=580)
        assert r.returncode in (0, 1), r.stdout + r.stderr
        (summary,) = (run / "results" / "demo").glob("*/summary.json")
        docs.append(json.loads(summary.read_text()))
    a, b = docs
    assert a["navigation"] == "vio" and a["ok"] == b["ok"] and a["ate_m"] == b["ate_m"]
    assert abs(a["distance_m"] - b["distance_m"]) < 0.05
    assert a["vision"]["detections_by_class"] == b["vision"]["detections_by_class"]
    assert a["mission_items_reached"] == b["mission_items_reached"]


@pytest.mark.parametrize("world", ["hall", "field"])
def test_demo_flies_the_survey_of_the_other_worlds(tmp_path, world):
    r = subprocess.run([*VEG, "demo", "--world", world, "--seed", "1", "--speed", "max",
                        "--nav", "mocap", "--gcs", "udpout:127.0.0.1:9"],
                       capture_output=True, text=True,
                       cwd=tmp_path, timeout=300)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{world}-survey mission" in r.stdout and "touched down and disarmed" in r.stdout
    (summary,) = (tmp_path / "results" / "demo").glob("*/summary.json")
    doc = json.loads(summary.read_text())
    assert doc["ok"] and doc["world"] == f"{world} seed 1" and doc["collisions"] == 0
    assert doc["distance_m"] > 40.0  # the whole survey, not a hop (hall 49 m, field 110 m)
    assert doc["vision"]["objects_found"] >= 3


@pytest.mark.parametrize(("args", "says"), [
    (["--fault", "motor=7,at=1"], "motor must be 0, 1, 2 or 3"),
    (["--world", "moon"], "unknown world 'moon'; valid worlds: maze, field, hall"),
    (["--speed", "-1"], "give a positive number or 'max'"),
    (["--nav", "gps"], "invalid choice: 'gps' (choose from 'mocap', 'vio')"),
])
def test_demo_bad_input_is_one_clear_line_exit_2(args, says):
    r = veg("demo", *args)
    assert r.returncode == 2 and says in r.stderr, r.stderr
    assert "Traceback" not in r.stderr


def test_demo_on_a_gcs_port_in_use_names_the_fix_exit_2():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        r = veg("demo", "--gcs", f"udpin:127.0.0.1:{port}")
    assert r.returncode == 2 and f"port {port} is already in use" in r.stderr, r.stderr
    assert "choose another port" in r.stderr and "Traceback" not in r.stderr


def test_mission_validate_export_import(tmp_path):
    from companion.mission.convert import mission_items
    from companion.mission.schema import load_mission

    m = load_mission("missions/maze_survey.yaml")
    r = veg("mission", "validate", "missions/maze_survey.yaml")
    assert r.returncode == 0 and f"valid: {len(m.waypoints)} waypoints" in r.stdout, r.stderr
    plan = tmp_path / "m.plan"
    r = veg("mission", "export-plan", "missions/maze_survey.yaml", "-o", str(plan))
    assert r.returncode == 0, r.stderr
    doc = json.loads(plan.read_text())
    assert doc["fileType"] == "Plan" and len(doc["mission"]["items"]) == len(mission_items(m))
    back = tmp_path / "back.yaml"
    r = veg("mission", "import-plan", str(plan), "-o", str(back))
    assert r.returncode == 0, r.stderr
    assert veg("mission", "validate", str(back)).returncode == 0
    r = veg("mission", "validate", str(tmp_path / "missing.yaml"))
    assert r.returncode == 2 and "does not exist" in r.stderr
