"""Frame conversions between pybullet (world ENU, body FLU) and Veg (world NED, body FRD).

The one place the simulator converts frames (DESIGN.md §5). ENU -> NED swaps x/y and negates
z; FLU -> FRD negates y and z. For attitudes, q_ned_frd = Q_W (x) q_enu_flu (x) Q_B with
Q_W the rotation taking ENU coordinates to NED and Q_B taking FRD coordinates to FLU.
Quaternions are w-x-y-z here and x-y-z-w in pybullet; :func:`pb_to_wxyz` and
:func:`wxyz_to_pb` convert the order.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.rigid_body import quat_mul

_S = math.sqrt(0.5)
# Rotation by pi about the axis (1, 1, 0)/sqrt(2): maps ENU coordinates to NED.
Q_ENU_TO_NED = np.array([0.0, _S, _S, 0.0])
# Rotation by pi about x: maps FRD coordinates to FLU (its own inverse).
Q_FRD_TO_FLU = np.array([0.0, 1.0, 0.0, 0.0])


def enu_to_ned(v: np.ndarray) -> np.ndarray:
    """World vector ENU -> NED."""
    v = np.asarray(v, dtype=float)
    return np.array([v[1], v[0], -v[2]])


def ned_to_enu(v: np.ndarray) -> np.ndarray:
    """World vector NED -> ENU (the same swap: the map is its own inverse)."""
    return enu_to_ned(v)


def flu_to_frd(v: np.ndarray) -> np.ndarray:
    """Body vector FLU -> FRD."""
    v = np.asarray(v, dtype=float)
    return np.array([v[0], -v[1], -v[2]])


def frd_to_flu(v: np.ndarray) -> np.ndarray:
    """Body vector FRD -> FLU (its own inverse)."""
    return flu_to_frd(v)


def pb_to_wxyz(q_xyzw) -> np.ndarray:
    """pybullet's x-y-z-w quaternion -> w-x-y-z."""
    x, y, z, w = q_xyzw
    return np.array([w, x, y, z])


def wxyz_to_pb(q: np.ndarray) -> list[float]:
    """w-x-y-z quaternion -> pybullet's x-y-z-w."""
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def q_enu_flu_to_ned_frd(q_enu_flu: np.ndarray) -> np.ndarray:
    """Attitude (body FLU -> world ENU) -> attitude (body FRD -> world NED), w-x-y-z."""
    q = quat_mul(quat_mul(Q_ENU_TO_NED, q_enu_flu), Q_FRD_TO_FLU)
    return q / np.linalg.norm(q)


def q_ned_frd_to_enu_flu(q_ned_frd: np.ndarray) -> np.ndarray:
    """Inverse of :func:`q_enu_flu_to_ned_frd` (both fixed rotations are half turns)."""
    q = quat_mul(quat_mul(Q_ENU_TO_NED, q_ned_frd), Q_FRD_TO_FLU)
    return q / np.linalg.norm(q)
