"""A rigid-body quadcopter integrated in NumPy: the reference physics backend.

Newton-Euler in NED/FRD (DESIGN.md §5):
``m v' = R F_b + m g e3 - D_lin v`` and ``J w' = tau - w x (J w) - D_rot w``, integrated
semi-implicitly at the simulator rate, with a flat ground at z = 0. It is what the firmware
tests and the controller study fly on (fast and exactly repeatable); the pybullet backend
adds contacts with worlds and the camera.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from companion.airframe import Airframe


def quat_to_rot(q: np.ndarray) -> np.ndarray:
    """Rotation matrix (body -> world) of a w-x-y-z unit quaternion."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a (x) b."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array(
        [
            aw * bw - ax * bx - ay * by - az * bz,
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
        ]
    )


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """ZYX Euler angles -> w-x-y-z quaternion."""
    cr, sr = np.cos(roll / 2), np.sin(roll / 2)
    cp, sp = np.cos(pitch / 2), np.sin(pitch / 2)
    cy, sy = np.cos(yaw / 2), np.sin(yaw / 2)
    return np.array(
        [
            cr * cp * cy + sr * sp * sy,
            sr * cp * cy - cr * sp * sy,
            cr * sp * cy + sr * cp * sy,
            cr * cp * sy - sr * sp * cy,
        ]
    )


def quat_to_euler(q: np.ndarray) -> np.ndarray:
    """w-x-y-z quaternion -> ZYX Euler angles (roll, pitch, yaw)."""
    w, x, y, z = q
    roll = np.arctan2(2 * (w * x + y * z), 1 - 2 * (x * x + y * y))
    pitch = np.arcsin(np.clip(2 * (w * y - z * x), -1, 1))
    yaw = np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z))
    return np.array([roll, pitch, yaw])


@dataclass
class BodyState:
    """Ground-truth state: NED position/velocity, body->NED attitude, FRD body rates."""

    pos_m: np.ndarray = field(default_factory=lambda: np.zeros(3))
    vel_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    rate_rad_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    acc_m_s2: np.ndarray = field(default_factory=lambda: np.zeros(3))  # last NED acceleration
    on_ground: bool = True


class RigidBody:
    """6-DoF quadcopter body with linear and rotational drag and a flat ground."""

    def __init__(self, af: Airframe, state: BodyState | None = None) -> None:
        self.af = af
        self.m = af.mass_kg
        self.g = af.gravity_m_s2
        self.J = np.diag([af.inertia_kg_m2.xx, af.inertia_kg_m2.yy, af.inertia_kg_m2.zz])
        self.J_inv = np.linalg.inv(self.J)
        d = af.linear_drag_kg_s
        self.d_lin = np.array([d.x, d.y, d.z])
        rot = getattr(af, "rotational_drag_nm_s_rad", None) or {"x": 0.0, "y": 0.0, "z": 0.0}
        self.d_rot = np.array([rot["x"], rot["y"], rot["z"]])
        self.s = state or BodyState()
        self.contact_impulses = 0
        self.wind_ned = np.zeros(3)

    def step(self, force_b: np.ndarray, torque_b: np.ndarray, dt: float,
             ext_force_w: np.ndarray | None = None) -> None:
        """Advance by ``dt`` under body force/torque (FRD) and an optional world force (NED)."""
        s = self.s
        R = quat_to_rot(s.q)
        v_body = R.T @ (s.vel_m_s - self.wind_ned)  # drag acts on the air-relative velocity
        drag_w = R @ (-self.d_lin * v_body)
        f_w = R @ force_b + np.array([0.0, 0.0, self.m * self.g]) + drag_w
        if ext_force_w is not None:
            f_w = f_w + ext_force_w
        acc = f_w / self.m
        w = s.rate_rad_s
        w_dot = self.J_inv @ (torque_b - np.cross(w, self.J @ w) - self.d_rot * w)
        s.vel_m_s = s.vel_m_s + acc * dt
        s.rate_rad_s = w + w_dot * dt
        s.pos_m = s.pos_m + s.vel_m_s * dt
        # attitude: exact rotation by the body rate over dt
        wn = np.linalg.norm(s.rate_rad_s)
        if wn > 1e-12:
            half = 0.5 * wn * dt
            dq = np.concatenate([[np.cos(half)], np.sin(half) * s.rate_rad_s / wn])
            s.q = quat_mul(s.q, dq)
            s.q /= np.linalg.norm(s.q)
        s.acc_m_s2 = acc
        self._ground(dt)

    def _ground(self, dt: float) -> None:
        s = self.s
        if s.pos_m[2] < 0.0:
            s.on_ground = False
            return
        # flat ground at z = 0 (NED down is +): stop, damp horizontal motion, level out
        if s.vel_m_s[2] > 0.5:
            self.contact_impulses += 1
        s.pos_m[2] = 0.0
        s.vel_m_s[2] = min(s.vel_m_s[2], 0.0)
        s.vel_m_s[:2] *= max(0.0, 1.0 - 20.0 * dt)
        s.rate_rad_s *= max(0.0, 1.0 - 30.0 * dt)
        s.acc_m_s2 = np.where(s.vel_m_s == 0.0, 0.0, s.acc_m_s2)
        roll, pitch, yaw = quat_to_euler(s.q)
        k = max(0.0, 1.0 - 30.0 * dt)
        s.q = quat_from_euler(roll * k, pitch * k, yaw)
        s.on_ground = True

    def specific_force_body(self) -> np.ndarray:
        """What an ideal accelerometer reads: R^T (a - g e3)."""
        s = self.s
        a = s.acc_m_s2.copy()
        if s.on_ground:
            a = np.zeros(3)
        return quat_to_rot(s.q).T @ (a - np.array([0.0, 0.0, self.g]))
