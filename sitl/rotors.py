"""Rotor and motor model of an X quadcopter (shared by every physics backend).

Per rotor (DESIGN.md §7): first-order motor lag toward the commanded speed
``w_cmd = u * w_max`` (time constant ``T_m``), speed limits ``[0, w_max]``, thrust
``T = kf w^2`` along body -z and drag torque ``Q = km w^2`` about body z, with the
reaction sign of the spin direction. Geometry and numbering match the firmware mixer:
0 front-right CCW, 1 rear-left CCW, 2 front-left CW, 3 rear-right CW (PX4 quad-X 1..4).
Faults act here: a lost rotor, partial thrust, a stuck ESC.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from companion.airframe import Airframe

#: +1 for counter-clockwise rotors (seen from above): their drag torque yaws the body +z (FRD).
SPIN = np.array([1.0, 1.0, -1.0, -1.0])
_SIGN_X = np.array([1.0, -1.0, 1.0, -1.0])
_SIGN_Y = np.array([1.0, -1.0, -1.0, 1.0])


def rotor_positions_m(af: Airframe) -> np.ndarray:
    """Rotor hub positions in body FRD, shape (4, 3)."""
    d = af.arm_length_m / math.sqrt(2)
    return np.stack([_SIGN_X * d, _SIGN_Y * d, np.zeros(4)], axis=1)


@dataclass
class RotorFaults:
    """Rotor faults in effect (set by the fault injector)."""

    thrust_scale: np.ndarray = field(default_factory=lambda: np.ones(4))
    stuck_u: np.ndarray = field(default_factory=lambda: np.full(4, np.nan))


class Rotors:
    """Motor dynamics and the forces/torques the rotors put on the body."""

    def __init__(self, af: Airframe) -> None:
        self.af = af
        self.kf = af.thrust_coeff_n_s2
        self.km = af.drag_torque_coeff_nm_s2
        self.w_max = af.max_rotor_speed_rad_s
        self.tau_m = af.motor_time_constant_s
        self.pos = rotor_positions_m(af)
        self.w = np.zeros(4)
        self.faults = RotorFaults()

    def step(self, u_cmd: np.ndarray, dt: float) -> None:
        """Advance rotor speeds by ``dt`` toward ``u_cmd`` (exact first-order lag)."""
        u = np.clip(np.nan_to_num(np.asarray(u_cmd, dtype=float), nan=0.0), 0.0, 1.0)
        stuck = ~np.isnan(self.faults.stuck_u)
        u = np.where(stuck, self.faults.stuck_u, u)
        w_cmd = u * self.w_max
        a = math.exp(-dt / self.tau_m)
        self.w = np.clip(a * self.w + (1 - a) * w_cmd, 0.0, self.w_max)

    def thrusts_n(self) -> np.ndarray:
        """Per-rotor thrust [N] (after faults)."""
        return self.kf * self.w**2 * self.faults.thrust_scale

    def body_wrench(self) -> tuple[np.ndarray, np.ndarray]:
        """Total force and torque on the body, FRD, from the rotors."""
        t = self.thrusts_n()
        force = np.array([0.0, 0.0, -t.sum()])
        torque = np.array(
            [
                -(self.pos[:, 1] * t).sum(),
                (self.pos[:, 0] * t).sum(),
                (SPIN * self.km * self.w**2 * self.faults.thrust_scale).sum(),
            ]
        )
        return force, torque

    def rpm(self) -> np.ndarray:
        """Mechanical rotor speeds in rpm (what ESC telemetry reports)."""
        return self.w * 60.0 / (2 * math.pi)
