"""The demo's own steps: what a flight that reached its end can still get wrong."""

from __future__ import annotations

from types import SimpleNamespace

from companion.demo import _landed_on_zone, mission_file
from companion.fdi.emergency import HERE, LandingZone
from companion.mission.schema import load_mission


def _fdi(zone_name: str | None):
    if zone_name is None:
        return SimpleNamespace(landing=None)
    choice = SimpleNamespace(zone=LandingZone(zone_name, 0.0, 0.0))
    return SimpleNamespace(landing=SimpleNamespace(choice=choice))


def test_landing_counts_only_on_the_zone_where_the_vehicle_truly_is():
    mission = load_mission(mission_file("field"))
    pad3 = mission.landing_zones[0]  # where the survey lands
    name, ok = _landed_on_zone(mission, _fdi(None), (pad3.n + 0.3, pad3.e, 0.0))
    assert ok and "pad3" in name and "0.30 m" in name
    # the field on VIO believed it was on pad3 and was 2.6 m off it
    name, ok = _landed_on_zone(mission, _fdi(None), (pad3.n + 2.6, pad3.e, 0.0))
    assert not ok and "2.60 m" in name
    # an emergency landing on the zone the FDI chose is scored on that zone
    pad1 = next(z for z in mission.landing_zones if z.name == "pad1")
    _, ok = _landed_on_zone(mission, _fdi("pad1"), (pad1.n, pad1.e + 0.2, 0.0))
    assert ok
    # landing where it was (no zone reachable): no zone to be on, no step
    assert _landed_on_zone(mission, _fdi(HERE), (0.0, 0.0, 0.0)) is None
