"""A component's 1 Hz HEARTBEAT (DESIGN.md §4: every component sends one)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

from companion.link import dialect

HEARTBEAT_PERIOD_S = 1.0


class Heartbeat:
    """Emits HEARTBEAT every second for one (system, component).

    Parameters
    ----------
    system_id, component_id
        Ids of the component the heartbeat speaks for.
    mav_type
        ``MAV_TYPE`` (e.g. ``MAV_TYPE_ONBOARD_CONTROLLER`` for companion components).
    autopilot
        ``MAV_AUTOPILOT`` (``MAV_AUTOPILOT_INVALID`` for components that are not autopilots).
    """

    def __init__(
        self,
        system_id: int,
        component_id: int,
        mav_type: int | None = None,
        autopilot: int | None = None,
    ) -> None:
        mav = dialect.load()
        self.system_id = system_id
        self.component_id = component_id
        self.mav_type = mav.MAV_TYPE_ONBOARD_CONTROLLER if mav_type is None else mav_type
        self.autopilot = mav.MAV_AUTOPILOT_INVALID if autopilot is None else autopilot
        self.base_mode = 0
        self.custom_mode = 0
        self.system_status = mav.MAV_STATE_ACTIVE
        self._mav = mav
        self._next_s: float | None = None

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Return a HEARTBEAT when one is due."""
        if self._next_s is not None and now_s < self._next_s:
            return []
        # Keep a fixed 1 Hz grid; after a long stall restart it from now.
        if self._next_s is None or now_s - self._next_s > HEARTBEAT_PERIOD_S:
            self._next_s = now_s
        self._next_s += HEARTBEAT_PERIOD_S
        return [
            self._mav.MAVLink_heartbeat_message(
                self.mav_type,
                self.autopilot,
                self.base_mode,
                self.custom_mode,
                self.system_status,
                3,
            )
        ]
