"""Real MAVLink peers against `veg sim` over TCP, as ArduPilot SITL is used: a pymavlink
script and MAVProxy connect, read parameters, arm and disarm."""

from __future__ import annotations

import os
import re
import socket
import subprocess
import sys
import time

import pytest

from tests.netutil import REPO, free_port

pytestmark = [pytest.mark.sitl, pytest.mark.slow]





@pytest.fixture
def sim_tcp(tmp_path):
    port = free_port()
    proc = subprocess.Popen(
        [sys.executable, "-m", "companion.cli.main", "sim", "--world", "field", "--seed", "1",
         "--mocap", "--speed", "1", "--duration", "90", "--fc", f"tcpin:127.0.0.1:{port}",
         "--out", str(tmp_path / "run")],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, cwd=REPO,
    )
    deadline = time.monotonic() + 30
    while time.monotonic() < deadline:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                break
        time.sleep(0.2)
    yield port, tmp_path / "run"
    proc.terminate()
    proc.wait(timeout=20)


def test_pymavlink_reads_params_arms_and_disarms(sim_tcp):
    os.environ["MAVLINK20"] = "1"
    from pymavlink import mavutil

    port, run_dir = sim_tcp
    m = mavutil.mavlink_connection(f"tcp:127.0.0.1:{port}", source_system=255)
    hb = m.wait_heartbeat(timeout=20)
    assert hb is not None and hb.autopilot == mavutil.mavlink.MAV_AUTOPILOT_PX4
    m.mav.param_request_list_send(m.target_system, m.target_component)
    names = set()
    deadline = time.monotonic() + 15
    count = None
    while time.monotonic() < deadline and (count is None or len(names) < count):
        msg = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
        if msg:
            names.add(msg.param_id)
            count = msg.param_count
    assert count and len(names) == count and "ATT_CTRL" in names
    m.mav.param_set_send(m.target_system, m.target_component, b"LAND_SPEED", 0.6,
                         mavutil.mavlink.MAV_PARAM_TYPE_REAL32)
    echo = m.recv_match(type="PARAM_VALUE", blocking=True, timeout=5,
                        condition="PARAM_VALUE.param_id=='LAND_SPEED'")
    assert echo is not None and abs(echo.param_value - 0.6) < 1e-6
    time.sleep(2.0)  # attitude settled and mocap position fresh

    def command(cmd, *params):
        p = list(params) + [0] * (7 - len(params))
        m.mav.command_long_send(m.target_system, m.target_component, cmd, 0, *p)
        ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=5,
                           condition=f"COMMAND_ACK.command=={cmd}")
        return None if ack is None else ack.result

    assert command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 1) == 0
    hb = m.recv_match(type="HEARTBEAT", blocking=True, timeout=3)
    assert hb.base_mode & mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED
    assert command(mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0) == 0
    m.close()
    assert (run_dir / "groundtruth.csv").is_file()


from companion.bench.mavproxy_env import VENV as MAVPROXY_VENV  # noqa: E402
from companion.bench.mavproxy_env import mavproxy as _mavproxy  # noqa: E402


def _mavproxy_session(master: str, state_dir, script) -> str:
    """Run MAVProxy on ``master``, typing each ``(wait_s, command)`` of ``script`` on its
    console after waiting ``wait_s`` (a --cmd would run at once, before the link is up and
    the estimator has settled); returns the console output after a last 5 s."""
    env = {**os.environ, "MAVLINK20": "1"}
    p = subprocess.Popen(
        [str(_mavproxy()), f"--master={master}", f"--state-basedir={state_dir}"],
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
        env=env, cwd=state_dir)  # MAVProxy writes mav.tlog.raw into its working directory
    for wait_s, command in script:
        time.sleep(wait_s)
        p.stdin.write(command + "\n")
        p.stdin.flush()
    time.sleep(5)
    p.terminate()
    out, _ = p.communicate(timeout=20)
    return out


def test_mavproxy_connects_fetches_params_arms(sim_tcp):
    port, _ = sim_tcp
    out = _mavproxy_session(f"tcp:127.0.0.1:{port}", MAVPROXY_VENV,
                            [(6, "param fetch"), (6, "arm throttle")])
    assert "Received" in out and "parameters" in out, out[-3000:]
    assert "ARMED" in out, out[-3000:]


def test_mavproxy_loads_a_mission_arms_and_sets_the_mission_mode(tmp_path):
    """MAVProxy against veg companion (in front of veg sim): `wp load` (the companion's
    mission server answers for the autopilot; the file's home line is not flown), `arm
    throttle`, then the mission mode. MAVProxy 1.8.75's `mode MISSION` cannot set a PX4 mode
    (it puts PX4's (base, main, sub) tuple into param1), so the mode is set as MAVProxy users
    do for PX4: `long DO_SET_MODE 29 4 4` (custom | auto | guided | stabilize, AUTO, MISSION)."""
    from companion.mission.convert import to_waypoints_text
    from companion.mission.schema import load_mission

    m = load_mission(REPO / "missions" / "maze_survey.yaml")
    wp = tmp_path / "maze.waypoints"
    wp.write_text(to_waypoints_text(m))
    fc_port = free_port()
    gcs_port = free_port(socket.SOCK_DGRAM)
    sim = subprocess.Popen([sys.executable, "-m", "companion.cli.main", "sim", "--world", "maze",
                            "--mocap", "--duration", "120", "--fc", f"tcpin:127.0.0.1:{fc_port}",
                            "--out", str(tmp_path / "s")], cwd=REPO,
                           stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(3)
    comp = subprocess.Popen([sys.executable, "-m", "companion.cli.main", "companion", "--fc",
                             f"tcp:127.0.0.1:{fc_port}", "--gcs", f"udpin:127.0.0.1:{gcs_port}",
                             "--duration", "100"], cwd=REPO,
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        out = _mavproxy_session(f"udpout:127.0.0.1:{gcs_port}", tmp_path,
                                [(8, f"wp load {wp}"), (5, "arm throttle"),
                                 (2, "long DO_SET_MODE 29 4 4"), (12, "status LOCAL_POSITION_NED")])
    finally:
        comp.terminate()
        sim.terminate()
        comp.wait(timeout=20)
        sim.wait(timeout=20)
    n = len(wp.read_text().splitlines()) - 1
    assert f"Loaded {n} waypoints" in out, out[-3000:]
    assert f"Sent all {n} waypoints" in out and "TYPE_MISSION: ACCEPTED" in out, out[-3000:]
    assert "ARMED" in out and "Mode MISSION" in out, out[-3000:]
    assert "DO_SET_MODE: ACCEPTED" in out, out[-3000:]
    # 12 s into the mission: taken off to the mission altitude, not to the home line's 488 m
    z = [float(v) for v in re.findall(r"LOCAL_POSITION_NED \{.*? z : ([-0-9.e]+)", out)]
    takeoff_alt = m.takeoff_alt_m
    assert z and -takeoff_alt - 0.5 < z[-1] < -0.5, out[-3000:]
