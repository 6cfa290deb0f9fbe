"""The companion as a process: router + components on the wall clock (``veg companion``).

Links: the FC (serial on the Pi, TCP against SITL), one or more ground-station links and an
API link (MAVSDK). Local components — nav/mission (191), VIO (197), vision (100) — are
sans-I/O objects; what they send is packed with their own ids, parsed again and routed like
any other frame, so local traffic takes the same path as the wire.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

from companion.link.framing import Codec, FrameScanner
from companion.link.link import MavLink
from companion.link.router import LOCAL, Router
from companion.runtime.component import Clock, Component


class CompanionNode:
    """Routes between links and steps the local components."""

    def __init__(self, clock: Clock, components: Sequence[Component],
                 links: dict[str, MavLink], tlog_dir: Path | None = None,
                 proxied: dict[tuple[int, int], set[str]] | None = None,
                 intercept=None) -> None:
        self.clock = clock
        self.components = list(components)
        self.router = Router([(c.system_id, c.component_id) for c in self.components],
                             proxied=proxied, intercept=intercept)
        for name, link in links.items():
            self.router.add_link(name, link, tlog_dir / f"{name}.tlog" if tlog_dir else None)
        self._codecs = {id(c): Codec(c.system_id, c.component_id) for c in self.components}
        self._scanner = FrameScanner()
        self._local_inbox: list[Any] = []

    def tick(self) -> None:
        """One pass: read and route every link, step every component, route what they send."""
        now_s = self.clock.now_s()
        inbox = self.router.tick() + self._local_inbox
        self._local_inbox = []
        frames = bytearray()
        for comp in self.components:
            mine = [m for m in inbox if _for(m, comp)]
            for msg in comp.step(now_s, mine):
                frames += self._codecs[id(comp)].pack(msg)
        for msg in self._scanner.feed(bytes(frames)):
            if self.router.route(msg, LOCAL):
                self._local_inbox.append(msg)

    def close(self) -> None:
        """Close links and logs."""
        self.router.close()


def _for(msg: Any, comp: Component) -> bool:
    """Is a routed message meant for this component (broadcast or targeted at it)?"""
    tsys = getattr(msg, "target_system", 0) or 0
    tcomp = getattr(msg, "target_component", 0) or 0
    if (msg.get_srcSystem(), msg.get_srcComponent()) == (comp.system_id, comp.component_id):
        return False
    return (tsys in (0, comp.system_id)) and (tcomp in (0, comp.component_id))
