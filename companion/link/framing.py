"""MAVLink 2 framing: encode messages, and scan a byte stream for frames with resync.

pymavlink's own parser consumes the whole length that a corrupted header claims, so one
damaged or truncated frame can swallow the valid frame behind it. :class:`FrameScanner`
instead checks the CRC (with the message's CRC_EXTRA) before accepting a frame and, on a
mismatch, advances by a single byte and looks for the next start marker: a corrupted frame
costs only its own bytes. Valid frames are decoded by pymavlink (``MAVLink.decode``), which
also verifies signatures when a key is set.

Frame layout (MAVLink 2, https://mavlink.io/en/guide/serialization.html):
``STX(0xFD) len incompat compat seq sysid compid msgid[3] payload[len] crc[2] [signature[13]]``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import ModuleType
from typing import Any

from pymavlink.generator.mavcrc import x25crc

from companion.link import dialect

STX_V2 = 0xFD
HEADER_LEN = 10
CRC_LEN = 2
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
MAX_PAYLOAD_LEN = 255


@dataclass
class FrameCounters:
    """Receive-side counters of one byte stream."""

    rx_bytes: int = 0
    rx_frames: int = 0
    bad_crc: int = 0
    unknown_id: int = 0
    bad_signature: int = 0  # signed, but not with our key (or replayed)
    unsigned_refused: int = 0  # unsigned on a link that requires signing
    truncated: int = 0
    dropped_bytes: int = 0

    @property
    def rejected(self) -> int:
        """Frames thrown away for any reason (CRC, unknown id, truncation, signature)."""
        return (self.bad_crc + self.unknown_id + self.truncated + self.bad_signature
                + self.unsigned_refused)

    def as_dict(self) -> dict[str, int]:
        """Counters as a plain dict (for logs, JSON and the CLI)."""
        return {**self.__dict__, "rejected": self.rejected}


@dataclass
class Codec:
    """Packs messages for one (system id, component id) and decodes frames of the dialect.

    Parameters
    ----------
    system_id, component_id
        Source ids written into every frame this codec packs.
    """

    system_id: int = 1
    component_id: int = 1
    module: ModuleType = field(default_factory=dialect.load)

    def __post_init__(self) -> None:
        self.mav = self.module.MAVLink(
            None, srcSystem=self.system_id, srcComponent=self.component_id
        )
        self.mav.robust_parsing = True

    def pack(self, msg: Any) -> bytes:
        """Serialise ``msg`` as a MAVLink 2 frame from this codec's ids (sequence advances)."""
        frame = bytes(msg.pack(self.mav))
        # pymavlink advances the sequence in MAVLink.send(), which we do not use.
        self.mav.seq = (self.mav.seq + 1) % 256
        return frame

    def decode(self, frame: bytes) -> Any:
        """Decode one complete, CRC-checked frame (raises ``MAVError`` on a bad signature)."""
        return self.mav.decode(bytearray(frame))

    def crc_extra(self, msg_id: int) -> int | None:
        """CRC_EXTRA of ``msg_id``, or None when the dialect does not know that id."""
        cls = self.module.mavlink_map.get(msg_id)
        return None if cls is None else cls.crc_extra


class FrameScanner:
    """Incremental, resynchronising MAVLink 2 frame scanner.

    Feed it bytes in any chunking; it returns the messages of every complete valid frame and
    keeps an incomplete tail for the next call.
    """

    def __init__(self, codec: Codec | None = None, max_buffer: int = 64 * 1024) -> None:
        self.codec = codec or Codec()
        self.counters = FrameCounters()
        self._buf = bytearray()
        self._max_buffer = max_buffer

    def feed(self, data: bytes) -> list[Any]:
        """Add ``data`` to the stream and return the decoded messages it completes."""
        self.counters.rx_bytes += len(data)
        self._buf += data
        out: list[Any] = []
        buf = self._buf
        pos = 0
        n = len(buf)
        while True:
            start = buf.find(STX_V2, pos)
            if start < 0:
                self.counters.dropped_bytes += n - pos
                pos = n
                break
            self.counters.dropped_bytes += start - pos
            pos = start
            if n - pos < HEADER_LEN:
                break
            payload_len = buf[pos + 1]
            incompat = buf[pos + 2]
            sig_len = SIGNATURE_LEN if incompat & IFLAG_SIGNED else 0
            frame_len = HEADER_LEN + payload_len + CRC_LEN + sig_len
            if incompat & ~IFLAG_SIGNED:
                # Unknown incompatibility flag: the spec says drop the frame; resync.
                self._reject(pos, "unknown")
                pos += 1
                continue
            msg_id = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
            crc_extra = self.codec.crc_extra(msg_id)
            if crc_extra is None:
                self._reject(pos, "unknown")
                pos += 1
                continue
            if n - pos < frame_len:
                # Incomplete. If a complete valid frame starts inside the bytes this one
                # claims, this one is a truncated frame (or noise): drop it now rather than
                # hold the valid frame hostage until more bytes arrive.
                if self._valid_frame_after(buf, pos + 1, n):
                    self.counters.truncated += 1
                    self.counters.dropped_bytes += 1
                    pos += 1
                    continue
                break
            if not self._crc_ok(buf, pos, payload_len, crc_extra):
                self._reject(pos, "crc")
                pos += 1
                continue
            frame = bytes(buf[pos : pos + frame_len])
            pos += frame_len
            try:
                msg = self.codec.decode(frame)
            except self.codec.module.MAVError:  # CRC was good: a bad or missing signature
                if sig_len:
                    self.counters.bad_signature += 1
                else:
                    self.counters.unsigned_refused += 1
                continue
            self.counters.rx_frames += 1
            out.append(msg)
        del buf[:pos]
        if len(buf) > self._max_buffer:
            # Cannot happen with valid framing (frames are < 300 bytes); guard memory anyway.
            self.counters.dropped_bytes += len(buf)
            buf.clear()
        return out

    @staticmethod
    def _crc_ok(buf: bytearray, pos: int, payload_len: int, crc_extra: int) -> bool:
        body_end = pos + HEADER_LEN + payload_len
        crc = x25crc(bytes(buf[pos + 1 : body_end]) + bytes([crc_extra])).crc
        return crc == (buf[body_end] | (buf[body_end + 1] << 8))

    def _valid_frame_after(self, buf: bytearray, start: int, n: int) -> bool:
        pos = buf.find(STX_V2, start)
        while 0 <= pos <= n - HEADER_LEN:
            payload_len = buf[pos + 1]
            sig_len = SIGNATURE_LEN if buf[pos + 2] & IFLAG_SIGNED else 0
            frame_len = HEADER_LEN + payload_len + CRC_LEN + sig_len
            msg_id = buf[pos + 7] | (buf[pos + 8] << 8) | (buf[pos + 9] << 16)
            crc_extra = self.codec.crc_extra(msg_id)
            if (
                crc_extra is not None
                and n - pos >= frame_len
                and self._crc_ok(buf, pos, payload_len, crc_extra)
            ):
                return True
            pos = buf.find(STX_V2, pos + 1)
        return False

    def _reject(self, pos: int, why: str) -> None:
        if why == "crc":
            self.counters.bad_crc += 1
        else:
            self.counters.unknown_id += 1
        self.counters.dropped_bytes += 1
