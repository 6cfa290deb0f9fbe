"""Mission <-> MAVLink mission items <-> QGroundControl ``.plan``.

Ground stations show missions on a map, so items carry global coordinates: local NED is
mapped through the mission origin with the flat-earth (equirectangular) approximation,
accurate to millimetres over the few hundred metres a mission spans (error ~ d^2 / R_earth).
The vehicle flies in local NED and converts back with the same origin. Items use
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT (altitude above the origin). Landing zones travel as rally
points (MAV_MISSION_TYPE_RALLY), as ArduPilot and PX4 treat safe landing spots.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from companion.errors import VegError
from companion.mission.schema import LandingZone, Mission, Origin, Waypoint

EARTH_RADIUS_M = 6_378_137.0  # WGS-84 equatorial
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
MAV_CMD_NAV_WAYPOINT = 16
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_NAV_RALLY_POINT = 5100
MISSION_TYPE_MISSION = 0
MISSION_TYPE_RALLY = 2


def ned_to_global(origin: Origin, n: float, e: float) -> tuple[float, float]:
    """Local north/east [m] -> latitude/longitude [deg] (flat earth about the origin)."""
    r_east = EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg))
    return origin.lat_deg + math.degrees(n / EARTH_RADIUS_M), origin.lon_deg + math.degrees(
        e / r_east)


def global_to_ned(origin: Origin, lat: float, lon: float) -> tuple[float, float]:
    """Inverse of :func:`ned_to_global`."""
    r_east = EARTH_RADIUS_M * math.cos(math.radians(origin.lat_deg))
    return math.radians(lat - origin.lat_deg) * EARTH_RADIUS_M, math.radians(
        lon - origin.lon_deg) * r_east


@dataclass(frozen=True)
class Item:
    """One MISSION_ITEM_INT's content."""

    seq: int
    command: int
    params: tuple[float, float, float, float]
    x: int  # lat * 1e7
    y: int  # lon * 1e7
    z: float  # altitude above the origin [m]
    mission_type: int = MISSION_TYPE_MISSION
    frame: int = MAV_FRAME_GLOBAL_RELATIVE_ALT_INT
    autocontinue: int = 1


def mission_items(m: Mission) -> list[Item]:
    """Takeoff, the waypoints, a landing on the first zone (or at the last waypoint)."""
    items: list[Item] = []

    def add(command: int, n: float, e: float, alt: float, p1: float = 0.0) -> None:
        lat, lon = ned_to_global(m.origin, n, e)
        items.append(Item(len(items), command, (p1, 0.0, 0.0, math.nan), round(lat * 1e7),
                          round(lon * 1e7), alt))

    first = m.waypoints[0]
    add(MAV_CMD_NAV_TAKEOFF, first.n, first.e, m.takeoff_alt_m)
    for w in m.waypoints:
        add(MAV_CMD_NAV_WAYPOINT, w.n, w.e, -w.d, w.hold_s)
    if m.landing_zones:
        z = m.landing_zones[0]
        add(MAV_CMD_NAV_LAND, z.n, z.e, 0.0)
    else:
        last = m.waypoints[-1]
        add(MAV_CMD_NAV_LAND, last.n, last.e, 0.0)
    return items


def rally_items(m: Mission) -> list[Item]:
    """The landing zones as rally points."""
    out = []
    for i, z in enumerate(m.landing_zones):
        lat, lon = ned_to_global(m.origin, z.n, z.e)
        out.append(Item(i, MAV_CMD_NAV_RALLY_POINT, (0.0, 0.0, 0.0, 0.0), round(lat * 1e7),
                        round(lon * 1e7), 0.0, MISSION_TYPE_RALLY))
    return out


def mission_from_items(items: list[Item], origin: Origin, name: str = "from vehicle",
                       rally: list[Item] | None = None) -> Mission:
    """Rebuild a mission from items (as downloaded from a vehicle or a plan)."""
    takeoff = next((i for i in items if i.command == MAV_CMD_NAV_TAKEOFF), None)
    wps = []
    for it in items:
        if it.command == MAV_CMD_NAV_WAYPOINT:
            n, e = global_to_ned(origin, it.x / 1e7, it.y / 1e7)
            wps.append(Waypoint(n=round(n, 3), e=round(e, 3), d=-it.z, hold_s=it.params[0]))
    if not wps:
        raise VegError("the mission has no NAV_WAYPOINT items")
    zones = []
    for k, it in enumerate(rally or []):
        n, e = global_to_ned(origin, it.x / 1e7, it.y / 1e7)
        zones.append(LandingZone(name=f"zone{k + 1}", n=round(n, 3), e=round(e, 3)))
    return Mission(name=name, origin=origin, waypoints=wps, landing_zones=zones,
                   takeoff_alt_m=takeoff.z if takeoff else 1.0)


