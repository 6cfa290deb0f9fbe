"""Byte transports behind MAVLink links: serial, UDP in/out, TCP client/server, in-process.

Transports move bytes and nothing else; framing and decoding live in
:mod:`companion.link.framing`. All of them are non-blocking: :meth:`Transport.read` returns
``b""`` when nothing is waiting and :meth:`Transport.write` never blocks (bytes that cannot be
sent right now are queued up to a bound, then dropped and counted). A transport whose peer
disappears keeps trying to come back (TCP reconnects, serial reopens) so a link survives a
peer restart.

Connection strings are those of pymavlink and MAVProxy (``udpin:0.0.0.0:14550``,
``udpout:127.0.0.1:14550``, ``tcp:127.0.0.1:5760``, ``tcpin:0.0.0.0:5760``,
``/dev/ttyUSB0,500000``), MAVSDK's URL forms (``udpin://0.0.0.0:14540``,
``serial:///dev/ttyUSB0:57600``) and ``inproc:NAME`` for a link inside one process.
"""

from __future__ import annotations

import contextlib
import errno
import os
import re
import socket
import time
from abc import ABC, abstractmethod
from collections import deque
from dataclasses import dataclass

from companion.errors import ConnectionStringError, EndpointInUseError, VegError

ACCEPTED_FORMS = (
    "udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT (= udpin), tcp:HOST:PORT, "
    "tcpin:HOST:PORT, /dev/DEVICE[,BAUD] (any absolute device path), serial:DEVICE[:BAUD], "
    "inproc:NAME "
    "(MAVSDK's scheme:// forms are accepted too)"
)
DEFAULT_BAUD = 115200  # pymavlink's default; the Veg FC link runs at 500000
MAX_TX_QUEUE_BYTES = 256 * 1024
RECONNECT_INTERVAL_S = 0.5
UDP_MAX_DATAGRAM = 65535


@dataclass(frozen=True)
class Endpoint:
    """A parsed connection string."""

    kind: str  # udpin | udpout | tcp | tcpin | serial | inproc
    text: str
    host: str = ""
    port: int = 0
    device: str = ""
    baud: int = DEFAULT_BAUD


_HOST_PORT = re.compile(r"^(?P<host>[^:]*):(?P<port>\d{1,5})$")


def parse_endpoint(text: str) -> Endpoint:
    """Parse a MAVLink connection string.

    Parameters
    ----------
    text
        e.g. ``udpin:0.0.0.0:14550``, ``tcp:127.0.0.1:5760``, ``/dev/serial0,500000``.

    Raises
    ------
    ConnectionStringError
        When the string is not one of the accepted forms; the message lists them.
    """
    s = text.strip()
    # MAVSDK style: udpin://0.0.0.0:14540, tcp://host:port, serial:///dev/ttyUSB0:57600
    m = re.match(r"^(udpin|udpout|udp|tcp|tcpin|serial)://(.*)$", s)
    if m:
        scheme, rest = m.groups()
        s = f"{scheme}:{rest}"
    if s.startswith("/") or re.match(r"^COM\d+(,\d+)?$", s):
        device, _, baud = s.partition(",")
        return Endpoint("serial", text, device=device, baud=_baud(baud, text))
    kind, sep, rest = s.partition(":")
    if not sep:
        raise _bad(text)
    if kind == "serial":
        device, _, baud = rest.rpartition(":") if re.search(r":\d+$", rest) else (rest, "", "")
        if not device:
            raise _bad(text)
        return Endpoint("serial", text, device=device, baud=_baud(baud, text))
    if kind == "inproc":
        if not re.match(r"^[A-Za-z0-9_.-]+$", rest):
            raise _bad(text)
        return Endpoint("inproc", text, device=rest)
    if kind == "udp":
        kind = "udpin"
    if kind not in ("udpin", "udpout", "tcp", "tcpin"):
        raise _bad(text)
    hp = _HOST_PORT.match(rest)
    if not hp:
        raise _bad(text)
    port = int(hp.group("port"))
    if not 0 < port < 65536:
        raise ConnectionStringError(f"{text!r}: port {port} is out of range 1-65535")
    host = hp.group("host") or ("0.0.0.0" if kind in ("udpin", "tcpin") else "127.0.0.1")
    return Endpoint(kind, text, host=host, port=port)


