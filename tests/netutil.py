"""Helpers shared by the tests that start `veg` processes on loopback sockets."""

from __future__ import annotations

import socket
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[1]
VEG = [sys.executable, "-m", "companion.cli.main"]


def free_port(kind: int = socket.SOCK_STREAM) -> int:
    """A loopback port nobody holds right now (TCP by default, or SOCK_DGRAM)."""
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]
