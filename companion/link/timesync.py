"""TIMESYNC with the flight controller: companion time -> FC time.

Every second the component sends TIMESYNC(tc1=0, ts1=now); the FC answers with its own time
in tc1 and our ts1 echoed. Assuming a symmetric path, the FC's clock read ``tc1`` at our
time ``(ts1 + t_reply) / 2``, so ``offset = tc1 - (ts1 + t_reply) / 2`` (PX4's timesync
does the same); round trips over ``MAX_RTT_NS`` are ignored and the offset is smoothed.
Camera frames and VIO poses are stamped in FC time with :meth:`TimeSync.fc_time_us`.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from companion.link import dialect

PERIOD_S = 1.0
MAX_RTT_NS = 100_000_000
ALPHA = 0.2  # smoothing of the offset after the first sample


class TimeSync:
    """Sans-I/O TIMESYNC client (runs inside the nav component's ids)."""

    def __init__(self, system_id: int = 1, component_id: int = 191, fc_component: int = 1):
        self.system_id = system_id
        self.component_id = component_id
        self.fc = (system_id, fc_component)
        self.offset_ns: float | None = None
        self.rtt_ns: int | None = None
        self.samples = 0
        self._next_s = 0.0
        self._mav = dialect.load()

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Send a request when due; fold replies from the FC into the offset."""
        now_ns = int(now_s * 1e9)
        for msg in inbox:
            if msg.get_type() != "TIMESYNC" or msg.tc1 == 0:
                continue
            if (msg.get_srcSystem(), msg.get_srcComponent()) != self.fc:
                continue  # a ground station may answer too: only the FC's clock matters
            rtt = now_ns - msg.ts1
            if not 0 <= rtt <= MAX_RTT_NS:
                continue
            sample = msg.tc1 - (msg.ts1 + now_ns) / 2
            self.offset_ns = sample if self.offset_ns is None else (
                (1 - ALPHA) * self.offset_ns + ALPHA * sample)
            self.rtt_ns = rtt
            self.samples += 1
        if now_s >= self._next_s:
            self._next_s = now_s + PERIOD_S
            return [self._mav.MAVLink_timesync_message(0, now_ns)]
        return []

    @property
    def synced(self) -> bool:
        """True once an offset has been measured."""
        return self.offset_ns is not None

    def fc_time_us(self, local_s: float) -> int:
        """FC time (us since FC boot) of a local time; raises before the first sample."""
        if self.offset_ns is None:
            raise RuntimeError("TIMESYNC: no reply from the FC yet")
        return int((local_s * 1e9 + self.offset_ns) / 1000)
