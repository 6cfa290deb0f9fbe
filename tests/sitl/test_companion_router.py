"""`veg sim` + `veg companion` over real sockets: a ground station on UDP sees the FC and
the companion's components as one system, and reads the FC's parameters through the router."""

from __future__ import annotations

import os
import socket
import subprocess
import time

import pytest

from tests.netutil import REPO, VEG, free_port

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


def _start_sim(tmp_path, fc_port: int, duration_s: int = 40, mocap: bool = True):
    """`veg sim` in the maze with the FC's UART on TCP ``fc_port``, given 3 s to come up."""
    sim = subprocess.Popen([*VEG, "sim", "--world", "maze", *(["--mocap"] if mocap else []),
                            "--duration", str(duration_s), "--fc", f"tcpin:127.0.0.1:{fc_port}",
                            "--out", str(tmp_path / "s")],
                           cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(3)
    return sim




def test_gcs_sees_one_vehicle_through_the_companion(tmp_path):
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    fc_port, gcs_port = free_port(), free_port(socket.SOCK_DGRAM)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
    sim = _start_sim(tmp_path, fc_port)
    comp = subprocess.Popen([*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}",
                             "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--duration", "25",
                             "--tlog-dir", str(tmp_path / "tlogs")],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        seen = set()
        deadline = time.monotonic() + 15
        while time.monotonic() < deadline and len(seen) < 4:
            m = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=1)
            if m:
                seen.add((m.get_srcSystem(), m.get_srcComponent()))
        assert {(1, 1), (1, 191), (1, 197), (1, 100)} <= seen
        home = gcs.recv_match(type="HOME_POSITION", blocking=True, timeout=5)
        assert home is not None and home.get_srcComponent() == 191  # GPS-free: a map anchor
        pv = None
        for _ in range(3):  # a GCS asks again when an answer is lost on the UDP link
            gcs.mav.param_request_read_send(1, 1, b"ATT_CTRL", -1)
            pv = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
            if pv is not None:
                break
        assert pv is not None and pv.param_id == "ATT_CTRL" and pv.get_srcComponent() == 1
    finally:
        comp.terminate()
        out, err = comp.communicate(timeout=20)
        sim.terminate()
        sim.wait(timeout=20)
    assert '"final"' in out, err
    assert (tmp_path / "tlogs" / "fc.tlog").stat().st_size > 1000


def test_mission_upload_through_the_companion_is_served_in_the_autopilots_name(tmp_path):
    """`veg mission upload` to the companion's API port: the companion answers for (1, 1)
    while the FC link (TCP to `veg sim`) still carries everything else."""
    fc_port, api_port = free_port(), free_port(socket.SOCK_DGRAM)
    sim = _start_sim(tmp_path, fc_port, mocap=False)
    comp = subprocess.Popen([*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}",
                             "--api", f"udpin:127.0.0.1:{api_port}", "--duration", "25"],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        time.sleep(2)
        r = subprocess.run([*VEG, "mission", "upload", "missions/maze_survey.yaml", "--to",
                            f"udpout:127.0.0.1:{api_port}"], cwd=REPO, capture_output=True,
                           text=True, timeout=30, check=False)
        assert r.returncode == 0, r.stdout + r.stderr
        from companion.mission.convert import mission_items
        from companion.mission.schema import load_mission

        m = load_mission(REPO / "missions" / "maze_survey.yaml")
        assert (f"uploaded {len(mission_items(m))} mission items and "
                f"{len(m.landing_zones)} rally points") in r.stdout
        bad = tmp_path / "bad.yaml"
        bad.write_text("name: x\nwaypoints:\n  - {n: 1, e: 1, d: 3}\n")
        r = subprocess.run([*VEG, "mission", "upload", str(bad), "--to",
                            f"udpout:127.0.0.1:{api_port}"], cwd=REPO, capture_output=True,
                           text=True, timeout=30, check=False)
        assert r.returncode == 2 and "bad.yaml:3: field waypoints.0.d" in r.stderr
    finally:
        comp.terminate()
        comp.communicate(timeout=20)
        sim.terminate()
        sim.wait(timeout=20)


