"""Firmware build, size, cycle-count and flash commands (``veg fw ...``).

Thin wrappers over ``make -C fc_firmware`` so that what a user runs is what the tests run.
"""

from __future__ import annotations

import json
import re
import shlex
import shutil
import subprocess
from dataclasses import dataclass
from pathlib import Path

from companion.errors import VegError

FW_DIR = Path(__file__).resolve().parents[2] / "fc_firmware"
AVR_HEX = FW_DIR / "build" / "avr" / "veg_fc.hex"
AVR_ELF = FW_DIR / "build" / "avr" / "veg_fc.elf"
FLASH_LIMIT_BYTES = 30720
RAM_LIMIT_BYTES = 1536
CYCLE_BUDGET_100HZ = 160_000  # 16 MHz / 100 Hz


def _ensure_generated() -> None:
    from companion.fw import gains
    from companion.link import dialect

    if not (dialect.is_fresh(dialect.C_OUT_DIR) and dialect.is_fresh(dialect.PYTHON_OUT_DIR)):
        dialect.generate(c_output=True)
    if not gains.GAINS_HEADER.is_file():
        gains.generate()


def make(
    *targets: str, extra: list[str] | None = None, check: bool = True
) -> subprocess.CompletedProcess:
    """Run ``make -C fc_firmware TARGETS``; raise VegError (with make's output) on failure."""
    if shutil.which("make") is None:
        raise VegError("`make` is not installed (Debian: apt-get install make)")
    _ensure_generated()
    cmd = ["make", "-C", str(FW_DIR), *targets, *(extra or [])]
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if check and proc.returncode != 0:
        tail = "\n".join((proc.stdout + proc.stderr).strip().splitlines()[-15:])
        raise VegError(f"{' '.join(cmd)} failed:\n{tail}")
    return proc


@dataclass
class AvrSize:
    """Flash and static RAM of the ATmega328P build."""

    flash_bytes: int
    ram_bytes: int

    @property
    def fits(self) -> bool:
        """Within 30720 B flash (2 KB bootloader kept) and 1536 B static RAM."""
        return self.flash_bytes <= FLASH_LIMIT_BYTES and self.ram_bytes <= RAM_LIMIT_BYTES


def avr_size() -> AvrSize:
    """Build the AVR firmware and measure it (also when it does not fit: the numbers say why)."""
    proc = make("avr", check=False)
    out = proc.stdout + proc.stderr
    m = re.search(r"flash_bytes (\d+) .*static_ram_bytes (\d+)", out)
    if not m:
        tail = "\n".join(out.strip().splitlines()[-15:])
        raise VegError(f"AVR build failed before the size check:\n{tail}")
    return AvrSize(int(m.group(1)), int(m.group(2)))


@dataclass
class Cycles:
    """CPU cycles per fc_step on the AVR core, measured in simavr."""

    max_cycles: int
    flight_mean_cycles: float
    mcu: str
    rows: list[str]
    segments: dict[str, float]


def avr_cycles() -> Cycles:
    """Run the bench firmware in simavr and parse the harness output."""
    proc = make("cycles")
    lines = proc.stdout.splitlines()
    summary = json.loads(next(ln for ln in lines if ln.startswith("{")))
    segments = {
        p[1]: float(p[2]) for p in (ln.split() for ln in lines if ln.startswith("segment "))
    }
    return Cycles(
        int(summary["cycles_per_step_max"]),
        float(summary["cycles_per_step_flight_mean"]),
        summary["mcu"],
        [ln for ln in lines if ln.startswith("cycles ")],
        segments,
    )


def avrdude_command(port: str, bootloader: str = "optiboot", hex_path: Path = AVR_HEX) -> list[str]:
    """The avrdude command that programs an Arduino Nano through its serial bootloader.

    Parameters
    ----------
    port
        Serial device of the Nano (e.g. /dev/ttyUSB0).
    bootloader
        ``optiboot`` (Nanos sold since 2018, 115200 baud) or ``old`` (ATmegaBOOT, 57600 baud).
    """
    bauds = {"optiboot": 115200, "old": 57600}
    if bootloader not in bauds:
        raise VegError(f"unknown bootloader {bootloader!r}; choose one of: {', '.join(bauds)}")
    return [
        "avrdude", "-p", "atmega328p", "-c", "arduino", "-P", port, "-b", str(bauds[bootloader]),
        "-D", "-U", f"flash:w:{hex_path}:i",
    ]


def flash(port: str, bootloader: str = "optiboot", dry_run: bool = False) -> str:
    """Program the Nano (or, with ``dry_run``, only return the exact command)."""
    cmd = avrdude_command(port, bootloader)
    text = shlex.join(cmd)
    if dry_run:
        return text
    if not AVR_HEX.is_file():
        raise VegError(f"{AVR_HEX} is missing: run `veg fw build` (it must pass the size check)")
    if shutil.which("avrdude") is None:
        raise VegError("avrdude is not installed (Debian: apt-get install avrdude)")
    if not Path(port).exists():
        raise VegError(f"serial port {port} does not exist (is the Nano plugged in?)")
    proc = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if proc.returncode != 0:
        raise VegError(f"{text} failed:\n{proc.stderr.strip()[-1500:]}")
    return text
