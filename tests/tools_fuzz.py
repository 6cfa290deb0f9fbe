"""Seed inputs for the firmware's UART fuzzer: valid frames of every message the FC handles,
so that libFuzzer starts inside the handlers instead of at the framing layer."""

from __future__ import annotations

from pathlib import Path

from companion.link import dialect
from companion.link.framing import Codec


def seed_corpus(folder: Path) -> int:
    """Write one file per seed frame sequence into ``folder``; return how many."""
    mav = dialect.load()
    c = Codec(1, 191)
    nan = float("nan")
    seeds = {
        "heartbeat": [mav.MAVLink_heartbeat_message(18, 8, 0, 0, 4, 3)],
        "arm_takeoff": [
            mav.MAVLink_command_long_message(1, 1, 400, 0, 1, 21196, 0, 0, 0, 0, 0),
            mav.MAVLink_command_long_message(1, 1, 22, 0, 0, 0, 0, nan, 0, 0, 1.5),
        ],
        "params": [
            mav.MAVLink_param_request_list_message(1, 1),
            mav.MAVLink_param_set_message(1, 1, b"POS_KP", 2.0, 9),
            mav.MAVLink_param_request_read_message(1, 1, b"ATT_CTRL", -1),
        ],
        "vision": [mav.MAVLink_vision_position_estimate_message(
            100000, 0.1, 0.2, -1.0, 0, 0, 0.1, [0.01] * 21, 0)],
        "target": [mav.MAVLink_set_position_target_local_ned_message(
            0, 1, 1, 1, 0b0000_1001_1111_1000, 1, 2, -1, 0, 0, 0, 0, 0, 0, 0, 0)],
        "manual": [mav.MAVLink_manual_control_message(1, 100, -200, 500, 0, 0)],
        "timesync": [mav.MAVLink_timesync_message(0, 42)],
        "motor_loss": [mav.MAVLink_command_long_message(1, 1, 53000, 0, 2, 0, 0, 0, 0, 0, 0)],
        "mode": [mav.MAVLink_command_long_message(1, 1, 176, 0, 1, 4, 3, 0, 0, 0, 0)],
    }
    folder.mkdir(parents=True, exist_ok=True)
    for name, msgs in seeds.items():
        (folder / f"seed_{name}").write_bytes(b"".join(c.pack(m) for m in msgs))
    return len(seeds)
