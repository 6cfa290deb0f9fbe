"""MAVLink router between the FC link, ground-station links and local components.

Routing follows the MAVLink routing rules (https://mavlink.io/en/guide/routing.html):

* every message teaches the router on which link its source (system, component) lives;
* a broadcast (no target, or target system 0) goes to every other link and to the local
  components;
* a message for a system goes only to the links where that system has been seen (component
  0: every such link; a known component: its link), never back where it came from;
* a message for a target nobody has seen is dropped and counted (``no_route``);
* frames are forwarded unchanged (same sequence number and signature).

Per link it counts rx, tx, dropped and bad-CRC frames, and can write a ``.tlog`` (the format
of MAVProxy and pymavlink: big-endian microsecond timestamp, then the raw frame) of
everything the link received and sent. Each tick handles at most ``max_per_link`` frames
from a link, round-robin, so a link that floods cannot starve the others; transports' own
transmit queues are bounded.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO

from companion.errors import VegError
from companion.link.link import MavLink
from companion.link.tlog import tlog_record

LOCAL = "local"  # the pseudo-link of the components running in this process


@dataclass
class RouteStats:
    """Router-level counters of one link."""

    forwarded_in: int = 0  # frames that arrived here and were routed on
    forwarded_out: int = 0  # frames sent here on behalf of another link
    no_route: int = 0
    deferred: int = 0  # frames left for the next tick by the per-link budget


@dataclass
class _Entry:
    link: MavLink
    tlog: BinaryIO | None = None
    stats: RouteStats = field(default_factory=RouteStats)
    backlog: list[Any] = field(default_factory=list)


def _target(msg: Any) -> tuple[int, int]:
    """(target_system, target_component) of a message; (0, 0) when it has none."""
    sysid = getattr(msg, "target_system", 0) or 0
    compid = getattr(msg, "target_component", 0) or 0
    if msg.get_type() == "MANUAL_CONTROL":  # its target field is called `target`
        sysid = msg.target
    return int(sysid), int(compid)


class Router:
    """Routes frames between links and local components.

    Parameters
    ----------
    local_ids
        (system, component) of the components in this process; messages for them are
        delivered locally.
    max_per_link
        Frames taken from one link per tick.
    """

    def __init__(self, local_ids: list[tuple[int, int]], max_per_link: int = 200,
                 proxied: dict[tuple[int, int], set[str]] | None = None,
                 intercept: Callable[[Any], bool] | None = None) -> None:
        # proxied: ids whose messages of the given types a local component answers (the
        # companion serving the mission protocol in the autopilot's name); those messages
        # go to the local components, and local messages with those ids teach no route
        self.proxied = proxied or {}
        self.intercept = intercept  # other messages a local component answers (by content)
        self.local_ids = set(local_ids) - set(self.proxied)
        self.max_per_link = max_per_link
        self.links: dict[str, _Entry] = {}
        self.routes: dict[tuple[int, int], str] = {}  # (sys, comp) -> link name
        self.systems: dict[int, set[str]] = defaultdict(set)
        for ids in self.local_ids:
            self.routes[ids] = LOCAL
            self.systems[ids[0]].add(LOCAL)

    def add_link(self, name: str, link: MavLink, tlog_path: Path | None = None) -> None:
        """Register a link under ``name`` (optionally logging it to a .tlog)."""
        tlog = None
        if tlog_path is not None:
            tlog_path.parent.mkdir(parents=True, exist_ok=True)
            tlog = tlog_path.open("ab")
        self.links[name] = _Entry(link, tlog)

    def add_route(self, ids: tuple[int, int], name: str) -> None:
        """A static route: (system, component) ``ids`` lives on link ``name`` before any
        message from it has taught the router so (mavlink-router's endpoint for a fixed
        system); a message from ``ids`` elsewhere moves it, as any learnt route."""
        if name not in self.links:
            raise VegError(f"router: no link named {name!r} for the route of {ids}")
        self.routes[ids] = name
        self.systems[ids[0]].add(name)

    def _log(self, entry: _Entry, frame: bytes) -> None:
        if entry.tlog is not None:
            entry.tlog.write(tlog_record(int(time.time() * 1e6), frame))

    def _learn(self, msg: Any, source: str) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        if key in self.local_ids and source != LOCAL:
            return  # someone else claims our ids: do not let it steal our routes
        if source == LOCAL and key in self.proxied:
            return  # we speak for that component; its route stays where it really is
        self.routes[key] = source
        self.systems[key[0]].add(source)

    def destinations(self, msg: Any, source: str) -> set[str]:
        """Where a message from ``source`` goes (link names and/or LOCAL)."""
        tsys, tcomp = _target(msg)
        kind = msg.get_type()
        if source != LOCAL:
            for (psys, pcomp), kinds in self.proxied.items():
                if kind in kinds and tsys == psys and tcomp in (0, pcomp):
                    return {LOCAL}
            if self.intercept is not None and self.intercept(msg):
                return {LOCAL}
        everyone = set(self.links) | {LOCAL}
        if tsys == 0:
            return everyone - {source}
        if tcomp != 0 and (tsys, tcomp) in self.routes:
            dest = {self.routes[(tsys, tcomp)]}
        else:
            dest = set(self.systems.get(tsys, ()))
        return dest - {source}

    def _send(self, name: str, frame: bytes) -> None:
        entry = self.links[name]
        entry.link.send_frame(frame)
        entry.stats.forwarded_out += 1
        self._log(entry, frame)

    def route(self, msg: Any, source: str) -> bool:
        """Route one decoded message; True when it is for the local components too."""
        self._learn(msg, source)
        dest = self.destinations(msg, source)
        if not dest:
            if source in self.links:
                self.links[source].stats.no_route += 1
            return False
        frame = bytes(msg.get_msgbuf())
        for name in dest - {LOCAL}:
            self._send(name, frame)
        if source in self.links:
            self.links[source].stats.forwarded_in += 1
        return LOCAL in dest

    def tick(self) -> list[Any]:
        """Read every link within budget, route each message; return the local deliveries."""
        local: list[Any] = []
        batches = []
        for name, entry in self.links.items():
            msgs = entry.backlog + entry.link.receive()
            take, entry.backlog = msgs[: self.max_per_link], msgs[self.max_per_link:]
            entry.stats.deferred += len(entry.backlog)
            batches.append((name, entry, take))
        for name, entry, take in batches:
            for msg in take:
                self._log(entry, bytes(msg.get_msgbuf()))
                if self.route(msg, name):
                    local.append(msg)
        return local

    def stats(self) -> dict[str, dict]:
        """Per-link counters: the link's own and the router's."""
        out = {}
        for name, entry in self.links.items():
            s = entry.link.stats()
            out[name] = {**s.__dict__, **entry.stats.__dict__}
        return out

    def close(self) -> None:
        """Close the tlogs and the links."""
        for entry in self.links.values():
            if entry.tlog is not None:
                entry.tlog.close()
            entry.link.close()