def to_plan(m: Mission) -> dict:
    """A QGroundControl .plan document (fileType Plan, version 1)."""
    def simple(it: Item) -> dict:
        return {"type": "SimpleItem", "autoContinue": True, "command": it.command,
                "doJumpId": it.seq + 1, "frame": it.frame, "AMSLAltAboveTerrain": None,
                "Altitude": it.z, "AltitudeMode": 1,
                "params": [it.params[0], it.params[1], it.params[2],
                           None if math.isnan(it.params[3]) else it.params[3],
                           it.x / 1e7, it.y / 1e7, it.z]}

    return {
        "fileType": "Plan", "version": 1, "groundStation": "Veg",
        "mission": {"version": 2, "firmwareType": 12, "vehicleType": 2,
                    "cruiseSpeed": m.speed_m_s, "hoverSpeed": m.speed_m_s,
                    "plannedHomePosition": [m.origin.lat_deg, m.origin.lon_deg, m.origin.alt_m],
                    "items": [simple(i) for i in mission_items(m)]},
        "geoFence": {"version": 2, "circles": [], "polygons": []},
        "rallyPoints": {"version": 2, "points": [[i.x / 1e7, i.y / 1e7, i.z]
                                                  for i in rally_items(m)]},
    }


def from_plan(doc: dict, source: str = "<plan>") -> Mission:
    """Read a QGroundControl .plan (simple items only)."""
    try:
        mission = doc["mission"]
        home = mission["plannedHomePosition"]
        origin = Origin(lat_deg=home[0], lon_deg=home[1], alt_m=home[2])
        items = []
        for k, it in enumerate(mission["items"]):
            if it.get("type") != "SimpleItem":
                raise VegError(f"{source}: mission.items.{k}: only SimpleItem is supported "
                               f"(got {it.get('type')!r})")
            p = it["params"]
            items.append(Item(k, int(it["command"]), (p[0] or 0.0, p[1] or 0.0, p[2] or 0.0,
                                                      math.nan if p[3] is None else p[3]),
                              round(p[4] * 1e7), round(p[5] * 1e7), float(p[6])))
        rally = [Item(k, MAV_CMD_NAV_RALLY_POINT, (0, 0, 0, 0), round(p[0] * 1e7),
                      round(p[1] * 1e7), float(p[2]), MISSION_TYPE_RALLY)
                 for k, p in enumerate(doc.get("rallyPoints", {}).get("points", []))]
    except (KeyError, IndexError, TypeError, ValueError) as err:
        raise VegError(f"{source}: not a QGroundControl plan ({err!r})") from None
    return mission_from_items(items, origin, Path(source).stem, rally)


def write_plan(m: Mission, path: str | Path) -> Path:
    """Write ``m`` as a .plan file."""
    p = Path(path)
    p.write_text(json.dumps(to_plan(m), indent=2) + "\n")
    return p


def read_plan(path: str | Path) -> Mission:
    """Read a .plan file."""
    p = Path(path)
    try:
        doc = json.loads(p.read_text())
    except (OSError, json.JSONDecodeError) as err:
        raise VegError(f"{p}: cannot read a plan: {err}") from None
    return from_plan(doc, str(p))


def to_waypoints_text(m: Mission) -> str:
    """The mission as a QGC WPL 110 text file (what MAVProxy's ``wp load`` reads); item 0 is
    home, as the format expects."""
    lines = ["QGC WPL 110",
             f"0\t1\t0\t16\t0\t0\t0\t0\t{m.origin.lat_deg:.7f}\t{m.origin.lon_deg:.7f}\t"
             f"{m.origin.alt_m:.2f}\t1"]
    for it in mission_items(m):
        p4 = 0.0 if math.isnan(it.params[3]) else it.params[3]
        lines.append(f"{it.seq + 1}\t0\t{it.frame}\t{it.command}\t{it.params[0]:g}\t"
                     f"{it.params[1]:g}\t{it.params[2]:g}\t{p4:g}\t{it.x / 1e7:.7f}\t"
                     f"{it.y / 1e7:.7f}\t{it.z:.3f}\t{it.autocontinue}")
    return "\n".join(lines) + "\n"
