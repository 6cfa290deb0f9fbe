"""Mission files: a YAML document validated by a pydantic schema (DESIGN.md §8).

Errors name the file, the line and the field; nothing is sent anywhere until the whole file
is valid. Positions are local NED metres from the mission's origin (GPS-free flight); the
origin's latitude/longitude only places the mission on a ground station's map.

```yaml
name: maze survey
world: {name: maze, seed: 0}        # optional: lets validation check bounds and walls
origin: {lat_deg: 47.3977, lon_deg: 8.5456, alt_m: 488.0}
takeoff_alt_m: 1.2
speed_m_s: 0.8
waypoints:
  - {n: 0.75, e: 0.75, d: -1.2}
  - {n: 2.25, e: 0.75, d: -1.2, hold_s: 2}
landing_zones:
  - {name: pad1, n: 3.75, e: 2.25, radius_m: 0.4}
surveillance: {classes: [person, backpack], watch_list: [], min_confidence: 0.5}
failsafe: {link_loss: hold_then_land, battery_low: land, motor_loss: best_zone}
```
"""

from __future__ import annotations

from pathlib import Path
from typing import Literal

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from companion.errors import VegError

CLASSES = ("person", "car", "backpack", "cell phone")


class _Strict(BaseModel):
    model_config = ConfigDict(extra="forbid")


class Origin(_Strict):
    """Where local NED (0, 0, 0) is on the globe (for ground-station maps only)."""

    lat_deg: float = Field(47.397742, ge=-90, le=90)
    lon_deg: float = Field(8.545594, ge=-180, le=180)
    alt_m: float = Field(0.0, ge=-500, le=9000)


class WorldRef(_Strict):
    """The simulated world the mission is for (optional)."""

    name: str
    seed: int = 0


class Waypoint(_Strict):
    """A local NED waypoint [m]; d is negative above the ground."""

    n: float = Field(ge=-1000, le=1000)
    e: float = Field(ge=-1000, le=1000)
    d: float = Field(le=0.0, ge=-120.0)
    hold_s: float = Field(0.0, ge=0, le=600)
    name: str = ""


class LandingZone(_Strict):
    """A place the vehicle may land (also served as a rally point)."""

    name: str
    n: float = Field(ge=-1000, le=1000)
    e: float = Field(ge=-1000, le=1000)
    radius_m: float = Field(0.4, gt=0, le=20)


class Surveillance(_Strict):
    """What the vision module looks for."""

    classes: list[Literal["person", "car", "backpack", "cell phone"]] = list(CLASSES)
    watch_list: list[str] = Field(default_factory=list)
    min_confidence: float = Field(0.5, ge=0, le=1)


class Failsafe(_Strict):
    """What to do when things go wrong."""

    link_loss: Literal["hold_then_land", "land", "return"] = "hold_then_land"
    battery_low: Literal["land", "return"] = "land"
    motor_loss: Literal["best_zone", "nearest_zone", "land_here"] = "best_zone"


class Mission(_Strict):
    """A whole mission."""

    name: str = "mission"
    airframe: str = "veg_quad"
    world: WorldRef | None = None
    origin: Origin = Field(default_factory=Origin)
    takeoff_alt_m: float = Field(1.0, gt=0.2, le=120)
    speed_m_s: float = Field(0.8, gt=0, le=10)
    waypoints: list[Waypoint] = Field(min_length=1)
    landing_zones: list[LandingZone] = Field(default_factory=list)
    surveillance: Surveillance = Field(default_factory=Surveillance)
    failsafe: Failsafe = Field(default_factory=Failsafe)

    @model_validator(mode="after")
    def _unique_zone_names(self) -> Mission:
        names = [z.name for z in self.landing_zones]
        dup = {n for n in names if names.count(n) > 1}
        if dup:
            raise ValueError(f"landing zone names must be unique: {', '.join(sorted(dup))}")
        return self


def _line_of(node: yaml.Node | None, loc: tuple) -> int | None:
    """Line (1-based) of the YAML node at a pydantic error location, as deep as it exists."""
    line = None
    for key in loc:
        if node is None:
            break
        line = node.start_mark.line + 1
        if isinstance(node, yaml.MappingNode):
            node = next((v for k, v in node.value if k.value == key), None)
        elif isinstance(node, yaml.SequenceNode) and isinstance(key, int) and key < len(node.value):
            node = node.value[key]
        else:
            node = None
    if node is not None:
        line = node.start_mark.line + 1
    return line


def parse_mission(text: str, source: str = "<mission>") -> Mission:
    """Validate mission YAML text; raise VegError naming source, line and field."""
    try:
        root = yaml.compose(text)
        data = yaml.safe_load(text)
    except yaml.YAMLError as err:
        mark = getattr(err, "problem_mark", None)
        where = f":{mark.line + 1}" if mark is not None else ""
        raise VegError(f"{source}{where}: not valid YAML: {getattr(err, 'problem', err)}") from None
    if not isinstance(data, dict):
        raise VegError(f"{source}: a mission is a YAML mapping (name, waypoints, ...)")
    try:
        mission = Mission.model_validate(data)
    except ValidationError as err:
        e = err.errors()[0]
        loc = tuple(e["loc"])
        field = ".".join(str(p) for p in loc) or "(top level)"
        line = _line_of(root, loc)
        where = f":{line}" if line else ""
        raise VegError(f"{source}{where}: field {field}: {e['msg']}") from None
    problems = check_against_world(mission)
    if problems:
        raise VegError(f"{source}: {problems[0]}")
    return mission


def load_mission(path: str | Path) -> Mission:
    """Load and validate a mission file."""
    p = Path(path)
    if not p.is_file():
        raise VegError(f"mission file {p} does not exist")
    return parse_mission(p.read_text(), str(p))


def check_against_world(mission: Mission, clearance_m: float = 0.3) -> list[str]:
    """Waypoints and zones outside the world or too close to a wall, with the reason."""
    if mission.world is None:
        return []
    import math

    from scipy import ndimage

    from sitl.worlds import make_world

    world = make_world(mission.world.name, mission.world.seed)
    res = 0.05
    free = ~world.occupancy(res)
    clearance = ndimage.distance_transform_edt(free) * res
    problems = []
    points = [(f"waypoints.{i}", w.n, w.e) for i, w in enumerate(mission.waypoints)]
    points += [(f"landing_zones.{i} ({z.name})", z.n, z.e)
               for i, z in enumerate(mission.landing_zones)]
    for label, n, e in points:
        if not (0 <= n < world.size_m[0] and 0 <= e < world.size_m[1]):
            problems.append(f"{label} at ({n:g}, {e:g}) is outside the {world.name} world "
                            f"(0..{world.size_m[0]:g} m north, 0..{world.size_m[1]:g} m east)")
            continue
        i, j = int(n / res), int(e / res)
        if clearance[i, j] < clearance_m:
            # name the nearest cell with enough clearance, as the planner would
            ok = clearance >= clearance_m
            idx = ndimage.distance_transform_edt(~ok, return_indices=True)[1]
            ni, nj = idx[0][i, j], idx[1][i, j]
            problems.append(
                f"{label} at ({n:g}, {e:g}) is {'inside' if clearance[i, j] == 0 else 'within'}"
                f" {'a wall' if clearance[i, j] == 0 else f'{clearance[i, j]:.2f} m of a wall'}; "
                f"nearest free point: ({ni * res:.2f}, {nj * res:.2f})")
    _ = math
    return problems
