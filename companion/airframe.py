"""Airframe model: the numbers of one quadcopter, loaded from a YAML file with sources.

The default is ``sitl/airframes/veg_quad.yaml`` (rigid-body and rotor numbers of the paper's
plant, which match Luukkonen 2011; motor lag and maximum rotor speed assumed for a 2300 kV
3S build, as that file says). The same object feeds the simulator, the firmware's generated
gains and the companion's fault detector, so the three never disagree.
"""

from __future__ import annotations

import math
from pathlib import Path

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError

from companion.errors import VegError

AIRFRAME_DIR = Path(__file__).resolve().parent.parent / "sitl" / "airframes"
DEFAULT_AIRFRAME = "veg_quad"


class Inertia(BaseModel):
    """Principal moments of inertia about the body FRD axes [kg m^2]."""

    model_config = ConfigDict(extra="forbid")
    xx: float = Field(gt=0)
    yy: float = Field(gt=0)
    zz: float = Field(gt=0)


class LinearDrag(BaseModel):
    """Linear translational drag coefficients per body axis [kg/s] (F = -k v)."""

    model_config = ConfigDict(extra="forbid")
    x: float = Field(ge=0)
    y: float = Field(ge=0)
    z: float = Field(ge=0)


class Airframe(BaseModel):
    """One quadcopter's physical parameters (SI units)."""

    model_config = ConfigDict(extra="allow")
    name: str
    frame: str = Field(pattern="^x$")
    mass_kg: float = Field(gt=0)
    arm_length_m: float = Field(gt=0)
    inertia_kg_m2: Inertia
    rotor_inertia_kg_m2: float = Field(ge=0)
    thrust_coeff_n_s2: float = Field(gt=0)
    drag_torque_coeff_nm_s2: float = Field(gt=0)
    linear_drag_kg_s: LinearDrag
    gravity_m_s2: float = Field(gt=0)
    max_rotor_speed_rad_s: float = Field(gt=0)
    motor_time_constant_s: float = Field(gt=0)
    # Rotational (yaw) drag is not in the source file; see sitl for the value it uses.

    @property
    def hover_rotor_speed_rad_s(self) -> float:
        """Rotor speed at which four rotors carry the weight: sqrt(m g / (4 kf))."""
        return math.sqrt(self.mass_kg * self.gravity_m_s2 / (4 * self.thrust_coeff_n_s2))

    @property
    def max_thrust_per_rotor_n(self) -> float:
        """kf * w_max^2."""
        return self.thrust_coeff_n_s2 * self.max_rotor_speed_rad_s**2

    @property
    def arm_xy_m(self) -> float:
        """Distance of each rotor from both body axes of an X frame: L / sqrt(2)."""
        return self.arm_length_m / math.sqrt(2)

    @property
    def yaw_moment_ratio_m(self) -> float:
        """Yaw torque per newton of rotor thrust: km / kf."""
        return self.drag_torque_coeff_nm_s2 / self.thrust_coeff_n_s2

    @property
    def thrust_to_weight(self) -> float:
        """Total maximum thrust over weight."""
        return 4 * self.max_thrust_per_rotor_n / (self.mass_kg * self.gravity_m_s2)


def load_airframe(name_or_path: str | Path = DEFAULT_AIRFRAME) -> Airframe:
    """Load an airframe by name (from ``sitl/airframes``) or from a YAML path.

    Raises
    ------
    VegError
        Unknown name (the message lists the known ones) or an invalid file (names the field).
    """
    path = Path(name_or_path)
    if path.suffix not in (".yaml", ".yml"):
        path = AIRFRAME_DIR / f"{name_or_path}.yaml"
    if not path.is_file():
        known = ", ".join(sorted(p.stem for p in AIRFRAME_DIR.glob("*.yaml")))
        raise VegError(f"unknown airframe {str(name_or_path)!r}; known airframes: {known}")
    try:
        data = yaml.safe_load(path.read_text())
        return Airframe.model_validate(data)
    except ValidationError as err:
        first = err.errors()[0]
        loc = ".".join(str(p) for p in first["loc"])
        raise VegError(f"{path}: field {loc}: {first['msg']}") from None
    except yaml.YAMLError as err:
        raise VegError(f"{path}: not valid YAML: {err}") from None
