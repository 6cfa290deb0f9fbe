"""MAVLink 2 message signing on ground-station links (https://mavlink.io/en/guide/message_signing.html).

A signed link refuses every frame that is unsigned or wrongly signed (except RADIO_STATUS,
which radios inject unsigned; ArduPilot allows it too) and signs every frame it sends. The
router forwards frames unchanged otherwise, so signing happens at the edge: a frame from the
(unsigned) FC link is signed on its way out of a signed GCS link, and a signed frame from a
GCS loses its signature on its way to the FC link, which stays unsigned.

Signature (spec): ``link_id (1) | timestamp (6, 10 us units since 2015-01-01 UTC) |
sha256(secret_key + header + payload + crc + link_id + timestamp)[:6]``; setting the
"signed" incompatibility flag changes the header, so the CRC is computed again.

Key files: 32 raw bytes, or 64 hex digits, or one line of passphrase, hashed with SHA-256
as MAVProxy's ``signing setup <passphrase>`` does, so the same passphrase works in both.
"""

from __future__ import annotations

import hashlib
import re
import struct
import time
from collections.abc import Callable
from pathlib import Path

from pymavlink.generator.mavcrc import x25crc

from companion.errors import VegError

HEADER_LEN = 10
CRC_LEN = 2
SIGNATURE_LEN = 13
IFLAG_SIGNED = 0x01
EPOCH_2015_S = 1420070400  # 2015-01-01T00:00:00Z
MSG_ID_RADIO_STATUS = 109
UNSIGNED_ALLOWED = frozenset({MSG_ID_RADIO_STATUS})


def load_key(path: str | Path) -> bytes:
    """Read a 32-byte signing key from ``path`` (raw, hex, or a passphrase line).

    Raises
    ------
    VegError
        When the file is missing or empty, naming the file.
    """
    p = Path(path)
    try:
        data = p.read_bytes()
    except OSError as e:
        raise VegError(f"signing key {p}: cannot read ({e.strerror})") from None
    if len(data) == 32:
        return data
    text = data.decode("utf-8", errors="replace").strip()
    if not text:
        raise VegError(f"signing key {p}: empty file (32 raw bytes, 64 hex digits or a "
                       "passphrase expected)")
    if re.fullmatch(r"[0-9a-fA-F]{64}", text):
        return bytes.fromhex(text)
    return hashlib.sha256(text.encode()).digest()


def is_signed(frame: bytes | bytearray) -> bool:
    """Does a MAVLink 2 frame carry a signature?"""
    return len(frame) > 2 and frame[0] == 0xFD and bool(frame[2] & IFLAG_SIGNED)


def _with_flags(frame: bytes | bytearray, incompat: int, crc_extra: int) -> bytearray:
    """Header + payload with new incompat flags and a recomputed CRC (no signature)."""
    plen = frame[1]
    body = bytearray(frame[: HEADER_LEN + plen])
    body[2] = incompat
    crc = x25crc(bytes(body[1:]))
    crc.accumulate(bytes([crc_extra]))
    return body + struct.pack("<H", crc.crc)


def strip(frame: bytes, crc_extra: int) -> bytes:
    """The same message without its signature (for links that stay unsigned)."""
    if not is_signed(frame):
        return frame
    return bytes(_with_flags(frame, frame[2] & ~IFLAG_SIGNED, crc_extra))


class Signer:
    """Signs outgoing frames of one link and configures its codec to verify incoming ones.

    Parameters
    ----------
    key
        The 32-byte secret key.
    link_id
        This link's id in the signature (one per link, so that streams are told apart).
    clock_s
        Wall clock [s since the Unix epoch]; the timestamp never goes backwards.
    """

    def __init__(self, key: bytes, link_id: int = 0,
                 clock_s: Callable[[], float] = time.time) -> None:
        if len(key) != 32:
            raise VegError(f"signing key: {len(key)} bytes, 32 expected")
        self.key = key
        self.link_id = link_id & 0xFF
        self._clock_s = clock_s
        self.timestamp = 0
        self.signed = 0

    def _next_timestamp(self) -> int:
        now = int((self._clock_s() - EPOCH_2015_S) * 1e5)
        self.timestamp = max(self.timestamp + 1, now)
        return self.timestamp

    def sign(self, frame: bytes, crc_extra: int) -> bytes:
        """``frame`` signed with this link's key (re-signed if it carried another signature)."""
        body = _with_flags(frame, frame[2] | IFLAG_SIGNED, crc_extra)
        body += struct.pack("<BQ", self.link_id, self._next_timestamp())[:7]
        self.signed += 1
        return bytes(body + hashlib.sha256(self.key + bytes(body)).digest()[:6])

    def configure(self, mav) -> None:
        """Make a pymavlink ``MAVLink`` object refuse unsigned and wrongly signed frames."""
        mav.signing.secret_key = self.key
        mav.signing.sign_outgoing = False  # outgoing frames are signed by :meth:`sign`
        mav.signing.allow_unsigned_callback = lambda _mav, msg_id: msg_id in UNSIGNED_ALLOWED
