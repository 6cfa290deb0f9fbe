"""The demo's MAVLink network: the companion's router between the FC's UART, the companion's
components and the ground station, as on the vehicle (DESIGN.md §3).

On the Pi the router (companion.link.router) joins the FC link, the GCS links and the local
components. In the demo the FC is the lockstep simulation's UART, so the router's FC link
is an in-process transport whose far end this bridge feeds with what the FC sends and
drains into the FC's receive buffer; the components (executor, FDI, VIO, the mission
server, the simulator's companion heartbeat) keep their in-process interface to the
simulation (``Lockstep.send``, ``Lockstep.messages``), but that interface is now the far end
of the router's "companion" link: every byte between them and the FC, and between the GCS
and either, is routed by the MAVLink rules (a GCS command reaches the FC; the FC's
telemetry reaches the GCS and the components; a message for an unknown target is dropped
and counted). The vision component's reports go to the GCS link only (on the vehicle it is
a process of its own on its own UDP port; broadcast to the FC, they would only load its
UART).
"""

from __future__ import annotations

from typing import Any

from companion.link.framing import Codec, FrameScanner
from companion.link.link import MavLink
from companion.link.router import Router
from companion.link.transports import Transport, inproc_pair

FC_IDS = (1, 1)


class DemoRouterBridge:
    """A lockstep UART bridge (``Lockstep.uart_bridge``) through a :class:`Router`."""

    def __init__(self, gcs: Transport) -> None:
        self.router = Router(local_ids=[])
        fc_near, self._fc_far = inproc_pair("demo-fc")
        comp_near, self._comp_far = inproc_pair("demo-companion")
        self.router.add_link("fc", MavLink(fc_near))
        self.router.add_link("companion", MavLink(comp_near))
        self._gcs = MavLink(gcs)
        self.router.add_link("gcs", self._gcs)
        # the FC's place is known before it first speaks (a static route, like
        # mavlink-router's): the companion's first commands must not be dropped
        self.router.add_route(FC_IDS, "fc")
        self._scanner = FrameScanner(Codec())

    def to_fc(self, data: bytes) -> bytes:
        """What the components sent the FC this step in; what the router delivers to the
        FC's UART out (theirs and the GCS's, routed)."""
        if data:
            self._comp_far.write(data)
        self.router.tick()  # its local deliveries: none here (the components are a link)
        return self._fc_far.read()

    def from_fc(self, data: bytes) -> list[Any]:
        """What the FC's UART sent this step in; the messages the router delivers to the
        components out (the FC's, and the GCS's for them)."""
        if data:
            self._fc_far.write(data)
        self.router.tick()
        return self._scanner.feed(self._comp_far.read())

    def gcs_write(self, frame: bytes) -> None:
        """A component's report (one packed frame) for the ground station only (vision);
        counted in the GCS link's tx counters like the routed frames."""
        self._gcs.send_frame(frame)

    def stats(self) -> dict[str, dict]:
        """Per-link counters (companion.link.router.Router.stats)."""
        return self.router.stats()
