"""A child process that works one job at a time, for components whose work is too slow for
the companion's loop (vision, VIO): the loop offers a job and polls for its result, never
waits.

At most one job is in flight: a job offered while the child is busy is refused and counted
(``dropped``), as a camera driver drops the frames nobody reads in time. If the child dies,
``alive`` turns False and the component says so. The child is started with ``spawn`` (no
inherited sockets or threads) and builds what it needs from plain, picklable arguments.
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
from collections.abc import Callable
from typing import Any

#: what :meth:`OneJobWorker.take` returns when no result is ready
NOTHING = object()


class OneJobWorker:
    """``target(conn, *args)`` runs in the child: it receives jobs with ``conn.recv()``
    (``None``: stop) and answers each with one ``conn.send(result)``."""

    def __init__(self, target: Callable[..., None], args: tuple = ()) -> None:
        ctx = mp.get_context("spawn")
        self._conn, child = ctx.Pipe()
        self._proc = ctx.Process(target=target, args=(child, *args), daemon=True)
        self._proc.start()
        self.busy = False
        self.dropped = 0

    @property
    def alive(self) -> bool:
        """Is the child process running?"""
        return self._proc.is_alive()

    @property
    def pid(self) -> int | None:
        """The child's process id."""
        return self._proc.pid

    def offer(self, job: Any) -> bool:
        """Send a job; False (counted in ``dropped``) while one is in flight or the child is
        gone."""
        if self.busy or not self.alive:
            self.dropped += 1
            return False
        self._conn.send(job)
        self.busy = True
        return True

    def take(self, timeout_s: float = 0.0) -> Any:
        """The result of the job in flight, or :data:`NOTHING` if it is not done (or the
        child died with it)."""
        if not self.busy or not self._conn.poll(timeout_s):
            return NOTHING
        try:
            result = self._conn.recv()
        except EOFError:
            self.busy = False
            return NOTHING
        self.busy = False
        return result

    def close(self, timeout_s: float = 5.0) -> None:
        """Ask the child to stop; terminate it if it does not within ``timeout_s``."""
        if self.alive:
            with contextlib.suppress(BrokenPipeError, OSError):
                self._conn.send(None)
            self._proc.join(timeout_s)
        if self._proc.is_alive():
            self._proc.terminate()