def _baud(baud: str, text: str) -> int:
    if not baud:
        return DEFAULT_BAUD
    if not baud.isdigit() or int(baud) <= 0:
        raise ConnectionStringError(f"{text!r}: baud rate {baud!r} is not a positive integer")
    return int(baud)


def _bad(text: str) -> ConnectionStringError:
    return ConnectionStringError(
        f"unknown connection string {text!r}; accepted forms: {ACCEPTED_FORMS}"
    )


class Transport(ABC):
    """A non-blocking byte pipe to one or more peers."""

    def __init__(self, endpoint: Endpoint) -> None:
        self.endpoint = endpoint
        self.reconnects = 0
        self.tx_dropped_bytes = 0

    @property
    def name(self) -> str:
        """The connection string this transport was opened with."""
        return self.endpoint.text

    @abstractmethod
    def read(self) -> bytes:
        """Return the bytes that have arrived (``b""`` if none); never blocks."""

    @abstractmethod
    def write(self, data: bytes) -> None:
        """Queue ``data`` for the peer(s); never blocks; drops and counts when no peer."""

    @property
    @abstractmethod
    def connected(self) -> bool:
        """True when bytes written now can reach a peer."""

    def fileno(self) -> int | None:
        """A selectable descriptor for readiness waits, or None."""
        return None

    def close(self) -> None:  # noqa: B027 - optional hook
        """Release the transport's resources."""


def _bind_error(endpoint: Endpoint, err: OSError) -> VegError:
    if err.errno == errno.EADDRINUSE:
        return EndpointInUseError(
            f"{endpoint.text}: port {endpoint.port} is already in use; stop the other program "
            f"or choose another port (accepted forms: {ACCEPTED_FORMS})"
        )
    return VegError(f"{endpoint.text}: cannot bind {endpoint.host}:{endpoint.port}: {err.strerror}")


class UdpTransport(Transport):
    """UDP: ``udpin`` binds and answers the peers it hears from; ``udpout`` sends to one address.

    Like MAVProxy, a ``udpin`` link replies to every address it has received from, so a
    ground station that sends first is answered.
    """

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.peers: list[tuple[str, int]] = []
        if endpoint.kind == "udpin":
            try:
                self.sock.bind((endpoint.host, endpoint.port))
            except OSError as err:
                self.sock.close()
                raise _bind_error(endpoint, err) from None
        else:
            self.peers.append((socket.gethostbyname(endpoint.host), endpoint.port))

    def read(self) -> bytes:
        chunks = []
        while True:
            try:
                data, addr = self.sock.recvfrom(UDP_MAX_DATAGRAM)
            except (BlockingIOError, InterruptedError):
                break
            except ConnectionRefusedError:
                # ICMP port unreachable from a udpout peer that is not up yet.
                continue
            if self.endpoint.kind == "udpin" and addr not in self.peers:
                self.peers.append(addr)
            chunks.append(data)
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        if not self.peers:
            self.tx_dropped_bytes += len(data)
            return
        for peer in self.peers:
            try:
                self.sock.sendto(data, peer)
            except (BlockingIOError, ConnectionRefusedError, OSError):
                self.tx_dropped_bytes += len(data)

    @property
    def connected(self) -> bool:
        return bool(self.peers)

    def fileno(self) -> int | None:
        return self.sock.fileno()

    def close(self) -> None:
        self.sock.close()


class _StreamQueue:
    """Bounded outgoing byte queue for stream sockets (partial writes, slow peers)."""

    def __init__(self, limit: int = MAX_TX_QUEUE_BYTES) -> None:
        self.buf = bytearray()
        self.limit = limit

    def push(self, data: bytes) -> int:
        """Queue ``data``; return the number of bytes dropped because the queue is full."""
        if len(self.buf) + len(data) > self.limit:
            return len(data)
        self.buf += data
        return 0

    def flush(self, sock: socket.socket) -> bool:
        """Send what the socket takes now; False when the peer is gone."""
        while self.buf:
            try:
                sent = sock.send(self.buf)
            except (BlockingIOError, InterruptedError):
                return True
            except OSError:
                return False
            del self.buf[:sent]
        return True


