"""Tracking: stable ids through motion and misses, none for a one-frame blip; the ground
position of a box from the camera model."""

from __future__ import annotations

import math

import numpy as np

from companion.vision.detector import Detection
from companion.vision.tracker import Tracker, ground_position


def _frames():
    for k in range(12):
        dets = [Detection("person", 0.9, (10 + 4 * k, 50, 40 + 4 * k, 120)),
                Detection("car", 0.8, (200 - 5 * k, 100, 280 - 5 * k, 150))]
        if k in (5, 6):
            dets = dets[1:]  # the person is missed for two frames
        if k == 3:
            dets.append(Detection("person", 0.4, (300, 10, 310, 30)))  # a one-frame blip
        yield k, dets


def test_tracks_keep_their_ids_through_motion_and_misses():
    tracker = Tracker()
    ids: dict[str, set[int]] = {"person": set(), "car": set()}
    blip = []
    for k, dets in _frames():
        for td in tracker.update(dets):
            if td.det.conf == 0.4:
                blip.append(td.track_id)
            elif k >= 1:  # confirmed from the second frame on
                ids[td.det.cls].add(td.track_id)
    assert len(ids["person"]) == 1 and len(ids["car"]) == 1
    assert ids["person"] != ids["car"] and 0 not in ids["person"] | ids["car"]
    assert blip == [0]  # never confirmed, never given an id


def test_ground_position_inverts_the_projection():
    from sitl.camera import CameraModel

    cam = CameraModel()
    pitch = math.radians(30)  # looking north, 30 deg down, from 2 m
    fwd = np.array([math.cos(pitch), 0.0, math.sin(pitch)])
    right = np.array([0.0, 1.0, 0.0])
    down = np.cross(fwd, right)
    r_ned_cam = np.column_stack([right, down, fwd])
    cam_ned = np.array([0.0, 0.0, -2.0])
    foot = np.array([3.0, 0.8, 0.0])
    pc = r_ned_cam.T @ (foot - cam_ned)
    u, v = (cam.K @ (pc / pc[2]))[:2]
    p = ground_position((u - 10, v - 60, u + 10, v), cam.K, r_ned_cam, cam_ned)
    assert np.allclose(p, foot, atol=1e-6)
    above = ground_position((u - 10, 0, u + 10, 1), cam.K, r_ned_cam,
                            np.array([0.0, 0.0, -2.0]), max_range_m=5.0)
    assert np.isnan(above).all()  # a ray near the top of the image: beyond 5 m or the sky
