"""Benchmark results name the commit whose code the run loaded, not one made while it ran."""

from __future__ import annotations

import math
import subprocess

import pytest


def test_the_commit_is_read_once_when_a_benchmark_starts(monkeypatch):
    from companion.bench import results

    at_start = results.git_commit()
    calls = []

    def later_head(*args, **kwargs):  # a commit made while a long run goes on
        calls.append(args)
        return subprocess.CompletedProcess(args, 0, stdout="0123456789ab\n", stderr="")

    monkeypatch.setattr(results.subprocess, "run", later_head)
    assert results.git_commit() == at_start and not calls


def test_success_counts_carry_their_wilson_interval():
    from companion.bench.results import count_text, proportion_ci95

    lo, hi = proportion_ci95(14, 20)
    # Wilson score interval, z = 1.96: (p + z^2/2n -+ z sqrt(p(1-p)/n + z^2/4n^2)) / (1 + z^2/n)
    z, n, p = 1.959964, 20, 0.7
    centre, half = p + z * z / (2 * n), z * (p * (1 - p) / n + z * z / (4 * n * n)) ** 0.5
    assert lo == pytest.approx((centre - half) / (1 + z * z / n), abs=1e-4)
    assert hi == pytest.approx((centre + half) / (1 + z * z / n), abs=1e-4)
    assert count_text(14, 20) == "14/20 (95 % CI 48-85 %)"
    lo5, hi5 = proportion_ci95(5, 5)  # the paper's 5/5 does not rule out 60 %
    assert hi5 == pytest.approx(1.0) and 0.5 < lo5 < 0.6
    assert count_text(0, 0) == "0/0" and all(map(math.isnan, proportion_ci95(0, 0)))
