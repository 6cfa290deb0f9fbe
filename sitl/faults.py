"""Fault injection: what can break, parsed from the CLI or a scenario file, applied on time.

Spec strings (comma-separated key=value, several faults separated by ';'):

* ``motor=2,at=20``               total loss of rotor 2 at t = 20 s (thrust 0)
* ``motor=2,at=20,thrust=0.6``    partial loss: rotor 2 keeps 60 % of its thrust
* ``motor=1,at=5,stuck=0.7``      ESC 1 stuck at a 0.7 command
* ``esc_telemetry=off,at=10``     ESC rpm telemetry stops
* ``imu=off,at=10,for=0.5``       IMU dropout for 0.5 s (``baro=off`` likewise)
* ``battery=-2.5,at=30``          pack voltage offset of -2.5 V (a sagging battery)
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from companion.errors import VegError

KINDS = ("motor", "esc_telemetry", "imu", "baro", "battery")
VALID_FORMS = (
    "motor=N,at=T[,thrust=K|stuck=U]; esc_telemetry=off,at=T[,for=D]; imu=off,at=T[,for=D]; "
    "baro=off,at=T[,for=D]; battery=DV,at=T"
)


@dataclass(frozen=True)
class Fault:
    """One scheduled fault."""

    kind: str
    at_s: float
    motor: int = -1
    thrust: float = 0.0  # remaining thrust fraction for a motor fault
    stuck_u: float = math.nan
    duration_s: float = math.inf
    value: float = 0.0  # battery offset [V]

    def describe(self) -> str:
        """Human-readable summary."""
        if self.kind == "motor":
            if not math.isnan(self.stuck_u):
                what = f"ESC {self.motor} stuck at {self.stuck_u:.2f}"
            elif self.thrust == 0.0:
                what = f"loss of rotor {self.motor}"
            else:
                what = f"rotor {self.motor} at {self.thrust:.0%} thrust"
        elif self.kind == "battery":
            what = f"battery {self.value:+.1f} V"
        else:
            what = f"{self.kind} dropout"
        tail = "" if math.isinf(self.duration_s) else f" for {self.duration_s:g} s"
        return f"{what} at t={self.at_s:g} s{tail}"


def _bad(spec: str, why: str) -> VegError:
    return VegError(f"fault spec {spec!r}: {why}; valid forms: {VALID_FORMS}")


def parse_fault(spec: str) -> Fault:
    """Parse one fault spec (see the module docstring)."""
    fields: dict[str, str] = {}
    for part in spec.split(","):
        key, sep, value = part.strip().partition("=")
        if not sep or not key or not value:
            raise _bad(spec, f"{part!r} is not key=value")
        fields[key.strip()] = value.strip()
    kinds = [k for k in fields if k in KINDS]
    if len(kinds) != 1:
        raise _bad(spec, f"name exactly one of {', '.join(KINDS)}")
    kind = kinds[0]
    unknown = set(fields) - {kind, "at", "thrust", "stuck", "for"}
    if unknown:
        raise _bad(spec, f"unknown key(s) {', '.join(sorted(unknown))}")

    def num(key: str, default: float | None = None) -> float:
        if key not in fields:
            if default is None:
                raise _bad(spec, f"missing {key}=")
            return default
        try:
            v = float(fields[key])
        except ValueError:
            raise _bad(spec, f"{key}={fields[key]!r} is not a number") from None
        if not math.isfinite(v):
            raise _bad(spec, f"{key} must be finite")
        return v

    at = num("at", 0.0)
    if at < 0:
        raise _bad(spec, "at= must be >= 0")
    duration = num("for", math.inf)
    if kind == "motor":
        motor = num("motor")
        if motor not in (0, 1, 2, 3):
            raise _bad(spec, "motor must be 0, 1, 2 or 3")
        if "thrust" in fields and "stuck" in fields:
            raise _bad(spec, "give thrust= or stuck=, not both")
        thrust = num("thrust", 0.0)
        if not 0.0 <= thrust <= 1.0:
            raise _bad(spec, "thrust must be within 0..1")
        stuck = num("stuck", math.nan) if "stuck" in fields else math.nan
        if not math.isnan(stuck) and not 0.0 <= stuck <= 1.0:
            raise _bad(spec, "stuck must be within 0..1")
        return Fault("motor", at, int(motor), thrust if math.isnan(stuck) else 1.0, stuck, duration)
    if kind == "battery":
        return Fault("battery", at, value=num("battery"), duration_s=duration)
    if fields[kind] != "off":
        raise _bad(spec, f"{kind}= takes 'off'")
    return Fault(kind, at, duration_s=duration)


def parse_faults(spec: str) -> list[Fault]:
    """Parse several fault specs separated by ';'."""
    return [parse_fault(s) for s in spec.split(";") if s.strip()]


class FaultInjector:
    """Applies scheduled faults to a lockstep simulation at their times."""

    def __init__(self, faults: list[Fault]) -> None:
        self.faults = sorted(faults, key=lambda f: f.at_s)
        self.active: list[Fault] = []
        self.log: list[tuple[float, str]] = []
        self._done: set[int] = set()
        self._ended: set[int] = set()

    def __call__(self, sim) -> None:
        """Tick hook: start and end faults whose time has come."""
        t = sim.t_s
        for i, f in enumerate(self.faults):
            if i not in self._done and t >= f.at_s:
                self._done.add(i)
                self._apply(sim, f, on=True)
                self.active.append(f)
                self.log.append((t, "start " + f.describe()))
            if i in self._done and i not in self._ended and t >= f.at_s + f.duration_s:
                self._ended.add(i)
                self._apply(sim, f, on=False)
                self.active.remove(f)
                self.log.append((t, "end " + f.describe()))

    @staticmethod
    def _apply(sim, f: Fault, on: bool) -> None:
        faults = sim.vehicle.rotors.faults
        if f.kind == "motor":
            faults.thrust_scale[f.motor] = f.thrust if on else 1.0
            faults.stuck_u[f.motor] = f.stuck_u if on else math.nan
        elif f.kind == "esc_telemetry":
            sim.esc_telemetry_enabled = not on
        elif f.kind == "imu":
            sim.imu_ok = not on
        elif f.kind == "baro":
            sim.baro_ok = not on
        elif f.kind == "battery":
            sim.battery.voltage_offset_v = f.value if on else 0.0
