"""``veg bench firmware``: flash, static RAM and CPU cycles per step of the AVR firmware.

Flash and RAM come from the ATmega328P link (``make -C fc_firmware avr``); cycles from the
real control step run in simavr (``make -C fc_firmware cycles``), in flight, for each of the
three attitude controllers. Targets (issue 3): step <= 40 000 cycles, flash <= 30 KB, static
RAM <= 1.5 KB.
"""

from __future__ import annotations

from companion.bench.results import print_provenance, print_table, write_result
from companion.fw.build import (
    CYCLE_BUDGET_100HZ,
    FLASH_LIMIT_BYTES,
    RAM_LIMIT_BYTES,
    avr_cycles,
    avr_size,
)

TARGET_CYCLES = 40_000


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    """Measure, print the table, write ``results/bench/firmware.json``."""
    size = avr_size()
    cyc = avr_cycles()
    metrics = {
        "flash_bytes": size.flash_bytes,
        "static_ram_bytes": size.ram_bytes,
        "flash_limit_bytes": FLASH_LIMIT_BYTES,
        "static_ram_limit_bytes": RAM_LIMIT_BYTES,
        "cycles_per_step_max": cyc.max_cycles,
        "cycles_per_step_flight_mean": cyc.flight_mean_cycles,
        "cycles_target": TARGET_CYCLES,
        "cycle_budget_100hz": CYCLE_BUDGET_100HZ,
        "cpu_load_100hz_max_frac": cyc.max_cycles / CYCLE_BUDGET_100HZ,
        "cycles_mcu": cyc.mcu,
    }
    for name, value in cyc.segments.items():
        metrics[f"cycles_{name.replace('+', '_')}_mean"] = value
    print_table(
        "veg bench firmware (ATmega328P, 16 MHz)",
        ["metric", "measured", "target / limit", "ok"],
        [
            ["flash [B]", size.flash_bytes, FLASH_LIMIT_BYTES,
             size.flash_bytes <= FLASH_LIMIT_BYTES],
            ["static RAM [B]", size.ram_bytes, RAM_LIMIT_BYTES, size.ram_bytes <= RAM_LIMIT_BYTES],
            ["cycles/step max", cyc.max_cycles, TARGET_CYCLES, cyc.max_cycles <= TARGET_CYCLES],
            ["cycles/step mean (flight)", cyc.flight_mean_cycles, TARGET_CYCLES,
             cyc.flight_mean_cycles <= TARGET_CYCLES],
            ["load at 100 Hz (max)", cyc.max_cycles / CYCLE_BUDGET_100HZ, 1.0,
             cyc.max_cycles <= CYCLE_BUDGET_100HZ],
        ],
    )
    print_table("cycles per fc_step by phase and controller (simavr)",
                ["group", "steps", "mean", "max"],
                [[" ".join(r.split()[1:3]), r.split()[3], r.split()[4], r.split()[5]]
                 for r in cyc.rows])
    print(f"cycles measured on {cyc.mcu} (same AVR8 core and timings as the ATmega328P)")
    path = write_result("firmware", metrics, seed)
    print_provenance(seed, path)
    return metrics
