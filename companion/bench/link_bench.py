"""``veg bench link``: throughput and latency of the link layer over each transport.

Measures, in one run and one process, how many MAVLink 2 frames per second the link layer
(pack → transport → resynchronising scanner → pymavlink decode) moves, and the one-way
latency of a single frame, for: the codec alone (no transport), an in-process pair, UDP and
TCP over loopback, and a pty pair opened as a serial port. This is the cost floor that the
router (issue 5) adds to; it is not a network benchmark.
"""

from __future__ import annotations

import os
import socket
import time
import tty
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass

import numpy as np

from companion.bench.results import print_provenance, print_table, write_result
from companion.link.framing import Codec, FrameScanner
from companion.link.link import MavLink
from companion.link.transports import Transport, inproc_pair

BATCH = 16  # frames written before draining (keeps pty and socket buffers from filling)


@dataclass
class Pair:
    """A sender and a receiver link, plus how to close them."""

    tx: MavLink
    rx: MavLink
    close: Callable[[], None]


class _PtyMaster(Transport):
    """The master side of a pty, as a transport (the serial port is the slave side)."""

    def __init__(self, fd: int) -> None:
        from companion.link.transports import Endpoint

        super().__init__(Endpoint("serial", "pty-master"))
        self.fd = fd
        os.set_blocking(fd, False)

    def read(self) -> bytes:
        try:
            return os.read(self.fd, 65536)
        except BlockingIOError:
            return b""

    def write(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.fd, view)
            except BlockingIOError:
                time.sleep(0)
                continue
            view = view[n:]

    @property
    def connected(self) -> bool:
        return True


def _free_port(kind: int) -> int:
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@contextmanager
def _pair(kind: str) -> Iterator[Pair]:
    tx_codec = Codec(1, 1)
    if kind == "inproc":
        a, b = inproc_pair("bench")
        pair = Pair(MavLink(a, tx_codec), MavLink(b), lambda: None)
    elif kind == "udp":
        port = _free_port(socket.SOCK_DGRAM)
        rx = MavLink(f"udpin:127.0.0.1:{port}")
        tx = MavLink(f"udpout:127.0.0.1:{port}", tx_codec)
        pair = Pair(tx, rx, lambda: (tx.close(), rx.close()))
    elif kind == "tcp":
        port = _free_port(socket.SOCK_STREAM)
        rx = MavLink(f"tcpin:127.0.0.1:{port}")
        tx = MavLink(f"tcp:127.0.0.1:{port}", tx_codec)
        rx.receive()  # accept
        pair = Pair(tx, rx, lambda: (tx.close(), rx.close()))
    elif kind == "serial-pty":
        master, slave = os.openpty()
        tty.setraw(master)
        rx = MavLink(f"{os.ttyname(slave)},500000")
        tx = MavLink(_PtyMaster(master), tx_codec)

        def close() -> None:
            rx.close()
            os.close(master)
            os.close(slave)

        pair = Pair(tx, rx, close)
    else:  # pragma: no cover - fixed list below
        raise ValueError(kind)
    try:
        yield pair
    finally:
        pair.close()


def _imu(mav, i: int):
    return mav.MAVLink_highres_imu_message(
        i, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0.2, 0.0, 0.4, 1013.0, 0.0, -10.0, 25.0, 0x1FF, 0
    )


def _drain(rx: MavLink, want: int, timeout_s: float = 5.0) -> int:
    got = 0
    t_end = time.perf_counter() + timeout_s
    while got < want and time.perf_counter() < t_end:
        got += len(rx.receive())
    return got


def _measure(pair: Pair, mav, n_msgs: int, n_latency: int) -> dict[str, float]:
    msgs = [_imu(mav, i) for i in range(BATCH)]
    received = 0
    t0 = time.perf_counter()
    for _ in range(n_msgs // BATCH):
        for m in msgs:
            pair.tx.send(m)
        received += _drain(pair.rx, BATCH)
    elapsed = time.perf_counter() - t0
    lat_us = []
    for i in range(n_latency):
        t_send = time.perf_counter()
        pair.tx.send(msgs[i % BATCH])
        if _drain(pair.rx, 1, 1.0) == 1:
            lat_us.append((time.perf_counter() - t_send) * 1e6)
    sent = (n_msgs // BATCH) * BATCH
    return {
        "msgs_per_s": received / elapsed,
        "loss_frac": 1.0 - received / sent,
        "latency_us_p50": float(np.percentile(lat_us, 50)) if lat_us else float("nan"),
        "latency_us_p99": float(np.percentile(lat_us, 99)) if lat_us else float("nan"),
    }


def _codec_only(mav, n_msgs: int) -> dict[str, float]:
    codec, scanner = Codec(1, 1), FrameScanner()
    msgs = [_imu(mav, i) for i in range(BATCH)]
    received = 0
    t0 = time.perf_counter()
    for _ in range(n_msgs // BATCH):
        received += len(scanner.feed(b"".join(codec.pack(m) for m in msgs)))
    elapsed = time.perf_counter() - t0
    return {
        "msgs_per_s": received / elapsed,
        "loss_frac": 0.0,
        "latency_us_p50": elapsed / received * 1e6,
        "latency_us_p99": float("nan"),
    }


TRANSPORTS = ("inproc", "udp", "tcp", "serial-pty")


def run(quick: bool = False, seed: int = 0) -> dict[str, float]:
    """Run the benchmark, print its table, write ``results/bench/link.json``."""
    from companion.link import dialect

    mav = dialect.load()
    n_msgs, n_latency = (2_000, 200) if quick else (20_000, 2_000)
    rows = {"codec-only": _codec_only(mav, n_msgs)}
    for kind in TRANSPORTS:
        with _pair(kind) as pair:
            rows[kind] = _measure(pair, mav, n_msgs, n_latency)
    metrics: dict[str, float] = {}
    for kind, r in rows.items():
        key = kind.replace("-", "_")
        for name, value in r.items():
            metrics[f"{key}_{name}"] = value
    metrics["frames_per_transport"] = float(n_msgs)
    print_table(
        "veg bench link: HIGHRES_IMU frames (pack → transport → scan → decode), one process",
        ["transport", "msgs/s", "loss", "latency p50 [µs]", "latency p99 [µs]"],
        [
            [k, r["msgs_per_s"], r["loss_frac"], r["latency_us_p50"], r["latency_us_p99"]]
            for k, r in rows.items()
        ],
    )
    path = write_result("link", metrics, seed)
    print_provenance(seed, path)
    return metrics
