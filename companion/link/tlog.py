"""Telemetry logs (.tlog): the format MAVProxy, QGroundControl and pymavlink read.

A .tlog is the raw MAVLink frames one after another, each preceded by its time as a
big-endian uint64 of microseconds since the Unix epoch (pymavlink's ``mavlogfile``; MAVProxy
writes ``mav.tlog`` this way). ``mavlogdump.py flight.tlog`` or
``mavutil.mavlink_connection("flight.tlog")`` reads one back.
"""

from __future__ import annotations

import struct
from pathlib import Path

from companion.link.framing import Codec, FrameScanner


def tlog_record(t_unix_us: int, frame: bytes) -> bytes:
    """One .tlog record: the frame behind its big-endian microsecond timestamp."""
    return struct.pack(">Q", int(t_unix_us)) + frame


class TlogStreams:
    """A .tlog of byte streams (a UART's two directions, a component's output), cut into
    frames as they complete; counts the frames of each stream.

    Parameters
    ----------
    path
        The .tlog to write (its folder is created).
    epoch_us
        Unix time [us] of stream time 0: a simulated flight's records carry its own
        timeline, starting at the wall-clock time it started.
    """

    def __init__(self, path: Path, epoch_us: int) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self.epoch_us = int(epoch_us)
        self._file = path.open("wb")
        self._scanners: dict[str, FrameScanner] = {}
        self.frames: dict[str, int] = {}

    def feed(self, stream: str, t_us: int, data: bytes) -> None:
        """Add ``data`` of ``stream`` seen at stream time ``t_us`` [us]; every frame it
        completes is written (a frame that fails its CRC is not: it never reached anyone)."""
        if not data or self._file.closed:
            return
        scanner = self._scanners.setdefault(stream, FrameScanner(Codec()))
        for msg in scanner.feed(data):
            self._file.write(tlog_record(self.epoch_us + t_us, bytes(msg.get_msgbuf())))
            self.frames[stream] = self.frames.get(stream, 0) + 1

    def close(self) -> None:
        """Flush and close the file."""
        self._file.close()
