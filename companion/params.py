"""Companion parameters, served by the PARAM protocol under the nav component's id (191).

Like the FC's table: name (<= 16 chars), default, min, max, unit, description; a set outside
the range is refused (the current value is sent back, with a STATUSTEXT). Values can be
persisted to a YAML file.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from companion.link import dialect


@dataclass(frozen=True)
class ParamSpec:
    """One companion parameter."""

    name: str
    default: float
    lo: float
    hi: float
    unit: str
    description: str


TABLE = (
    ParamSpec("EXEC_SPEED", 0.0, 0.0, 5.0, "m/s", "Mission speed override (0: the mission's)"),
    ParamSpec("EXEC_REACHED_M", 0.2, 0.05, 2.0, "m", "Waypoint reached within this distance"),
    ParamSpec("EXEC_TARGET_HZ", 20.0, 5.0, 50.0, "Hz", "Position-target stream rate"),
    ParamSpec("EXEC_ALT_MAX_M", 30.0, 1.0, 120.0, "m",
              "Uploaded positions higher above the origin are refused"),
)
assert all(len(p.name) <= 16 for p in TABLE)


class ParamServer:
    """Sans-I/O PARAM_REQUEST_LIST / PARAM_REQUEST_READ / PARAM_SET for the companion."""

    def __init__(self, system_id: int = 1, component_id: int = 191, path: Path | None = None,
                 on_change: Callable[[str, float], None] | None = None) -> None:
        self.system_id = system_id
        self.component_id = component_id
        self.specs = {p.name: p for p in TABLE}
        self.values = {p.name: p.default for p in TABLE}
        self.path = path
        self.on_change = on_change
        self._mav = dialect.load()
        if path is not None and path.is_file():
            stored = yaml.safe_load(path.read_text()) or {}
            for name, value in stored.items():
                if name in self.specs and self._valid(name, value):
                    self.values[name] = float(value)

    def _valid(self, name: str, value: Any) -> bool:
        s = self.specs[name]
        return isinstance(value, int | float) and math.isfinite(value) and s.lo <= value <= s.hi

    def _value_msg(self, name: str) -> Any:
        index = list(self.specs).index(name)
        return self._mav.MAVLink_param_value_message(
            name.encode(), self.values[name], self._mav.MAV_PARAM_TYPE_REAL32, len(self.specs),
            index)

    def step(self, now_s: float, inbox: Sequence[Any]) -> list[Any]:
        """Answer parameter requests addressed to this component."""
        out: list[Any] = []
        for msg in inbox:
            kind = msg.get_type()
            if kind not in ("PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET"):
                continue
            if msg.target_system != self.system_id or msg.target_component != self.component_id:
                continue
            if kind == "PARAM_REQUEST_LIST":
                out += [self._value_msg(n) for n in self.specs]
            elif kind == "PARAM_REQUEST_READ":
                names = list(self.specs)
                name = msg.param_id if msg.param_index < 0 else (
                    names[msg.param_index] if msg.param_index < len(names) else "")
                if name in self.specs:
                    out.append(self._value_msg(name))
            else:
                name = msg.param_id
                if name not in self.specs:
                    continue
                if self._valid(name, msg.param_value):
                    self.values[name] = float(msg.param_value)
                    self._save()
                    if self.on_change:
                        self.on_change(name, self.values[name])
                else:
                    s = self.specs[name]
                    out.append(self._mav.MAVLink_statustext_message(
                        self._mav.MAV_SEVERITY_WARNING,
                        f"{name}: {msg.param_value:g} outside {s.lo:g}..{s.hi:g}".encode()[:50],
                        0, 0))
                out.append(self._value_msg(name))
        return out

    def _save(self) -> None:
        if self.path is not None:
            tmp = self.path.with_suffix(".tmp")
            tmp.write_text(yaml.safe_dump(self.values))
            tmp.replace(self.path)
