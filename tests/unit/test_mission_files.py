"""Mission YAML: validation errors with file, line and field; conversions both ways."""

from __future__ import annotations

import math

import pytest

from companion.errors import VegError
from companion.mission.convert import (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_NAV_WAYPOINT,
    from_plan,
    global_to_ned,
    mission_items,
    ned_to_global,
    to_plan,
)
from companion.mission.schema import Origin, load_mission, parse_mission

GOOD = """name: t
origin: {lat_deg: 47.0, lon_deg: 8.0, alt_m: 400}
takeoff_alt_m: 1.5
waypoints:
  - {n: 1.0, e: 2.0, d: -1.5}
  - {n: 5.0, e: -3.0, d: -2.0, hold_s: 3}
landing_zones:
  - {name: a, n: 0.0, e: 0.0}
"""


def test_example_missions_are_valid():
    m = load_mission("missions/maze_survey.yaml")
    assert m.world.name == "maze" and m.waypoints


@pytest.mark.parametrize(("text", "needle"), [
    ("name: t\nwaypoints:\n  - {n: 1, e: 1, d: 2}\n", "t.yaml:3: field waypoints.0.d"),
    ("name: t\nwaypoints: []\n", "t.yaml:2: field waypoints"),
    ("name: t\nspeed_m_s: fast\nwaypoints:\n  - {n: 1, e: 1, d: -1}\n",
     "t.yaml:2: field speed_m_s"),
    ("name: t\nwaypoints:\n  - {n: 1, e: 1, d: -1}\nsurveillance: {classes: [dog]}\n",
     "field surveillance.classes.0"),
    ("name: [unclosed\n", "t.yaml:2: not valid YAML"),
    ("name: t\nworld: {name: maze}\nwaypoints:\n  - {n: 1.5, e: 1.0, d: -1}\n",
     "waypoints.0 at (1.5, 1) is inside a wall; nearest free point"),
    ("name: t\nworld: {name: maze}\nwaypoints:\n  - {n: 99, e: 1.0, d: -1}\n",
     "outside the maze world"),
    ("name: t\nwaypoints:\n  - {n: 1, e: 1, d: -1}\nlanding_zones:\n  - {name: a, n: 0, e: 0}\n"
     "  - {name: a, n: 1, e: 1}\n", "landing zone names must be unique"),
])
def test_errors_name_file_line_and_field(text, needle):
    with pytest.raises(VegError) as err:
        parse_mission(text, "t.yaml")
    assert needle in str(err.value)


def test_flat_earth_round_trip():
    o = Origin(lat_deg=47.3977, lon_deg=8.5456)
    lat, lon = ned_to_global(o, 120.0, -80.0)
    n, e = global_to_ned(o, lat, lon)
    assert (n, e) == pytest.approx((120.0, -80.0), abs=1e-6)
    # 1e-7 degree (the MISSION_ITEM_INT resolution) is ~1 cm
    assert math.radians(1e-7) * 6_378_137 < 0.012


def test_mission_items_and_plan_round_trip():
    m = parse_mission(GOOD, "t.yaml")
    items = mission_items(m)
    assert [i.command for i in items] == [MAV_CMD_NAV_TAKEOFF, MAV_CMD_NAV_WAYPOINT,
                                          MAV_CMD_NAV_WAYPOINT, MAV_CMD_NAV_LAND]
    assert items[2].params[0] == 3 and items[0].z == 1.5
    plan = to_plan(m)
    assert plan["fileType"] == "Plan" and len(plan["mission"]["items"]) == 4
    back = from_plan(plan, "t.plan")
    got = [v for w in back.waypoints for v in (w.n, w.e, w.d, w.hold_s)]
    want = [v for w in m.waypoints for v in (w.n, w.e, w.d, w.hold_s)]
    assert got == pytest.approx(want, abs=0.02)
    assert len(back.landing_zones) == 1


def test_bad_plan_is_refused():
    with pytest.raises(VegError, match="not a QGroundControl plan"):
        from_plan({"mission": {}}, "x.plan")