def test_pymavlink_lists_and_sets_params_of_the_fc_and_the_companion(tmp_path):
    import os

    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    fc_port, gcs_port = free_port(), free_port(socket.SOCK_DGRAM)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
    sim = _start_sim(tmp_path, fc_port, mocap=False)
    params_file = tmp_path / "companion_params.yaml"
    comp = subprocess.Popen([*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}",
                             "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--duration", "25",
                             "--params", str(params_file)],
                            cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def listing(compid):
        """PARAM_REQUEST_LIST, then, as a GCS does (MAVLink parameter protocol), the
        indexes lost on the way asked for one by one."""
        names, seen, count = {}, set(), None

        def collect(seconds):
            nonlocal count
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline and (count is None or len(seen) < count):
                m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
                if m and m.get_srcComponent() == compid:
                    names[m.param_id] = m.param_value
                    seen.add(m.param_index)
                    count = m.param_count

        gcs.mav.param_request_list_send(1, compid)
        collect(8)
        for _ in range(3):
            if count is None or len(seen) == count:
                break
            for i in sorted(set(range(count)) - seen):
                gcs.mav.param_request_read_send(1, compid, b"", i)
            collect(3)
        return names

    def set_param(compid, name, value):
        gcs.mav.param_set_send(1, compid, name.encode(), value,
                               mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
        deadline = time.monotonic() + 5
        while time.monotonic() < deadline:
            m = gcs.recv_match(type="PARAM_VALUE", blocking=True, timeout=0.5)
            if m and m.get_srcComponent() == compid and m.param_id == name:
                return m.param_value
        return None

    try:
        gcs.wait_heartbeat(timeout=15)
        fc = listing(1)
        companion = listing(191)
        assert "ATT_CTRL" in fc and "EXEC_SPEED" not in fc
        assert set(companion) == {"EXEC_SPEED", "EXEC_REACHED_M", "EXEC_TARGET_HZ",
                                  "EXEC_ALT_MAX_M"}
        assert set_param(191, "EXEC_REACHED_M", 0.3) == pytest.approx(0.3)
        assert set_param(191, "EXEC_REACHED_M", 50.0) == pytest.approx(0.3)  # out of range
        assert set_param(1, "LAND_SPEED", 0.6) == pytest.approx(0.6)
    finally:
        comp.terminate()
        comp.wait(timeout=20)
        sim.terminate()
        sim.wait(timeout=20)
    assert "EXEC_REACHED_M: 0.3" in params_file.read_text()


def test_signed_gcs_link_with_a_pymavlink_ground_station(tmp_path):
    """`veg companion --signing-key`: a pymavlink GCS set up as MAVProxy's `signing setup`
    gets signed telemetry and answers to its signed commands; its unsigned commands are
    refused and counted."""
    os.environ["MAVLINK20"] = "1"
    import hashlib
    import json

    from pymavlink import mavutil

    key_file = tmp_path / "gcs.key"
    key_file.write_text("veg signing passphrase\n")
    key = hashlib.sha256(b"veg signing passphrase").digest()
    fc_port, gcs_port = free_port(), free_port(socket.SOCK_DGRAM)
    gcs = mavutil.mavlink_connection(f"udpin:127.0.0.1:{gcs_port}", source_system=255)
    gcs.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=None)
    sim = _start_sim(tmp_path, fc_port)
    comp = subprocess.Popen([*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}",
                             "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--duration", "25",
                             "--signing-key", str(key_file)],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)

    def request_version(tries: int = 1) -> object:
        for _ in range(tries):  # senders retry (DESIGN.md section 4)
            gcs.mav.command_long_send(1, 1, mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE, 0,
                                      mavutil.mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION,
                                      0, 0, 0, 0, 0, 0)
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=3)
            if ack is not None:
                return ack
        return None

    try:
        hb = gcs.recv_match(type="HEARTBEAT", blocking=True, timeout=15,
                            condition="HEARTBEAT.get_srcComponent()==1")
        assert hb is not None and gcs.mav.signing.goodsig_count > 0  # the FC's, signed
        # the first command after the FC's first heartbeat went unanswered in 2 of ~20 runs
        # (the companion had forwarded it; the retries were answered): a GCS retries
        ack = request_version(tries=3)
        assert ack is not None and ack.result == 0
        gcs.mav.signing.sign_outgoing = False
        assert request_version() is None  # unsigned: refused by the companion
        assert request_version() is None
    finally:
        comp.terminate()
        out, err = comp.communicate(timeout=20)
        sim.terminate()
        sim.wait(timeout=20)
    final = json.loads(next(line for line in out.splitlines() if '"final"' in line))["final"]
    assert final["gcs"]["unsigned_refused"] >= 2 and final["gcs"]["signed"] is True, err
    assert final["fc"]["bad_signature"] == 0


