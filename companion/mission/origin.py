"""Home and the local origin for GPS-free flight (HOME_POSITION, GPS_GLOBAL_ORIGIN).

The vehicle flies in local NED from wherever VIO started; ground stations still want a
place on the map. The origin (from the mission file, or set by SET_GPS_GLOBAL_ORIGIN)
anchors local NED on the globe; home is where the vehicle armed. Both are broadcast every
two seconds and at once after a change, as PX4 does. Sans-I/O component (comp 191).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

from companion.link import dialect
from companion.mission.convert import ned_to_global
from companion.mission.schema import Origin

PERIOD_S = 2.0


class OriginHome:
    """Serves GPS_GLOBAL_ORIGIN and HOME_POSITION for system 1."""

    def __init__(self, origin: Origin, system_id: int = 1, component_id: int = 191,
                 on_origin: Callable[[Origin], None] | None = None) -> None:
        self.origin = origin
        self.system_id = system_id
        self.component_id = component_id
        self.home_ned = (0.0, 0.0, 0.0)
        self.on_origin = on_origin
        self._pos = None
        self._armed = False
        self._next_s = 0.0
        self._mav = dialect.load()

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Track arming (home) and origin requests; broadcast both periodically."""
        changed = False
        for msg in inbox:
            kind = msg.get_type()
            src = (msg.get_srcSystem(), msg.get_srcComponent())
            if kind == "LOCAL_POSITION_NED" and src == (self.system_id, 1):
                self._pos = (msg.x, msg.y, msg.z)
            elif kind == "HEARTBEAT" and src == (self.system_id, 1):
                armed = bool(msg.base_mode & 128)
                if armed and not self._armed and self._pos is not None:
                    self.home_ned = self._pos  # home is where the vehicle armed
                    changed = True
                self._armed = armed
            elif kind == "SET_GPS_GLOBAL_ORIGIN" and msg.target_system == self.system_id:
                lat, lon, alt = msg.latitude / 1e7, msg.longitude / 1e7, msg.altitude / 1000
                if -90 <= lat <= 90 and -180 <= lon <= 180:
                    self.origin = Origin(lat_deg=lat, lon_deg=lon, alt_m=alt)
                    if self.on_origin:
                        self.on_origin(self.origin)
                    changed = True
        if not changed and now_s < self._next_s:
            return []
        self._next_s = now_s + PERIOD_S
        return self.messages()

    def messages(self) -> list[Any]:
        """GPS_GLOBAL_ORIGIN and HOME_POSITION for the current origin and home."""
        o = self.origin
        n, e, d = self.home_ned
        lat, lon = ned_to_global(o, n, e)
        alt_mm = round((o.alt_m - d) * 1000)
        return [
            self._mav.MAVLink_gps_global_origin_message(round(o.lat_deg * 1e7),
                                                        round(o.lon_deg * 1e7),
                                                        round(o.alt_m * 1000), 0),
            self._mav.MAVLink_home_position_message(round(lat * 1e7), round(lon * 1e7), alt_mm,
                                                    n, e, d, [1.0, 0.0, 0.0, 0.0], 0, 0, 0, 0),
        ]
