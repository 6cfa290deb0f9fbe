"""A MAVLink link: one transport, a resynchronising frame scanner and per-link counters."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from companion.link import signing
from companion.link.framing import Codec, FrameScanner
from companion.link.transports import Endpoint, Transport, open_transport


@dataclass
class LinkStats:
    """Counters of one link, as shown by the CLI and written to logs."""

    name: str
    rx_msgs: int
    tx_msgs: int
    rx_bytes: int
    tx_bytes: int
    bad_crc: int
    unknown_id: int
    bad_signature: int
    unsigned_refused: int
    signed: bool
    dropped_bytes: int
    tx_dropped_bytes: int
    reconnects: int
    connected: bool


class MavLink:
    """Sends and receives MAVLink 2 messages over a :class:`Transport`.

    Parameters
    ----------
    transport
        An open transport, or a connection string to open.
    codec
        Codec used to decode frames (and to pack messages given to :meth:`send`).
    signer
        Sign every frame sent and refuse unsigned or wrongly signed frames received
        (MAVLink 2 signing, :mod:`companion.link.signing`).
    strip_signatures
        Send frames without their signature (a link that stays unsigned, like the FC's).
    """

    def __init__(self, transport: Transport | str | Endpoint, codec: Codec | None = None,
                 signer: signing.Signer | None = None, strip_signatures: bool = False) -> None:
        self.transport = (
            transport if isinstance(transport, Transport) else open_transport(transport)
        )
        self.codec = codec or Codec()
        self.signer = signer
        self.strip_signatures = strip_signatures
        if signer is not None:
            signer.configure(self.codec.mav)
        self.scanner = FrameScanner(self.codec)
        self.tx_msgs = 0
        self.tx_bytes = 0

    @property
    def name(self) -> str:
        """Connection string of the transport."""
        return self.transport.name

    def receive(self) -> list[Any]:
        """Messages that arrived since the last call (never blocks)."""
        data = self.transport.read()
        return self.scanner.feed(data) if data else []

    def send(self, msg: Any) -> None:
        """Pack ``msg`` with this link's codec and send it."""
        self.send_frame(self.codec.pack(msg))

    def send_frame(self, frame: bytes) -> None:
        """Send an already packed frame (e.g. one being forwarded unchanged)."""
        if self.signer is not None or (self.strip_signatures and signing.is_signed(frame)):
            crc_extra = self.codec.crc_extra(frame[7] | frame[8] << 8 | frame[9] << 16)
            if crc_extra is not None:  # always known: the frame was decoded by this dialect
                frame = (self.signer.sign(frame, crc_extra) if self.signer is not None
                         else signing.strip(frame, crc_extra))
        self.tx_msgs += 1
        self.tx_bytes += len(frame)
        self.transport.write(frame)

    def stats(self) -> LinkStats:
        """A snapshot of this link's counters."""
        c = self.scanner.counters
        return LinkStats(
            name=self.name,
            rx_msgs=c.rx_frames,
            tx_msgs=self.tx_msgs,
            rx_bytes=c.rx_bytes,
            tx_bytes=self.tx_bytes,
            bad_crc=c.bad_crc,
            unknown_id=c.unknown_id,
            bad_signature=c.bad_signature,
            unsigned_refused=c.unsigned_refused,
            signed=self.signer is not None,
            dropped_bytes=c.dropped_bytes,
            tx_dropped_bytes=self.transport.tx_dropped_bytes,
            reconnects=self.transport.reconnects,
            connected=self.transport.connected,
        )

    def close(self) -> None:
        """Close the transport."""
        self.transport.close()
