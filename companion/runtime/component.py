"""The sans-I/O component interface and the clocks that drive it (DESIGN.md §3).

A component is a plain object that is given the time and the messages that arrived and
returns the messages it wants to send: ``component.step(now_s, inbox) -> outbox``. It never
sleeps, reads a socket or the wall clock, so the same object runs in real time on the Pi
(driven by :class:`WallClock`) and in lockstep inside a simulation (driven by
:class:`SimClock`), and can be unit-tested with hand-made messages.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from typing import Any, Protocol, runtime_checkable


@runtime_checkable
class Component(Protocol):
    """Anything with MAVLink ids and a ``step`` method.

    Attributes
    ----------
    system_id, component_id
        Source ids of the messages the component sends.
    """

    system_id: int
    component_id: int

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Advance to ``now_s`` having received ``inbox``; return the messages to send."""
        ...


class Clock(Protocol):
    """Where time comes from: ``now_s()`` in seconds on a monotonic scale."""

    def now_s(self) -> float:
        """Current time in seconds."""
        ...


class WallClock:
    """Monotonic wall-clock time, starting at 0 when created (the vehicle's clock)."""

    def __init__(self) -> None:
        self._t0 = time.monotonic()

    def now_s(self) -> float:
        """Seconds since this clock was created."""
        return time.monotonic() - self._t0

    def from_monotonic(self, t_monotonic_s: float) -> float:
        """A ``time.monotonic()`` stamp (a V4L2 frame's) on this clock."""
        return t_monotonic_s - self._t0

    def sleep_until(self, t_s: float) -> None:
        """Sleep until ``now_s() >= t_s`` (adapters may wait; components never do)."""
        dt = t_s - self.now_s()
        if dt > 0:
            time.sleep(dt)


class SimClock:
    """Simulation time advanced explicitly by whoever drives the lockstep loop.

    Parameters
    ----------
    start_s
        Initial time.
    """

    def __init__(self, start_s: float = 0.0) -> None:
        self._now_s = float(start_s)

    def now_s(self) -> float:
        """Current simulation time."""
        return self._now_s

    def advance(self, dt_s: float) -> float:
        """Move time forward by ``dt_s`` (must not be negative) and return the new time."""
        if dt_s < 0:
            raise ValueError(f"SimClock.advance: dt_s must be >= 0, got {dt_s}")
        self._now_s += dt_s
        return self._now_s

    def sleep_until(self, t_s: float) -> None:
        """Jump to ``t_s`` if it lies ahead: simulated waiting costs no wall time."""
        self._now_s = max(self._now_s, t_s)
