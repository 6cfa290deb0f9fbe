"""``veg bench router``: what the companion's router costs, beside MAVProxy as the router.

Three paths over UDP loopback, each a separate process as in flight: direct (sender ->
receiver), through ``veg companion`` (sender -> FC link -> router -> GCS link -> receiver),
and through MAVProxy (``--master`` -> ``--out``). Throughput: HIGHRES_IMU frames sent in
bursts, frames per second received; latency: one frame every 5 ms, receive time minus send
time on the same clock, p50/p99.
"""

from __future__ import annotations

import os
import select
import socket
import subprocess
import sys
import time

import numpy as np

from companion.bench.results import print_provenance, print_table, write_result
from companion.link.framing import Codec
from companion.link.link import MavLink


def _port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _imu(mav, i: int):
    return mav.MAVLink_highres_imu_message(i, 0, 0, -9.8, 0, 0, 0, 0, 0, 0, 1013, 0, 0, 25,
                                           0x1FF, 0)


def _wait(link: MavLink, timeout_s: float) -> None:
    """Sleep until the link's socket is readable (busy-polling would steal the router's CPU
    on a 2-core machine and measure the contention, not the router)."""
    fd = link.transport.fileno()
    if fd is not None:
        select.select([fd], [], [], timeout_s)


def _measure(send_to: int, recv_on: MavLink, n_burst: int, n_lat: int) -> dict[str, float]:
    from companion.link import dialect

    mav = dialect.load()
    tx = MavLink(f"udpout:127.0.0.1:{send_to}", Codec(1, 1))
    # warm up: let the router learn the sender (and MAVProxy see its master)
    t_end = time.monotonic() + 3.0
    while time.monotonic() < t_end:
        tx.send(mav.MAVLink_heartbeat_message(2, 12, 0, 0, 4, 3))
        if any(m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 1
               for m in recv_on.receive()):
            break
        time.sleep(0.05)
    recv_on.receive()
    got = 0
    t0 = time.perf_counter()
    for i in range(n_burst):
        tx.send(_imu(mav, i))
        if i % 20 == 19:
            time.sleep(0.001)  # bursts of 20 frames: UDP buffers do not overflow
            got += sum(1 for m in recv_on.receive() if m.get_type() == "HIGHRES_IMU")
    t_end = time.perf_counter() + 1.0
    while got < n_burst and time.perf_counter() < t_end:
        _wait(recv_on, 0.05)
        got += sum(1 for m in recv_on.receive() if m.get_type() == "HIGHRES_IMU")
    elapsed = time.perf_counter() - t0
    lat = []
    for i in range(n_lat):
        t_send = time.perf_counter()
        tx.send(_imu(mav, i))
        deadline = t_send + 0.1
        while time.perf_counter() < deadline:
            _wait(recv_on, 0.01)
            if any(m.get_type() == "HIGHRES_IMU" for m in recv_on.receive()):
                lat.append((time.perf_counter() - t_send) * 1e6)
                break
        time.sleep(0.005)
    tx.close()
    return {"msgs_per_s": got / elapsed, "loss_frac": 1 - got / n_burst,
            "latency_us_p50": float(np.percentile(lat, 50)) if lat else float("nan"),
            "latency_us_p99": float(np.percentile(lat, 99)) if lat else float("nan")}


def _with_process(cmd: list[str], send_port: int, recv_port: int, n_burst: int, n_lat: int):
    import tempfile

    rx = MavLink(f"udpin:127.0.0.1:{recv_port}")
    workdir = tempfile.TemporaryDirectory(prefix="veg-bench-router-")  # MAVProxy's log files
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            env={**os.environ, "MAVLINK20": "1"}, cwd=workdir.name)
    try:
        time.sleep(2.0)
        return _measure(send_port, rx, n_burst, n_lat)
    finally:
        proc.terminate()
        proc.wait(timeout=10)
        rx.close()
        workdir.cleanup()


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    """Measure, print, write ``results/bench/router.json``."""
    n_burst, n_lat = (2000, 100) if quick else (20000, 1000)
    rows = {}
    p = _port()
    rx = MavLink(f"udpin:127.0.0.1:{p}")
    rows["direct"] = _measure(p, rx, n_burst, n_lat)
    rx.close()
    a, b = _port(), _port()
    rows["veg companion"] = _with_process(
        [sys.executable, "-m", "companion.cli.main", "companion", "--fc", f"udpin:127.0.0.1:{a}",
         "--gcs", f"udpout:127.0.0.1:{b}"], a, b, n_burst, n_lat)
    try:
        from companion.bench.mavproxy_env import mavproxy

        exe = mavproxy()
        a, b = _port(), _port()
        rows["MAVProxy"] = _with_process(
            [str(exe), f"--master=udpin:127.0.0.1:{a}", f"--out=udpout:127.0.0.1:{b}",
             "--daemon", "--non-interactive", "--default-modules=link"], a, b, n_burst, n_lat)
    except (OSError, subprocess.SubprocessError) as err:
        print(f"MAVProxy not measured: {err}")
    metrics = {}
    for name, r in rows.items():
        key = name.replace(" ", "_").lower()
        for k, v in r.items():
            metrics[f"{key}_{k}"] = v
    print_table("veg bench router: HIGHRES_IMU over UDP loopback, separate processes",
                ["path", "msgs/s", "loss", "latency p50 [µs]", "latency p99 [µs]"],
                [[k, r["msgs_per_s"], r["loss_frac"], r["latency_us_p50"], r["latency_us_p99"]]
                 for k, r in rows.items()])
    path = write_result("router", metrics, seed)
    print_provenance(seed, path)
    return metrics
