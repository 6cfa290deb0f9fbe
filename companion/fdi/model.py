"""What the rotors should do to the body: the FDI's plant model, from the airframe file.

Per rotor i (DESIGN.md §7, the same model the firmware's mixer inverts): thrust
``T_i = kf w_i^2`` along body -z at hub position ``(x_i, y_i)`` (FRD), drag torque
``Q_i = km w_i^2`` about body z with the reaction sign of the spin. The body wrench is

    F_z = -sum T_i,   tau = (-sum y_i T_i,  sum x_i T_i,  sum s_i (km / kf) T_i),

and Euler's equation ``J w' = tau - w x (J w)`` gives the angular acceleration. A rotor that
keeps only ``1 - lambda`` of its thrust (damaged or lost propeller) changes the measured
rates and specific force along one direction per rotor, its *signature* (``signature``);
that is what the detector tests for.

Not modelled (small against the test's model-error band, see ``detector``): the rotors'
gyroscopic torque (net rotor momentum is near zero with two rotors each way), blade
flapping, ground effect.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np

from companion.airframe import Airframe

#: +1 for counter-clockwise rotors (seen from above); order 0 FR, 1 RL, 2 FL, 3 RR (PX4 quad-X).
SPIN = np.array([1.0, 1.0, -1.0, -1.0])
_SIGN_X = np.array([1.0, -1.0, 1.0, -1.0])
_SIGN_Y = np.array([1.0, -1.0, -1.0, 1.0])
RPM_TO_RAD_S = 2 * math.pi / 60.0


@dataclass(frozen=True)
class RotorModel:
    """The airframe numbers the detector needs, with the wrench they imply."""

    mass_kg: float
    inertia_kg_m2: np.ndarray  # diagonal, (3,)
    kf: float  # N s^2
    km: float  # N m s^2
    w_max_rad_s: float
    tau_m_s: float
    hub_xy_m: np.ndarray  # (4, 2), FRD

    @classmethod
    def from_airframe(cls, af: Airframe) -> RotorModel:
        """Build the model from an :class:`~companion.airframe.Airframe`."""
        d = af.arm_length_m / math.sqrt(2)
        j = af.inertia_kg_m2
        return cls(
            mass_kg=af.mass_kg,
            inertia_kg_m2=np.array([j.xx, j.yy, j.zz]),
            kf=af.thrust_coeff_n_s2,
            km=af.drag_torque_coeff_nm_s2,
            w_max_rad_s=af.max_rotor_speed_rad_s,
            tau_m_s=af.motor_time_constant_s,
            hub_xy_m=np.stack([_SIGN_X * d, _SIGN_Y * d], axis=1),
        )

    @property
    def hover_thrust_n(self) -> float:
        """Thrust of one rotor in hover [N]."""
        return self.mass_kg * 9.81 / 4

    def thrusts_n(self, w_rad_s: np.ndarray) -> np.ndarray:
        """Per-rotor thrust [N] of healthy rotors at speeds ``w_rad_s``."""
        return self.kf * np.square(w_rad_s)

    @cached_property
    def effectiveness(self) -> np.ndarray:
        """(4, 4) map from rotor thrusts [N] to [tau_x, tau_y, tau_z] [N m] and F_z [N]."""
        x, y = self.hub_xy_m[:, 0], self.hub_xy_m[:, 1]
        return np.stack([-y, x, SPIN * self.km / self.kf, -np.ones(4)])

    @cached_property
    def wrench_divisor(self) -> np.ndarray:
        """[J_xx, J_yy, J_zz, m]: what turns the wrench into rate and velocity change."""
        return np.array([*self.inertia_kg_m2, self.mass_kg])

    def signature(self, thrusts_n: np.ndarray, dt_s: float) -> np.ndarray:
        """(4, 4): column i is what a total loss of rotor i's thrust ``thrusts_n[i]`` over
        ``dt_s`` adds to the residual [delta w (3) rad/s, delta v_z m/s]: minus its share of
        the wrench, the torque through J^-1 and the force through 1/m."""
        b = self.effectiveness * thrusts_n[None, :]
        return -b * (dt_s / self.wrench_divisor)[:, None]

    def predict(self, thrusts_n: np.ndarray, w_body_rad_s: np.ndarray,
                dt_s: float) -> np.ndarray:
        """Expected [delta w (3) rad/s, delta v_z m/s] over ``dt_s`` with healthy rotors at
        mean thrusts ``thrusts_n`` (Euler's equation; specific force along body z)."""
        wrench = self.effectiveness @ thrusts_n
        wrench[:3] -= np.cross(w_body_rad_s, self.inertia_kg_m2 * w_body_rad_s)
        return wrench / self.wrench_divisor * dt_s

    def expected_speed(self, w0_rad_s: np.ndarray, u0: np.ndarray, u_next: np.ndarray,
                       dt_s: float, loop_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Rotor speeds expected ``dt_s`` after ``w0`` and how far off they may be.

        The FC holds each command for one loop period ``loop_s``; the motor stream carries
        every ``dt_s / loop_s``-th. The first period runs on ``u0``; the unseen commands in
        between are taken on the line from ``u0`` to ``u_next`` (the command sent at the
        end), and the band is what the lag passes of the gap between the two.
        """
        n = max(1, round(dt_s / loop_s))
        a = math.exp(-loop_s / self.tau_m_s)
        w = np.asarray(w0_rad_s, dtype=float)
        for k in range(n):
            u = u0 + (u_next - u0) * (k / n)
            w = self.lag_speed(w, u, loop_s)
        band = (1 - a ** (n - 1)) * 0.5 * np.abs(u_next - u0) * self.w_max_rad_s
        return w, band

    def mean_thrusts_n(self, w0_rad_s: np.ndarray, u0: np.ndarray, w1_rad_s: np.ndarray,
                       dt_s: float, loop_s: float, substeps: int = 5) -> np.ndarray:
        """Mean thrust per rotor over an interval from the speeds at both ends.

        The first loop period runs on the known ``u0``; the rest of the interval on the
        one command that brings the lag from there to the measured end speed ``w1`` (for a
        first-order lag that command is unique). The speed curve in between is integrated
        in ``substeps`` per period: a trapezoid of the end thrusts misses the curvature of
        ``w^2`` along the exponential by up to a quarter of the change (measured on
        aggressive steps: 5-10 sigma residuals)."""
        n = max(1, round(dt_s / loop_s))
        h = loop_s / substeps
        a_h = math.exp(-h / self.tau_m_s)
        w_cmd0 = np.clip(u0, 0.0, 1.0) * self.w_max_rad_s
        w = np.asarray(w0_rad_s, dtype=float).copy()
        acc = np.zeros_like(w)
        for _ in range(substeps):
            w_next = a_h * w + (1 - a_h) * w_cmd0
            acc += 0.5 * (w * w + w_next * w_next) * h
            w = w_next
        if n > 1:
            a_rest = math.exp(-(n - 1) * loop_s / self.tau_m_s)
            w_cmd = (np.asarray(w1_rad_s) - a_rest * w) / (1 - a_rest)
            for _ in range((n - 1) * substeps):
                w_next = a_h * w + (1 - a_h) * w_cmd
                acc += 0.5 * (w * w + w_next * w_next) * h
                w = w_next
        return self.kf * acc / (n * loop_s)

    def lag_speed(self, w0_rad_s: np.ndarray, u: np.ndarray, dt_s: float) -> np.ndarray:
        """Rotor speeds after ``dt_s`` under commands ``u`` (0..1) from ``w0`` (the exact
        first-order motor lag toward ``u w_max``)."""
        a = math.exp(-dt_s / self.tau_m_s)
        w_cmd = np.clip(u, 0.0, 1.0) * self.w_max_rad_s
        return a * w0_rad_s + (1 - a) * w_cmd