def _recv_all(sock: socket.socket) -> tuple[bytes, bool]:
    """Everything a non-blocking stream socket holds now, and whether the peer is still there."""
    chunks = []
    while True:
        try:
            data = sock.recv(65536)
        except (BlockingIOError, InterruptedError):
            return b"".join(chunks), True
        except OSError:
            return b"".join(chunks), False
        if not data:  # orderly shutdown by the peer
            return b"".join(chunks), False
        chunks.append(data)


class TcpClientTransport(Transport):
    """TCP client (``tcp:HOST:PORT``) that reconnects when the server goes away and returns."""

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self.sock: socket.socket | None = None
        self.queue = _StreamQueue()
        self._is_up = False
        self._next_try_s = 0.0
        self._ever_connected = False
        self._connect()

    def _connect(self) -> None:
        now = time.monotonic()
        if now < self._next_try_s:
            return
        self._next_try_s = now + RECONNECT_INTERVAL_S
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        sock.settimeout(0.2)
        try:
            sock.connect((self.endpoint.host, self.endpoint.port))
        except OSError:
            sock.close()
            return
        sock.setblocking(False)
        self.sock = sock
        self._is_up = True
        if self._ever_connected:
            self.reconnects += 1
        self._ever_connected = True

    def _drop(self) -> None:
        if self.sock is not None:
            self.sock.close()
        self.sock = None
        self._is_up = False
        self.queue.buf.clear()

    def read(self) -> bytes:
        if not self._is_up:
            self._connect()
            if not self._is_up:
                return b""
        assert self.sock is not None
        data, alive = _recv_all(self.sock)
        if not alive:
            self._drop()
        return data

    def write(self, data: bytes) -> None:
        if not self._is_up:
            self._connect()
        if not self._is_up or self.sock is None:
            self.tx_dropped_bytes += len(data)
            return
        self.tx_dropped_bytes += self.queue.push(data)
        if not self.queue.flush(self.sock):
            self._drop()

    @property
    def connected(self) -> bool:
        return self._is_up

    def fileno(self) -> int | None:
        return self.sock.fileno() if self.sock is not None else None

    def close(self) -> None:
        self._drop()


class TcpServerTransport(Transport):
    """TCP server (``tcpin:HOST:PORT``): accepts any number of clients, writes go to all."""

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        # SO_REUSEADDR lets us rebind over TIME_WAIT; a live listener still makes bind fail.
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            self.listener.bind((endpoint.host, endpoint.port))
        except OSError as err:
            self.listener.close()
            raise _bind_error(endpoint, err) from None
        self.listener.listen(8)
        self.listener.setblocking(False)
        self.clients: list[tuple[socket.socket, _StreamQueue]] = []
        self.accepted = 0

    @property
    def port(self) -> int:
        """The bound port (useful when the connection string asked for port 0)."""
        return self.listener.getsockname()[1]

    def _accept(self) -> None:
        while True:
            try:
                sock, _ = self.listener.accept()
            except (BlockingIOError, InterruptedError):
                return
            sock.setblocking(False)
            sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.clients.append((sock, _StreamQueue()))
            if self.accepted:
                self.reconnects += 1
            self.accepted += 1

    def read(self) -> bytes:
        self._accept()
        chunks = []
        alive = []
        for sock, queue in self.clients:
            data, keep = _recv_all(sock)
            chunks.append(data)
            if keep:
                alive.append((sock, queue))
            else:
                sock.close()
        self.clients = alive
        return b"".join(chunks)

    def write(self, data: bytes) -> None:
        self._accept()
        if not self.clients:
            self.tx_dropped_bytes += len(data)
            return
        alive = []
        for sock, queue in self.clients:
            self.tx_dropped_bytes += queue.push(data)
            if queue.flush(sock):
                alive.append((sock, queue))
            else:
                sock.close()
        self.clients = alive

    @property
    def connected(self) -> bool:
        return bool(self.clients)

    def fileno(self) -> int | None:
        return self.listener.fileno()

    def close(self) -> None:
        for sock, _ in self.clients:
            sock.close()
        self.clients = []
        self.listener.close()


