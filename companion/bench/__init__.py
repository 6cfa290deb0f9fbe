"""Benchmarks (``veg bench NAME``): each prints a table and writes results/bench/NAME.json."""

from __future__ import annotations

from collections.abc import Callable
from importlib import import_module

#: Benchmark name -> (module, one-line description). Only benchmarks that exist are listed.
BENCHES: dict[str, tuple[str, str]] = {
    "firmware": (
        "companion.bench.firmware_bench",
        "AVR flash, static RAM and CPU cycles per control step (simavr)",
    ),
    "router": (
        "companion.bench.router_bench",
        "router msgs/s and added latency: direct vs veg companion vs MAVProxy (UDP)",
    ),
    "sitl": (
        "companion.bench.sitl_bench",
        "simulator real-time factor without and with the camera (640x480, 320x240)",
    ),
    "controllers": (
        "companion.bench.controllers_bench",
        "PID vs FBL+PD vs LQR roll steps on the model and in full SITL (paper Table 7)",
    ),
    "planner": (
        "companion.bench.planner_bench",
        "grid Dijkstra/A* vs skimage MCP_Geometric vs pure Python on 100², 1000², 2000²",
    ),
    "vio": (
        "companion.bench.vio_bench",
        "VIO accuracy (vs ground truth) and per-frame cost on a recorded SITL flight",
    ),
    "maze": (
        "companion.bench.maze_bench",
        "start-to-goal flights in seeded SITL mazes through the planner (paper Table 12)",
    ),
    "faults": (
        "companion.bench.faults_bench",
        "rotor faults in SITL: model-based FDI vs the paper's threshold rule, emergency "
        "landing on a zone, false alarms in fault-free flight (paper Tables 8 and 13)",
    ),
    "vision": (
        "companion.bench.vision_bench",
        "detectors (ours, Yolo-Fastest 1.1/-xl, HOG) on held-out renders and coco128; "
        "faces on ORL (paper Tables 9 and 14)",
    ),
    "link": (
        "companion.bench.link_bench",
        "link layer msgs/s and latency over codec, in-process, UDP, TCP and pty serial",
    ),
}


def get(name: str) -> Callable[..., dict]:
    """The ``run(quick, seed)`` function of benchmark ``name``."""
    module, _ = BENCHES[name]
    return import_module(module).run
