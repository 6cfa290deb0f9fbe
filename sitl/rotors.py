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
_SPIN_LIST = SPIN.tolist()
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
        self._w = [0.0, 0.0, 0.0, 0.0]
        self.faults = RotorFaults()
        self._lag_dt = -1.0
        self._lag_a = 0.0

    @property
    def w(self) -> np.ndarray:
        """Rotor speeds [rad/s]."""
        return np.array(self._w)

    @w.setter
    def w(self, value) -> None:
        self._w = [float(v) for v in value]

    def step(self, u_cmd, dt: float) -> None:
        """Advance rotor speeds by ``dt`` toward ``u_cmd`` (exact first-order lag).

        Plain floats, not NumPy: this runs 1000 times per simulated second.
        """
        if dt != self._lag_dt:
            self._lag_dt = dt
            self._lag_a = math.exp(-dt / self.tau_m)
        a = self._lag_a
        stuck = self.faults.stuck_u
        w = self._w
        w_max = self.w_max
        for i in range(4):
            u = float(u_cmd[i])
            s = stuck[i]
            if s == s:  # not NaN: a stuck ESC holds its command
                u = float(s)
            if not u >= 0.0:  # also catches NaN
                u = 0.0
            elif u > 1.0:
                u = 1.0
            v = a * w[i] + (1.0 - a) * u * w_max
            w[i] = 0.0 if v < 0.0 else (w_max if v > w_max else v)

    def thrusts_n(self) -> np.ndarray:
        """Per-rotor thrust [N] (after faults)."""
        return self.kf * self.w**2 * self.faults.thrust_scale

    def thrust_list(self) -> list[float]:
        """Per-rotor thrust [N] as floats (the fast path of the physics step)."""
        kf, k = self.kf, self.faults.thrust_scale
        return [kf * w * w * float(k[i]) for i, w in enumerate(self._w)]

    def step_wrench_flu(self, u_cmd, dt: float, pos_flu) -> tuple[float, float, float, float]:
        """Advance the motors and return (total thrust, torque x, y, z) in body FLU.

        The four hub forces (0, 0, T_i) at r_i are summed into one force at the centre of mass
        and the torque sum r_i x F_i = (y_i T_i, -x_i T_i, 0), plus the drag torques (FLU z is
        minus FRD z): the same rigid-body load in one call instead of five. The motor lag of
        :meth:`step` is inlined: this is the simulator's innermost loop.
        """
        if dt != self._lag_dt:
            self._lag_dt = dt
            self._lag_a = math.exp(-dt / self.tau_m)
        a = self._lag_a
        b = (1.0 - a) * self.w_max
        w_max, kf, km = self.w_max, self.kf, self.km
        scale = self.faults.thrust_scale.tolist()
        stuck = self.faults.stuck_u.tolist()
        w = self._w
        total = tx = ty = tz = 0.0
        for i in range(4):
            u = float(u_cmd[i])
            s = stuck[i]
            if s == s:  # not NaN: a stuck ESC holds its command
                u = s
            if not u >= 0.0:  # also catches NaN
                u = 0.0
            elif u > 1.0:
                u = 1.0
            v = a * w[i] + b * u
            v = 0.0 if v < 0.0 else (w_max if v > w_max else v)
            w[i] = v
            w2 = v * v * scale[i]
            t = kf * w2
            total += t
            p = pos_flu[i]
            tx += p[1] * t
            ty -= p[0] * t
            tz -= _SPIN_LIST[i] * km * w2
        return total, tx, ty, tz

    def yaw_torque_nm(self) -> float:
        """Sum of the rotors' drag torques about body z (FRD) [N m]."""
        km, k = self.km, self.faults.thrust_scale
        return sum(float(SPIN[i]) * km * w * w * float(k[i]) for i, w in enumerate(self._w))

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
