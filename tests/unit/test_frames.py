"""Frame conversions: round trips, and agreement with the rotation matrices."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from sitl import frames
from sitl.rigid_body import quat_from_euler, quat_to_euler, quat_to_rot

vec = st.lists(st.floats(-100, 100), min_size=3, max_size=3).map(np.array)
angles = st.tuples(st.floats(-3.1, 3.1), st.floats(-1.5, 1.5), st.floats(-3.1, 3.1))


@given(vec)
def test_vector_round_trips(v):
    assert np.allclose(frames.ned_to_enu(frames.enu_to_ned(v)), v)
    assert np.allclose(frames.frd_to_flu(frames.flu_to_frd(v)), v)


def test_axes():
    east, north, up = np.eye(3)
    assert np.allclose(frames.enu_to_ned(north), [1, 0, 0])
    assert np.allclose(frames.enu_to_ned(east), [0, 1, 0])
    assert np.allclose(frames.enu_to_ned(up), [0, 0, -1])
    assert np.allclose(frames.flu_to_frd([0, 1, 0]), [0, -1, 0])  # left -> -right


@settings(max_examples=100)
@given(angles, vec)
def test_attitude_conversion_agrees_with_vectors(a, v_body_frd):
    q_ned = quat_from_euler(*a)
    q_enu = frames.q_ned_frd_to_enu_flu(q_ned)
    # rotating a body vector in either convention gives the same physical vector
    w_ned = quat_to_rot(q_ned) @ v_body_frd
    w_enu = quat_to_rot(q_enu) @ frames.frd_to_flu(v_body_frd)
    assert np.allclose(frames.enu_to_ned(w_enu), w_ned, atol=1e-9)
    back = frames.q_enu_flu_to_ned_frd(q_enu)
    assert np.allclose(quat_to_rot(back), quat_to_rot(q_ned), atol=1e-9)


def test_level_north_facing_is_identity_in_ned():
    # pybullet identity: body x east... a FLU body facing north is yaw +90 deg in ENU
    q_enu = np.array([np.cos(np.pi / 4), 0, 0, np.sin(np.pi / 4)])
    q_ned = frames.q_enu_flu_to_ned_frd(q_enu)
    assert np.allclose(quat_to_euler(q_ned), [0, 0, 0], atol=1e-9)


def test_pybullet_quaternion_order():
    q = np.array([0.9, 0.1, 0.2, 0.3])
    assert frames.wxyz_to_pb(q) == [0.1, 0.2, 0.3, 0.9]
    assert np.allclose(frames.pb_to_wxyz(frames.wxyz_to_pb(q)), q)
