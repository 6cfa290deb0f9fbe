"""``veg demo``: the main job, at the stage the project has reached.

FOUNDATION STAGE. The simulator and the firmware do not exist yet (issues 3 and 4), so this
demo runs the most real thing there is: the companion's three components (nav/mission 191,
VIO 197, vision 100) as sans-I/O heartbeat components, driven on the wall clock by the
runtime over two real links: a UDP endpoint for a ground station (MAVProxy or QGroundControl
on this machine can watch it) and a loopback TCP link to an observer that also sends the
companion a stream with corrupted and truncated frames. It prints what crossed each link.
No vehicle flies in this demo; it says so in its output.
"""

from __future__ import annotations

import socket
from collections import Counter

from rich.console import Console

from companion.bench.results import print_table
from companion.link import dialect
from companion.link.framing import Codec
from companion.link.link import MavLink
from companion.runtime.component import WallClock
from companion.runtime.heartbeat import Heartbeat
from companion.runtime.runner import Runner

COMPANION_COMPONENTS = {"nav/mission": 191, "vio": 197, "vision": 100}


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def run(duration_s: float = 3.0, gcs: str = "udpout:127.0.0.1:14550") -> int:
    """Run the foundation-stage link demo and print its summary; return an exit code."""
    console = Console()
    console.rule("[bold]Veg demo — foundation stage (link layer only, no vehicle yet)")
    console.print(
        "The simulator and firmware are not built yet, so nothing flies. Running the\n"
        f"companion's components for {duration_s:.0f} s over real links: GCS [cyan]{gcs}[/], "
        "and a loopback TCP link to an observer that injects corrupted frames."
    )
    mav = dialect.load()
    port = _free_tcp_port()
    gcs_link = MavLink(gcs)
    companion_side = MavLink(f"tcpin:127.0.0.1:{port}")
    observer = MavLink(f"tcp:127.0.0.1:{port}", Codec(255, 190))
    components = [Heartbeat(1, comp_id) for comp_id in COMPANION_COMPONENTS.values()]
    clock = WallClock()
    runner = Runner(clock, [gcs_link, companion_side], components)
    seen: Counter[tuple[str, int]] = Counter()
    obs_codec = Codec(255, 190)
    sent_good = sent_bad = 0
    next_obs_s = 0.0
    received_by_companion = 0
    while clock.now_s() < duration_s:
        received_by_companion += len(runner.tick())
        for msg in observer.receive():
            seen[(msg.get_type(), msg.get_srcComponent())] += 1
        if clock.now_s() >= next_obs_s:
            frame = obs_codec.pack(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3))
            observer.transport.write(frame)
            sent_good += 1
            bad = bytearray(obs_codec.pack(mav.MAVLink_heartbeat_message(6, 8, 0, 0, 4, 3)))
            bad[-3] ^= 0xA5
            observer.transport.write(bytes(bad) + frame[:7])  # corrupted, then truncated
            sent_bad += 2
            next_obs_s += 0.1
        clock.sleep_until(clock.now_s() + 0.005)
    for _ in range(20):  # let the last frames land
        received_by_companion += len(runner.tick())
    print_table(
        "What the observer decoded from the companion",
        ["message", "component", "count"],
        [[t, c, n] for (t, c), n in sorted(seen.items())],
        console,
    )
    rows = []
    for link in (gcs_link, companion_side):
        s = link.stats()
        rows.append([s.name, s.tx_msgs, s.rx_msgs, s.bad_crc + s.unknown_id, s.dropped_bytes])
    print_table(
        "Companion link counters",
        ["link", "tx msgs", "rx msgs", "rejected frames", "dropped bytes"],
        rows,
        console,
    )
    hb_ok = all(seen[("HEARTBEAT", c)] >= int(duration_s) for c in COMPANION_COMPONENTS.values())
    console.print(
        f"observer sent {sent_good} valid and {sent_bad} damaged frames; the companion decoded "
        f"{received_by_companion} and rejected {companion_side.stats().bad_crc} "
        f"(+{companion_side.stats().unknown_id + companion_side.scanner.counters.truncated} "
        "truncated/unknown)."
    )
    console.print(
        "[green]heartbeats from all three components arrived at 1 Hz[/]"
        if hb_ok
        else "[red]some component heartbeats are missing[/]"
    )
    for link in (gcs_link, companion_side, observer):
        link.close()
    return 0 if hb_ok else 1
