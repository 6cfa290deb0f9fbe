"""Ctrl-C (and SIGTERM) that a C extension cannot swallow.

Python turns SIGINT into KeyboardInterrupt at the next check of pending signals; when that
check happens inside an extension that then clears the error (an extension calling back
into the C API while it renders, say), the interrupt is lost. Seen once in `veg demo`: one
Ctrl-C in flight and the mission flew on to its end. :class:`Interrupts` counts the signals
in its handler as well as raising there, and :meth:`Interrupts.check`, called at a safe
point of a loop (a simulation tick), raises any that did not get through.
"""

from __future__ import annotations

import signal
import threading
from types import TracebackType


class Interrupts:
    """Context manager: SIGINT and SIGTERM raise KeyboardInterrupt, and are counted."""

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received = 0  # signals delivered to the handler
        self.handled = 0  # of those, how many the program has acted on
        self._previous: dict[int, object] = {}

    def _handler(self, signum, frame) -> None:
        self.received += 1
        raise KeyboardInterrupt

    def __enter__(self) -> Interrupts:
        if threading.current_thread() is threading.main_thread():  # only it may set handlers
            for s in self.SIGNALS:
                self._previous[s] = signal.signal(s, self._handler)
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        for s, h in self._previous.items():
            signal.signal(s, h)
        self._previous.clear()

    def check(self) -> None:
        """Raise KeyboardInterrupt for a signal that arrived but was not acted on."""
        if self.handled < self.received:
            self.handled = self.received
            raise KeyboardInterrupt

    def acknowledge(self) -> None:
        """The program is acting on every signal received so far (its except clause)."""
        self.handled = self.received
