"""Benchmark results name the commit whose code the run loaded, not one made while it ran."""

from __future__ import annotations

import subprocess


def test_the_commit_is_read_once_when_a_benchmark_starts(monkeypatch):
    from companion.bench import results

    at_start = results.git_commit()
    calls = []

    def later_head(*args, **kwargs):  # a commit made while a long run goes on
        calls.append(args)
        return subprocess.CompletedProcess(args, 0, stdout="0123456789ab\n", stderr="")

    monkeypatch.setattr(results.subprocess, "run", later_head)
    assert results.git_commit() == at_start and not calls
