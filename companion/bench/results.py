"""Benchmark evidence as DESIGN.md §9 defines it.

Every ``veg bench NAME`` writes ``results/bench/NAME.json`` =
``{"bench", "commit", "machine", "seed", "created", "metrics": {...}}`` with flat metric names
that carry their units, prints a table and states machine, seed and commit.
"""

from __future__ import annotations

import functools
import json
import math
import os
import platform
import subprocess
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.table import Table

RESULTS_DIR = Path(os.environ.get("VEG_RESULTS_DIR", "results"))


@functools.cache
def git_commit() -> str:
    """Commit of the source tree (with ``-dirty`` when it has uncommitted changes), as it was
    when this module was first imported: the code a benchmark loaded, not a commit made
    while it ran (a long run named a later commit before)."""
    here = Path(__file__).resolve().parent
    try:
        sha = subprocess.run(
            ["git", "rev-parse", "--short=12", "HEAD"],
            cwd=here, capture_output=True, text=True, check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "status", "--porcelain", "--untracked-files=no"],
            cwd=here, capture_output=True, text=True, check=True,
        ).stdout.strip()
    except (OSError, subprocess.CalledProcessError):
        return "unknown"
    return f"{sha}-dirty" if dirty else sha


git_commit()  # at import, see its docstring


def machine_description() -> str:
    """CPU model, core count, OS and Python version of this machine."""
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return (
        f"{cpu}, {os.cpu_count()} cores, {platform.system()} {platform.release()}, "
        f"Python {platform.python_version()}"
    )


def _clean(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None  # JSON has no NaN/inf; null says "not measured"
    return value


def write_result(
    bench: str,
    metrics: dict[str, float | int | str | None],
    seed: int,
    results_dir: Path | None = None,
) -> Path:
    """Write ``results/bench/<bench>.json`` and return its path.

    Parameters
    ----------
    bench
        Benchmark name (``veg bench NAME``).
    metrics
        Flat mapping of metric name (with unit suffix) to value.
    seed
        Seed the benchmark ran with.
    results_dir
        Root of the results tree (default ``results/`` or ``$VEG_RESULTS_DIR``).
    """
    out_dir = (results_dir or RESULTS_DIR) / "bench"
    out_dir.mkdir(parents=True, exist_ok=True)
    doc = {
        "bench": bench,
        "commit": git_commit(),
        "machine": machine_description(),
        "seed": seed,
        "created": datetime.now(UTC).isoformat(timespec="seconds"),
        "metrics": {k: _clean(v) for k, v in metrics.items()},
    }
    path = out_dir / f"{bench}.json"
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(doc, indent=2, sort_keys=False) + "\n")
    tmp.replace(path)  # atomic: a reader never sees half a file
    return path


def proportion_ci95(successes: int, trials: int) -> tuple[float, float]:
    """95 % Wilson score interval of a success rate (scipy.stats.binomtest): what ``k``
    of ``n`` trials says about the rate, so that two runs of a bench are not compared on
    their counts alone (14/20 is 0.48-0.85). (nan, nan) for no trials."""
    if trials <= 0:
        return math.nan, math.nan
    from scipy.stats import binomtest

    ci = binomtest(int(successes), int(trials)).proportion_ci(0.95, method="wilson")
    return float(ci.low), float(ci.high)


def count_text(successes: int, trials: int) -> str:
    """``"14/20 (95 % CI 48-85 %)"``: a count with its Wilson interval."""
    lo, hi = proportion_ci95(successes, trials)
    if not math.isfinite(lo):
        return f"{successes}/{trials}"
    return f"{successes}/{trials} (95 % CI {100 * lo:.0f}-{100 * hi:.0f} %)"


def _console() -> Console:
    """A terminal's own width; 160 columns into a file or pipe (a log), where rich would
    otherwise squeeze wide tables into 80 and cut every cell."""
    c = Console()
    return c if c.is_terminal else Console(width=160)


def print_table(
    title: str, columns: list[str], rows: list[list[Any]], console: Console | None = None
) -> None:
    """Print a benchmark table with rich."""
    table = Table(title=title)
    for col in columns:
        table.add_column(col, justify="right" if col != columns[0] else "left")
    for row in rows:
        table.add_row(*[_fmt(v) for v in row])
    (console or _console()).print(table)


def _fmt(v: Any) -> str:
    if isinstance(v, float):
        if not math.isfinite(v):
            return "n/a"
        return f"{v:.4g}" if abs(v) < 1e3 else f"{v:,.0f}"
    return str(v)


def print_provenance(seed: int, path: Path, console: Console | None = None) -> None:
    """Print the machine, seed, commit and results path under a benchmark table."""
    c = console or _console()
    c.print(f"machine: {machine_description()}")
    c.print(f"seed: {seed}   commit: {git_commit()}   results: {path}")
