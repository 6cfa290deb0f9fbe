"""MAVProxy in a virtual environment of its own (``.venv-mavproxy``).

MAVProxy depends on the non-headless ``opencv-python``, which clashes with the project's
``opencv-python-headless``, so it never goes into the project's venv. Created on first use
from PyPI (about 30 s here).
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

VENV = Path(__file__).resolve().parents[2] / ".venv-mavproxy"


def mavproxy() -> Path:
    """Path of mavproxy.py, installing it first when needed."""
    exe = VENV / "bin" / "mavproxy.py"
    if not exe.is_file():
        subprocess.run([sys.executable, "-m", "venv", str(VENV)], check=True)
        subprocess.run([str(VENV / "bin" / "pip"), "install", "-q", "--disable-pip-version-check",
                        "MAVProxy>=1.8"], check=True, timeout=900)
    return exe
