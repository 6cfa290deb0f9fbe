"""Scenario files: a world, a seed, wind, faults and a duration in one YAML document.

```yaml
world: maze          # maze | field | hall
seed: 3
mocap: true
wind_m_s: 2.0
duration_s: 60
faults:
  - motor=2,at=20,thrust=0
  - imu=off,at=30,for=0.2
```
"""

from __future__ import annotations

from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from companion.errors import VegError
from sitl.faults import Fault, parse_fault


class Scenario(BaseModel):
    """A simulation scenario (validated)."""

    model_config = ConfigDict(extra="forbid")
    world: str = "maze"
    seed: int = 0
    mocap: bool = False
    wind_m_s: float = Field(0.0, ge=0.0, le=20.0)
    duration_s: float = Field(0.0, ge=0.0)
    airframe: str = "veg_quad"
    faults: list[str] = Field(default_factory=list)

    def parsed_faults(self) -> list[Fault]:
        """The fault specs as faults."""
        return [parse_fault(f) for f in self.faults]


def load_scenario(path: str | Path) -> Scenario:
    """Load and validate a scenario; errors name the file, line (when known) and field."""
    p = Path(path)
    if not p.is_file():
        raise VegError(f"scenario file {p} does not exist")
    try:
        data = yaml.safe_load(p.read_text()) or {}
    except yaml.YAMLError as err:
        line = getattr(getattr(err, "problem_mark", None), "line", None)
        where = f" line {line + 1}" if line is not None else ""
        raise VegError(f"{p}{where}: not valid YAML ({err})") from None
    try:
        sc = Scenario.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(x) for x in first["loc"])
        raise VegError(f"{p}: field {loc}: {first['msg']}") from None
    try:
        sc.parsed_faults()
    except VegError as err:
        raise VegError(f"{p}: faults: {err}") from None
    from sitl.worlds import make_world

    make_world(sc.world, sc.seed)
    return sc
