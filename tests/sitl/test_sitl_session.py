"""`veg sim` as a user runs it: bad input, crashes that keep the ground truth, scenarios."""

from __future__ import annotations

import csv
import socket
import subprocess
import sys

import numpy as np
import pytest

from companion.errors import VegError
from sitl.scenario import load_scenario
from sitl.session import SessionConfig, SimError, SimSession
from tests.netutil import free_port

pytestmark = pytest.mark.sitl
VEG = [sys.executable, "-m", "companion.cli.main", "sim"]


def _port() -> int:
    return free_port()


@pytest.mark.parametrize(("args", "needle"), [
    (["--world", "moon"], "valid worlds: maze, field, hall"),
    (["--fault", "motor=9,at=1"], "motor must be 0, 1, 2 or 3"),
    (["--airframe", "jumbo"], "known airframes: veg_quad"),
    (["--speed", "-3"], "positive number or 'max'"),
    (["--speed", "fast"], "positive number or 'max'"),
])
def test_bad_input_is_one_line_exit_2(args, needle, tmp_path):
    r = subprocess.run([*VEG, *args, "--duration", "1", "--fc", f"tcpin:127.0.0.1:{_port()}",
                        "--out", str(tmp_path)], capture_output=True, text=True, check=False)
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.strip().splitlines() if "pybullet build time" not in ln]
    assert len(lines) == 1 and needle in lines[0], r.stderr
    assert "Traceback" not in r.stderr


def test_port_in_use_is_refused(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen(1)
        port = s.getsockname()[1]
        r = subprocess.run([*VEG, "--duration", "1", "--fc", f"tcpin:127.0.0.1:{port}",
                            "--out", str(tmp_path)], capture_output=True, text=True, check=False)
    assert r.returncode == 2 and "already in use" in r.stderr


def test_non_finite_state_stops_the_run_and_keeps_the_ground_truth(tmp_path):
    session = SimSession(SessionConfig(world="maze", seed=1, mocap=True, speed=float("inf"),
                                       fc=f"tcpin:127.0.0.1:{_port()}", out_dir=tmp_path,
                                       duration_s=5.0))
    session.sim.ticks_hook.append(
        lambda sim: setattr(sim.vehicle, "ext_force_w", np.full(3, np.nan)) if sim.t_s > 2.0
        else None)
    with pytest.raises(SimError, match="non-finite"):
        session.run()
    session.close()
    rows = list(csv.DictReader((tmp_path / "groundtruth.csv").open()))
    assert len(rows) >= 19 and float(rows[-1]["t_s"]) >= 1.9


def test_scenario_file(tmp_path):
    sc = load_scenario("missions/scenario_motor_loss.yaml")
    assert sc.world == "maze" and sc.parsed_faults()[0].motor == 2
    bad = tmp_path / "bad.yaml"
    bad.write_text("world: maze\nfaults: [motor=7,at=1]\n")
    with pytest.raises(VegError, match=r"bad\.yaml: faults: .*motor must be"):
        load_scenario(bad)
    bad.write_text("world: maze\nwind_m_s: -1\n")
    with pytest.raises(VegError, match="field wind_m_s"):
        load_scenario(bad)


def test_faults_from_the_cli_reach_the_vehicle_and_the_ground_truth(tmp_path):
    r = subprocess.run([*VEG, "--world", "maze", "--seed", "2", "--speed", "max",
                        "--duration", "3", "--fault", "motor=1,at=1,thrust=0.5",
                        "--fc", f"tcpin:127.0.0.1:{_port()}", "--out", str(tmp_path)],
                       capture_output=True, text=True, check=False, timeout=120)
    assert r.returncode == 0, r.stderr
    rows = list(csv.DictReader((tmp_path / "groundtruth.csv").open()))
    assert rows[5]["faults"] == "" and "rotor 1 at 50% thrust" in rows[-1]["faults"]
    assert '"start rotor 1 at 50% thrust' in r.stdout or "start rotor 1" in r.stdout


def test_in_process_fc_link_and_the_published_sim_clock(tmp_path):
    from companion.link.link import MavLink

    session = SimSession(SessionConfig(world="maze", seed=1, speed=float("inf"),
                                       fc="inproc:fc-test-session", out_dir=tmp_path,
                                       duration_s=2.5))
    companion = MavLink("inproc:fc-test-session")
    session.run()
    got = companion.receive()
    session.close()
    kinds = {m.get_type() for m in got}
    assert {"HEARTBEAT", "HIGHRES_IMU", "SYSTEM_TIME"} <= kinds
    clocks = [m.time_boot_ms for m in got if m.get_type() == "SYSTEM_TIME"]
    assert clocks[0] <= 10 and clocks[1:3] == [1000, 2000]  # simulation time, not wall time
