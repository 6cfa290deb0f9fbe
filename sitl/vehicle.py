"""The Veg quadcopter on pybullet: rigid body, contacts and worlds; rotors from sitl.rotors.

Per physics step (1 kHz, DESIGN.md §7): the rotor model advances the four motor speeds
(first-order lag, limits, faults); each rotor's thrust ``kf w^2`` is applied at its hub, the
drag torques ``km w^2`` about body z, linear drag on the air-relative velocity (wind) and a
rotational damping; pybullet integrates and resolves contacts (ground, maze walls). State is
read back and converted to NED/FRD (sitl.frames). DIRECT mode by default, GUI optional.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from companion.airframe import Airframe
from sitl import frames
from sitl.rigid_body import BodyState, quat_to_rot
from sitl.rotors import Rotors

BODY_HALF_EXTENTS_M = (0.16, 0.16, 0.035)  # frame + arms as one box (collision and visual)
HARD_CONTACT_M_S = 0.5  # a touchdown faster than this counts as a hard contact
MOTOR_EFFICIENCY = 0.7
READ_EVERY = 5  # physics steps between state reads (see step)


class PybulletVehicle:
    """Physics backend with the same interface as :class:`sitl.lockstep.ReferenceVehicle`.

    Parameters
    ----------
    af
        Airframe.
    start_ned_m
        Initial position (NED; z = 0 is the ground).
    yaw_rad
        Initial heading.
    gui
        Open pybullet's GUI instead of DIRECT.
    """

    def __init__(self, af: Airframe, start_ned_m=(0.0, 0.0, 0.0), yaw_rad: float = 0.0,
                 gui: bool = False, world=None) -> None:
        self.af = af
        self.client = pb.connect(pb.GUI if gui else pb.DIRECT)
        c = self.client
        pb.resetSimulation(physicsClientId=c)
        pb.setGravity(0, 0, -af.gravity_m_s2, physicsClientId=c)
        pb.setTimeStep(0.001, physicsClientId=c)
        self.world = world
        if world is not None:
            world.build(c)
        else:
            plane = pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=c)
            self.ground_id = pb.createMultiBody(0, plane, physicsClientId=c)
        col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=BODY_HALF_EXTENTS_M,
                                      physicsClientId=c)
        vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=BODY_HALF_EXTENTS_M,
                                   rgbaColor=[0.15, 0.15, 0.2, 1], physicsClientId=c)
        q0 = frames.q_ned_frd_to_enu_flu(np.array([math.cos(yaw_rad / 2), 0, 0,
                                                   math.sin(yaw_rad / 2)]))
        start_enu = frames.ned_to_enu(np.asarray(start_ned_m, dtype=float))
        start_enu[2] += BODY_HALF_EXTENTS_M[2]
        self.body_id = pb.createMultiBody(
            af.mass_kg, col, vis, start_enu.tolist(), frames.wxyz_to_pb(q0), physicsClientId=c
        )
        i = af.inertia_kg_m2
        pb.changeDynamics(self.body_id, -1, localInertiaDiagonal=[i.xx, i.yy, i.zz],
                          linearDamping=0.0, angularDamping=0.0, lateralFriction=0.8,
                          restitution=0.05, physicsClientId=c)
        self.rotors = Rotors(af)
        self.rotor_pos_flu = [frames.frd_to_flu(p).tolist() for p in self.rotors.pos]
        d = af.linear_drag_kg_s
        self.d_lin = (d.x, d.y, d.z)
        rot = getattr(af, "rotational_drag_nm_s_rad", None) or {"x": 0.0, "y": 0.0, "z": 0.0}
        self.d_rot = (rot["x"], rot["y"], rot["z"])
        self._wind_enu = (0.0, 0.0, 0.0)
        self.ext_force_w = np.zeros(3)  # NED, e.g. a gust or a push in a test
        self.ext_torque_b = np.zeros(3)  # FRD
        self.hard_contacts = 0
        # one entry per collision: (NED point of contact on the other body, its body id)
        self.collision_log: list[tuple[np.ndarray, int]] = []
        self._ground_ids = {getattr(self, "ground_id", -2)} | set(
            getattr(world, "ground_ids", ()) if world is not None else ()
        )
        self._state = BodyState()
        self._vel = (0.0, 0.0, 0.0)
        self._steps = 0
        self._since_read = 0.0
        self._drag_flu = (0.0, 0.0, 0.0)
        self._damp_flu = (0.0, 0.0, 0.0)
        self._in_contact = False
        self._imu_window_s = 0.0  # state-read time since the last IMU sample
        self._read_state(0.001)
        self._acc = (0.0, 0.0, 0.0)
        self._imu_vel = self._vel  # velocity (ENU) at the last IMU sample
        self._imu_window_s = 0.0

    @property
    def collisions(self) -> int:
        """Contacts with anything but the ground (each new touch counts once)."""
        return len(self.collision_log)

    @property
    def state(self) -> BodyState:
        """Ground truth in NED/FRD (converted from pybullet when asked)."""
        if self._dirty:
            self._convert()
        return self._state

    def _read_state(self, dt: float) -> None:
        """Pull pybullet's state; keep it in ENU/FLU floats until someone asks for NED."""
        c = self.client
        self._pos, self._orn = pb.getBasePositionAndOrientation(self.body_id, physicsClientId=c)
        vel, self._ang = pb.getBaseVelocity(self.body_id, physicsClientId=c)
        self._acc = tuple((v - p) / dt for v, p in zip(vel, self._vel, strict=True))
        self._vel = vel
        self._imu_window_s += dt
        self._dirty = True

    def _convert(self) -> None:
        s = self._state
        q = frames.q_enu_flu_to_ned_frd(frames.pb_to_wxyz(self._orn))
        s.pos_m = frames.enu_to_ned(self._pos)
        s.pos_m[2] += BODY_HALF_EXTENTS_M[2]  # report the bottom of the body as the height
        s.vel_m_s = frames.enu_to_ned(self._vel)
        s.acc_m_s2 = frames.enu_to_ned(self._acc)
        s.q = q
        s.rate_rad_s = quat_to_rot(q).T @ frames.enu_to_ned(self._ang)
        s.on_ground = s.pos_m[2] > -0.005
        self._dirty = False

    def step(self, u: np.ndarray, dt: float) -> None:
        """Advance by ``dt`` (the pybullet time step) under motor commands ``u``.

        Rotors and their forces every step (1 kHz); the body state is read back, and drag
        and damping recomputed from it, every READ_EVERY steps (200 Hz: they change slowly;
        the accelerometer sees the velocity change over that interval, much as the
        MPU-9250's 92 Hz low-pass would). Plain floats in ENU/FLU on this path.
        """
        c = self.client
        b = self.body_id
        r = self.rotors
        thrust, tx, ty, tz = r.step_wrench_flu(u, dt, self.rotor_pos_flu)
        f = self._drag_flu
        pb.applyExternalForce(b, -1, (f[0], f[1], f[2] + thrust), (0.0, 0.0, 0.0),
                              pb.LINK_FRAME, physicsClientId=c)
        d = self._damp_flu
        pb.applyExternalTorque(b, -1, (d[0] + tx, d[1] + ty, d[2] + tz), pb.LINK_FRAME,
                               physicsClientId=c)
        pb.stepSimulation(physicsClientId=c)
        self._steps += 1
        self._since_read += dt
        # contacts every step: a spinning airframe's corner grazes a wall for 1-3 ms, which a
        # check at the 200 Hz read missed (a wall strike went uncounted)
        self._contacts(-self._vel[2])
        if self._steps % READ_EVERY == 0:
            self._read_state(self._since_read)
            self._since_read = 0.0
            self._update_drag()

    def _update_drag(self) -> None:
        m = pb.getMatrixFromQuaternion(self._orn)  # body FLU -> world ENU, row-major
        we = self._wind_enu
        va = (self._vel[0] - we[0], self._vel[1] - we[1], self._vel[2] - we[2])
        # air velocity and body rates in body FLU: R^T v
        vb = (m[0] * va[0] + m[3] * va[1] + m[6] * va[2],
              m[1] * va[0] + m[4] * va[1] + m[7] * va[2],
              m[2] * va[0] + m[5] * va[1] + m[8] * va[2])
        w = self._ang
        wb = (m[0] * w[0] + m[3] * w[1] + m[6] * w[2],
              m[1] * w[0] + m[4] * w[1] + m[7] * w[2],
              m[2] * w[0] + m[5] * w[1] + m[8] * w[2])
        dl, dr = self.d_lin, self.d_rot
        ef = self._ext_force_flu_body(m)
        self._drag_flu = (-dl[0] * vb[0] + ef[0], -dl[1] * vb[1] + ef[1],
                          -dl[2] * vb[2] + ef[2])
        et = self.ext_torque_b  # FRD
        self._damp_flu = (-dr[0] * wb[0] + float(et[0]), -dr[1] * wb[1] - float(et[1]),
                          -dr[2] * wb[2] - float(et[2]))

    def _ext_force_flu_body(self, m) -> tuple[float, float, float]:
        f = self.ext_force_w
        if not (f[0] or f[1] or f[2]):
            return (0.0, 0.0, 0.0)
        fe = frames.ned_to_enu(f)
        return (m[0] * fe[0] + m[3] * fe[1] + m[6] * fe[2],
                m[1] * fe[0] + m[4] * fe[1] + m[7] * fe[2],
                m[2] * fe[0] + m[5] * fe[1] + m[8] * fe[2])

    @property
    def wind_ned(self) -> np.ndarray:
        """Wind velocity (NED) the drag acts against."""
        return frames.enu_to_ned(self._wind_enu)

    @wind_ned.setter
    def wind_ned(self, v) -> None:
        self._wind_enu = tuple(frames.ned_to_enu(np.asarray(v, dtype=float)).tolist())

    def _contacts(self, vz_before: float) -> None:
        pts = pb.getContactPoints(bodyA=self.body_id, physicsClientId=self.client)
        touching = bool(pts)
        if touching and not self._in_contact:
            hits = [p for p in pts if p[2] not in self._ground_ids]
            if hits:
                # contact point tuple: [2] body B, [6] position on B (world, ENU)
                self.collision_log.append((frames.enu_to_ned(np.asarray(hits[0][6])),
                                           int(hits[0][2])))
            if vz_before > HARD_CONTACT_M_S:
                self.hard_contacts += 1
        self._in_contact = touching

    def specific_force_body(self) -> np.ndarray:
        """What an ideal accelerometer reads: R^T (a - g e3) (contacts included), a over the
        last state read (5 ms)."""
        s = self.state
        return quat_to_rot(s.q).T @ (s.acc_m_s2 - np.array([0.0, 0.0, self.af.gravity_m_s2]))

    def imu_specific_force_body(self) -> np.ndarray:
        """The accelerometer sample the FC reads: R^T (a - g e3) with a the mean acceleration
        since the previous sample, the velocity change over the FC's period. The MPU-9250
        low-passes its 1 kHz samples (DLPF 92 Hz, hal/avr/sensors.c), so what happens between
        two FC reads is in the next one; a point sample of the last 5 ms missed a touchdown's
        1-2 ms impulse whole, and VIO, integrating the IMU, went on descending through the
        floor at 0.5 m/s (``veg demo --nav vio``). The attitude is the current one: it turns
        by < 1 deg in a 10 ms period."""
        s = self.state
        if self._imu_window_s <= 0.0:
            return self.specific_force_body()
        dv = frames.enu_to_ned(np.subtract(self._vel, self._imu_vel))
        self._imu_vel, acc = self._vel, dv / self._imu_window_s
        self._imu_window_s = 0.0
        return quat_to_rot(s.q).T @ (acc - np.array([0.0, 0.0, self.af.gravity_m_s2]))

    def electrical_current_a(self, voltage_v: float) -> float:
        """Battery current drawn by the motors: sum(km w^3) / (eta V)."""
        r = self.rotors
        return sum(r.km * w * w * w for w in r._w) / (MOTOR_EFFICIENCY * max(voltage_v, 1.0))

    def close(self) -> None:
        """Disconnect from pybullet."""
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None