def test_companion_restart_resyncs_with_a_flying_fc_without_a_motor_jump(tmp_path):
    """Kill the companion (SIGKILL) while the vehicle hovers, start it again: the FC holds
    through the gap (its link-loss failsafe), the new companion picks the running FC up
    (heartbeats, telemetry, commands) and nothing it sends makes the motors jump."""
    import itertools
    import signal

    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    fc_port, api_port = free_port(), free_port(socket.SOCK_DGRAM)
    sim = _start_sim(tmp_path, fc_port, duration_s=90)
    cmd = [*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}", "--api",
           f"udpin:127.0.0.1:{api_port}", "--duration", "60"]
    first = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    second = None
    gcs = mavutil.mavlink_connection(f"udpout:127.0.0.1:{api_port}", source_system=255)

    def command(c, *p):
        p = list(p) + [0.0] * (7 - len(p))
        for _ in range(3):  # senders retry (DESIGN.md §4)
            gcs.mav.command_long_send(1, 1, c, 0, *p)
            ack = gcs.recv_match(type="COMMAND_ACK", blocking=True, timeout=1.0,
                                 condition=f"COMMAND_ACK.command=={c}")
            if ack is not None:
                return ack.result
        return None

    def watch(seconds):
        """SERVO_OUTPUT_RAW, LOCAL_POSITION_NED z and FC heartbeats for ``seconds``."""
        pwm, z, hb = [], [], []
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            gcs.mav.heartbeat_send(6, 8, 0, 0, 0)  # a GCS heartbeat teaches the route back
            for _ in range(200):
                m = gcs.recv_match(blocking=True, timeout=0.05)
                if m is None:
                    break
                if m.get_type() == "SERVO_OUTPUT_RAW":
                    pwm.append((m.servo1_raw, m.servo2_raw, m.servo3_raw, m.servo4_raw))
                elif m.get_type() == "LOCAL_POSITION_NED":
                    z.append(m.z)
                elif m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1:
                    hb.append(m)
        return pwm, z, hb

    try:
        watch(3)
        assert command(400, 1) == 0  # arm
        assert command(22, 0, 0, 0, 0, 0, 0, 1.0) == 0  # take off to 1 m, then hold
        _, z, _ = watch(8)
        assert z and z[-1] < -0.8
        first.send_signal(signal.SIGKILL)
        first.wait(timeout=10)
        time.sleep(1.5)  # beyond FS_HB_TIMEOUT: the FC is in its link-loss hold now
        second = subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.DEVNULL,
                                  stderr=subprocess.DEVNULL)
        pwm, z, hb = watch(8)
        assert len(pwm) > 50 and hb, "no telemetry through the restarted companion"
        assert all(h.base_mode & 128 for h in hb[-3:])  # still armed, still flying
        assert min(z) < -0.7 and max(z) < -0.5, z  # never sank towards the floor
        steps = [max(abs(a - b) for a, b in zip(p, q, strict=True))
                 for p, q in itertools.pairwise(pwm)]
        assert max(steps) < 150, max(steps)  # us between 20 ms samples: no motor jump
        assert command(21) == 0  # the new companion carries commands again: land
    finally:
        for p in (first, second):
            if p is not None and p.poll() is None:
                p.terminate()
                p.wait(timeout=20)
        sim.terminate()
        sim.wait(timeout=20)


def test_companion_camera_reports_detections_to_the_gcs(tmp_path):
    """`veg companion --camera` on a video file: the FC's pose on each frame, the vision
    worker in its own process, VEG_DETECTION to the ground station, rows in the log."""
    os.environ["MAVLINK20"] = "1"
    import json

    from companion.link.framing import FrameScanner
    from companion.vio.calibration import sitl_calibration
    from companion.vision.survlog import read_rows
    from sitl.camera import CameraModel
    from tests.unit.test_vision_component import OURS, _frames, _video

    if not OURS.is_file():
        pytest.skip(f"Veg's detector not trained: {OURS}")
    video, ts = _video(tmp_path, _frames(4) * 5, dt_s=0.25)  # 5 s of film
    calib = tmp_path / "cam.yaml"
    sitl_calibration(CameraModel(width=320, height=240)).save(calib)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)  # Veg's dialect: our own parser
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(1.0)
    fc_port, gcs_port = free_port(), gcs.getsockname()[1]
    sim = _start_sim(tmp_path, fc_port)
    comp = subprocess.Popen([*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}",
                             "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--duration", "20",
                             "--camera", str(video), "--timestamps", str(ts),
                             "--camera-calib", str(calib), "--survlog",
                             str(tmp_path / "surv.sqlite")],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        det = None
        scanner = FrameScanner()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and det is None:
            try:
                data, _ = gcs.recvfrom(65536)
            except TimeoutError:
                continue
            det = next((m for m in scanner.feed(data) if m.get_type() == "VEG_DETECTION"), None)
        assert det is not None and (det.get_srcSystem(), det.get_srcComponent()) == (1, 100)
        time.sleep(2.0)  # a few more frames (4 per second) before stopping
    finally:
        gcs.close()
        comp.terminate()
        out, err = comp.communicate(timeout=20)
        sim.terminate()
        sim.wait(timeout=20)
    assert '"final"' in out, err
    final = json.loads(out.strip().splitlines()[-1])
    assert final["vision"]["submitted"] >= 3 and final["vision"]["done"] >= 3, final
    assert len(read_rows(tmp_path / "surv.sqlite")) >= 1


