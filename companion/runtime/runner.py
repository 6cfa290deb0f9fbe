"""Drive sans-I/O components over real links with a clock.

:class:`Runner` is the adapter between :class:`~companion.runtime.component.Component`
objects and the outside world: each :meth:`Runner.tick` reads every link, hands the decoded
messages (and what other local components sent on the previous tick) to every component,
packs what they return with the component's own ids and sends it to every link. Local
delivery also goes through pack and parse, so protocol bugs cannot hide in-process.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from companion.link.framing import Codec, FrameScanner
from companion.link.link import MavLink
from companion.runtime.component import Clock, Component


class Runner:
    """Steps components and moves their messages across links.

    Parameters
    ----------
    clock
        Time source (wall clock on the vehicle, simulation clock in lockstep runs).
    links
        Links to read from and send to.
    components
        Components to step, in order, each tick.
    """

    def __init__(self, clock: Clock, links: Sequence[MavLink], components: Sequence[Component]):
        self.clock = clock
        self.links = list(links)
        self.components = list(components)
        self._packers = {id(c): Codec(c.system_id, c.component_id) for c in self.components}
        self._local_scanner = FrameScanner()
        self._local_pending: list[Any] = []
        self.ticks = 0

    def tick(self) -> list[Any]:
        """One pass: receive, step every component, send. Returns the messages received."""
        now_s = self.clock.now_s()
        received: list[Any] = []
        for link in self.links:
            received.extend(link.receive())
        inbox = received + self._local_pending
        local_frames = bytearray()
        for comp in self.components:
            for msg in comp.step(now_s, inbox):
                frame = self._packers[id(comp)].pack(msg)
                local_frames += frame
                for link in self.links:
                    link.send_frame(frame)
        self._local_pending = self._local_scanner.feed(bytes(local_frames))
        self.ticks += 1
        return received

    def run(
        self,
        duration_s: float,
        period_s: float = 0.01,
        stop: Callable[[list[Any]], bool] | None = None,
    ) -> None:
        """Tick every ``period_s`` for ``duration_s`` (or until ``stop(received)`` is true)."""
        sleep_until = getattr(self.clock, "sleep_until", None)
        t_end = self.clock.now_s() + duration_s
        next_t = self.clock.now_s()
        while self.clock.now_s() < t_end:
            received = self.tick()
            if stop is not None and stop(received):
                return
            next_t += period_s
            if sleep_until is not None:
                sleep_until(next_t)