class SerialTransport(Transport):
    """Serial port via pyserial (``/dev/serial0,500000``); reopens when the device returns."""

    def __init__(self, endpoint: Endpoint) -> None:
        super().__init__(endpoint)
        self.port = None
        self._next_try_s = 0.0
        self._ever_open = False
        if not os.path.exists(endpoint.device):
            raise VegError(f"{endpoint.text}: serial device {endpoint.device} does not exist")
        self._open()

    def _open(self) -> None:
        import serial  # pyserial

        now = time.monotonic()
        if now < self._next_try_s:
            return
        self._next_try_s = now + RECONNECT_INTERVAL_S
        try:
            self.port = serial.Serial(
                self.endpoint.device, self.endpoint.baud, timeout=0, write_timeout=0
            )
        except (serial.SerialException, OSError):
            self.port = None
            return
        if self._ever_open:
            self.reconnects += 1
        self._ever_open = True

    def _lost(self) -> None:
        if self.port is not None:
            with contextlib.suppress(OSError):
                self.port.close()
        self.port = None

    def read(self) -> bytes:
        if self.port is None:
            self._open()
            if self.port is None:
                return b""
        try:
            waiting = self.port.in_waiting
            return self.port.read(waiting) if waiting else b""
        except OSError:
            self._lost()
            return b""

    def write(self, data: bytes) -> None:
        import serial

        if self.port is None:
            self._open()
        if self.port is None:
            self.tx_dropped_bytes += len(data)
            return
        try:
            self.port.write(data)
        except serial.SerialTimeoutException:
            self.tx_dropped_bytes += len(data)
        except (serial.SerialException, OSError):
            self.tx_dropped_bytes += len(data)
            self._lost()

    @property
    def connected(self) -> bool:
        return self.port is not None

    def fileno(self) -> int | None:
        return self.port.fileno() if self.port is not None else None

    def close(self) -> None:
        self._lost()


class InProcessTransport(Transport):
    """One end of an in-process byte pipe (see :func:`inproc_pair`)."""

    def __init__(self, endpoint: Endpoint, rx: deque[bytes], tx: deque[bytes]) -> None:
        super().__init__(endpoint)
        self._rx = rx
        self._tx = tx
        self.max_queue_bytes = MAX_TX_QUEUE_BYTES
        self._closed = False

    def read(self) -> bytes:
        if not self._rx:
            return b""
        data = b"".join(self._rx)
        self._rx.clear()
        return data

    def write(self, data: bytes) -> None:
        if self._closed or sum(map(len, self._tx)) + len(data) > self.max_queue_bytes:
            self.tx_dropped_bytes += len(data)
            return
        self._tx.append(bytes(data))

    @property
    def connected(self) -> bool:
        return not self._closed

    def close(self) -> None:
        self._closed = True


_INPROC_ENDS: dict[str, InProcessTransport] = {}


def inproc_pair(name: str = "pair") -> tuple[InProcessTransport, InProcessTransport]:
    """Two connected in-process transports: bytes written to one are read from the other."""
    a_to_b: deque[bytes] = deque()
    b_to_a: deque[bytes] = deque()
    a = InProcessTransport(Endpoint("inproc", f"inproc:{name}", device=name), b_to_a, a_to_b)
    b = InProcessTransport(Endpoint("inproc", f"inproc:{name}", device=name), a_to_b, b_to_a)
    return a, b


def register_inproc(name: str) -> InProcessTransport:
    """Create an in-process pair, keep one end for :func:`open_transport` and return the other."""
    if name in _INPROC_ENDS:
        raise VegError(f"inproc:{name} is already registered in this process")
    mine, theirs = inproc_pair(name)
    _INPROC_ENDS[name] = theirs
    return mine


def open_transport(spec: str | Endpoint) -> Transport:
    """Open the transport a connection string names.

    Raises
    ------
    ConnectionStringError
        Unknown form.
    EndpointInUseError
        The local port is taken.
    VegError
        Any other reason the endpoint cannot be opened (named in the message).
    """
    endpoint = parse_endpoint(spec) if isinstance(spec, str) else spec
    if endpoint.kind in ("udpin", "udpout"):
        return UdpTransport(endpoint)
    if endpoint.kind == "tcp":
        return TcpClientTransport(endpoint)
    if endpoint.kind == "tcpin":
        return TcpServerTransport(endpoint)
    if endpoint.kind == "serial":
        return SerialTransport(endpoint)
    if endpoint.kind == "inproc":
        try:
            return _INPROC_ENDS.pop(endpoint.device)
        except KeyError:
            raise VegError(
                f"{endpoint.text}: no in-process link named {endpoint.device!r} in this process"
            ) from None
    raise _bad(endpoint.text)  # pragma: no cover - parse_endpoint guarantees the kinds
