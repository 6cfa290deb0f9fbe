"""The firmware's own checks, as CI runs them: C unit tests, generated gains, fuzzing,
the AVR size limit and the cycle budget."""

from __future__ import annotations

import re
import subprocess
import sys

import pytest

from companion.fw import build, gains


def test_c_unit_tests_pass_under_asan_ubsan():
    proc = build.make("test")
    results = re.findall(r"^(\w+): (\d+) passed, (\d+) failed$", proc.stdout, re.M)
    assert {name for name, _, _ in results} >= {"test_mixer", "test_params", "test_mavlink"}
    assert all(int(failed) == 0 and int(passed) > 0 for _, passed, failed in results)


def test_generated_gains_header_is_current():
    assert gains.is_current(), "run `veg fw gains` and commit fc_firmware/generated/gains.h"


def test_gains_follow_the_airframe(tmp_path):
    """A heavier, slower-motor airframe gives different gains: nothing is typed by hand."""
    import yaml

    from companion.airframe import AIRFRAME_DIR

    data = yaml.safe_load((AIRFRAME_DIR / "veg_quad.yaml").read_text())
    data["motor_time_constant_s"] = 0.04
    path = tmp_path / "slow.yaml"
    path.write_text(yaml.safe_dump(data))
    from companion.airframe import load_airframe

    slow = gains.design_veg_axis(load_airframe(path), "roll")
    default = gains.design_veg_axis(load_airframe(), "roll")
    assert slow.k != default.k


@pytest.mark.slow
def test_fuzz_uart_input_path_bounded():
    """libFuzzer + ASan + UBSan on the UART path for a bounded time: no findings."""
    from tests.tools_fuzz import seed_corpus

    seed_corpus(build.FW_DIR / "build" / "fuzz" / "corpus")
    proc = build.make("fuzz", extra=["FUZZ_SECONDS=30"], check=False)
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-3000:]
    assert "ERROR: " not in out and re.search(r"Done \d+ runs", out)


@pytest.mark.slow
def test_control_step_fits_the_100hz_budget_on_the_avr():
    cyc = build.avr_cycles()
    assert cyc.max_cycles < build.CYCLE_BUDGET_100HZ


@pytest.mark.xfail(strict=True, reason="AVR flash is over the 30720 B limit (issue 3 open: "
                   "`veg bench firmware` gives the figure); remove this mark when it fits")
def test_avr_build_fits_the_nano():
    size = build.avr_size()
    assert size.ram_bytes <= build.RAM_LIMIT_BYTES
    assert size.fits, f"flash {size.flash_bytes} B, RAM {size.ram_bytes} B"


def test_flash_dry_run_prints_the_avrdude_command():
    r = subprocess.run(
        [sys.executable, "-m", "companion.cli.main", "fw", "flash", "--port", "/dev/ttyUSB0",
         "--dry-run"],
        capture_output=True, text=True, check=False,
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.split()[:8] == ["avrdude", "-p", "atmega328p", "-c", "arduino", "-P",
                                    "/dev/ttyUSB0", "-b"]
    assert "flash:w:" in r.stdout and r.stdout.strip().endswith(".hex:i")


def test_readme_parameter_table_is_generated_from_the_firmware():
    from companion.fw import params_doc
    from sitl.firmware import load_library

    rows = params_doc.parameter_rows()
    assert len(rows) == load_library().vfc_param_count()  # the regex saw every row
    assert params_doc.readme_is_current(), "run: python -c 'from companion.fw import " \
        "params_doc; params_doc.update_readme()'"