def test_companion_vio_is_the_fcs_position_source_without_mocap(tmp_path):
    """`veg companion --camera FILE --vio` beside a SITL FC without mocap: the VIO worker's
    estimates, stamped through TIMESYNC, make the FC's vision position healthy (SYS_STATUS
    to the GCS), and VIO says its tracking state from component 197."""
    os.environ["MAVLINK20"] = "1"
    import json

    from companion.link.framing import FrameScanner
    from companion.vio.calibration import sitl_calibration
    from sitl.camera import CameraModel
    from tests.unit.test_vision_component import _frames, _video

    still = _frames(1)[0]  # the vehicle on the ground: the same view every frame
    video, ts = _video(tmp_path, [still] * 150, dt_s=0.1)  # 15 s of film at 10 Hz
    calib = tmp_path / "cam.yaml"
    h, w = still.shape[:2]
    sitl_calibration(CameraModel(width=w, height=h)).save(calib)
    gcs = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    gcs.bind(("127.0.0.1", 0))
    gcs.settimeout(1.0)
    fc_port, gcs_port = free_port(), gcs.getsockname()[1]
    sim = _start_sim(tmp_path, fc_port, mocap=False)
    comp = subprocess.Popen([*VEG, "companion", "--fc", f"tcp:127.0.0.1:{fc_port}",
                             "--gcs", f"udpout:127.0.0.1:{gcs_port}", "--duration", "20",
                             "--camera", str(video), "--timestamps", str(ts), "--vio",
                             "--camera-calib", str(calib), "--survlog",
                             str(tmp_path / "surv.sqlite")],
                            cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    from companion.link import dialect

    vision_bit = dialect.load().MAV_SYS_STATUS_SENSOR_VISION_POSITION
    healthy_before = healthy_after = None
    texts = []
    try:
        scanner = FrameScanner()
        deadline = time.monotonic() + 30
        healthy_at_s = None
        # Listen on for 3 s once healthy: the first estimate or two can make the FC's vision
        # healthy, and stopping the companion at once raced its count of estimates sent.
        while time.monotonic() < deadline and (
                healthy_at_s is None or time.monotonic() - healthy_at_s < 3.0):
            try:
                data, _ = gcs.recvfrom(65536)
            except TimeoutError:
                continue
            for m in scanner.feed(data):
                if m.get_type() == "SYS_STATUS" and (m.get_srcSystem(),
                                                     m.get_srcComponent()) == (1, 1):
                    ok = bool(m.onboard_control_sensors_health & vision_bit)
                    if healthy_before is None:
                        healthy_before = ok
                    elif ok and not healthy_after:
                        healthy_after, healthy_at_s = True, time.monotonic()
                elif m.get_type() == "STATUSTEXT" and m.get_srcComponent() == 197:
                    texts.append(m.text)
    finally:
        gcs.close()
        comp.terminate()
        out, _ = comp.communicate(timeout=20)
        sim.terminate()
        sim.wait(timeout=20)
    assert healthy_before is False, "the FC had a position before VIO sent one (mocap on?)"
    assert healthy_after, f"the FC never took VIO's estimates: {texts} {out[-800:]}"
    assert any(t.startswith("VIO: tracking") for t in texts), texts
    final = json.loads(out.strip().splitlines()[-1])
    assert final["vio"]["sent"] >= 3 and final["vio"]["withheld"] == 0, final["vio"]
