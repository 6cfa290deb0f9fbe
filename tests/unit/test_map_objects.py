"""Objects the detector sees as obstacles in the occupancy grid (companion.mapping.objects)."""

from __future__ import annotations

import math

import numpy as np

from companion.mapping.grid import GridSpec, OccupancyGrid
from companion.mapping.objects import FOOTPRINT_RADIUS_M, footprints
from companion.vision.detector import Detection
from sitl.camera import CameraModel, camera_pose_ned

MODEL = CameraModel(320, 240)
LEVEL_NORTH = np.array([1.0, 0.0, 0.0, 0.0])  # w x y z: level, facing north


def _box_standing_at(n, e, cam, r_ned_cam, height_m=1.7, half_width_m=0.2):
    """The pixel box of an upright object whose near edge meets the floor at (n, e)."""
    def pixel(p):
        x = r_ned_cam.T @ (np.asarray(p, float) - cam)
        u = MODEL.K @ (x / x[2])
        return u[0], u[1]

    u0, v0 = pixel((n, e, 0.0))
    _, v1 = pixel((n, e, -height_m))
    du = half_width_m * MODEL.K[0, 0] / (n - cam[0])
    return (u0 - du, v1, u0 + du, v0)


def test_a_person_seen_becomes_a_footprint_behind_where_it_meets_the_floor():
    cam, r = camera_pose_ned(np.array([0.0, 0.0, -1.2]), LEVEL_NORTH)
    front = 4.0 - FOOTPRINT_RADIUS_M["person"]  # the near side of a person centred at n = 4
    dets = [Detection("person", 0.9, _box_standing_at(front, 0.0, cam, r)),
            Detection("person", 0.3, _box_standing_at(front, 0.0, cam, r)),  # unsure
            Detection("backpack", 0.9, _box_standing_at(2.0, 0.0, cam, r, 0.45)),  # low
            Detection("person", 0.9, (150.0, 10.0, 170.0, 100.0))]  # above the horizon
    got = footprints(dets, MODEL.K, r, cam, (MODEL.width, MODEL.height))
    assert len(got) == 1
    cls, n, e, radius = got[0]
    assert cls == "person" and radius == FOOTPRINT_RADIUS_M["person"]
    assert math.hypot(n - 4.0, e) < 0.05
    # 2 m away, its head over its axis: the feet below the frame
    x1, y1, x2, _ = _box_standing_at(2.0, 0.0, cam, r)
    near = Detection("person", 0.9, (x1, y1, x2, float(MODEL.height)))
    ((_, n, e, _),) = footprints([near], MODEL.K, r, cam, (320, 240))  # placed from its top
    assert math.hypot(n - 2.0, e) < 0.1
    tiny = Detection("person", 0.9, (x1, 110.0, x2, float(MODEL.height)))  # top too low
    assert footprints([tiny], MODEL.K, r, cam, (320, 240)) == []
    short = Detection("person", 0.9, _box_standing_at(front, 0.0, cam, r, height_m=0.6))
    assert footprints([short], MODEL.K, r, cam, (320, 240)) == []  # not a person's height


def test_far_sightings_are_not_obstacles():
    cam, r = camera_pose_ned(np.array([0.0, 0.0, -1.2]), LEVEL_NORTH)
    far = Detection("person", 0.9, _box_standing_at(9.0, 0.0, cam, r))
    assert footprints([far], MODEL.K, r, cam, (MODEL.width, MODEL.height)) == []


def test_an_object_is_an_obstacle_after_as_many_sightings_as_a_wall_needs_hits():
    grid = OccupancyGrid(GridSpec(size_m=(4.0, 4.0)), occupied_logodds=1.2)  # two hits
    marked = grid.mark_footprint(2.0, 2.0, 0.2)
    assert marked >= 9 and not grid.occupied().any()  # one sighting: not yet
    grid.mark_footprint(2.0, 2.0, 0.2)
    occ = grid.occupied()
    assert occ.sum() == marked and occ[grid.cell(2.0, 2.0)]
    rr, cc = np.nonzero(occ)
    for r, c in zip(rr, cc, strict=True):
        assert math.dist(grid.center(r, c), (2.0, 2.0)) <= 0.2
    assert grid.mark_footprint(9.0, -5.0, 0.2) == 0  # off the map: nothing, no error
    assert grid.mark_footprint(-0.1, 2.0, 0.2) > 0  # half on it: the half on it


def test_a_footprint_behind_a_mapped_wall_is_refused():
    from companion.mapping.navigator import Navigator

    grid = OccupancyGrid(GridSpec(size_m=(6.0, 6.0)))
    grid.logodds[grid.cell(3.0, 0.0)[0], :] = 3.0  # a wall across at n = 3 m
    nav = Navigator(grid)
    assert nav.add_object(4.0, 3.0, 0.2, seen_from_ne=(1.0, 3.0)) == 0  # behind it
    assert not grid.occupied()[grid.cell(4.0, 3.0)]
    assert nav.add_object(2.0, 3.0, 0.2, seen_from_ne=(1.0, 3.0)) > 0  # before it
    assert nav.add_object(2.6, 4.0, 0.2, seen_from_ne=(1.0, 4.0)) > 0  # against it


def test_what_the_detector_sees_in_a_frame_goes_into_the_navigators_map():
    from companion.mapping.navigator import Navigator
    from companion.mapping.objects import mark_seen_objects

    cam, r = camera_pose_ned(np.array([0.0, 2.0, -1.2]), LEVEL_NORTH)
    box = _box_standing_at(3.8, 2.0, cam, r)

    class OnePerson:  # a detector that sees one person standing 4 m ahead
        def detect(self, image):
            assert image.shape == (240, 320, 3)
            return [Detection("person", 0.9, box), Detection("backpack", 0.9, box)]

    grid = OccupancyGrid(GridSpec(size_m=(6.0, 4.0)), occupied_logodds=1.2)
    nav = Navigator(grid)
    frame = np.zeros((240, 320, 3), np.uint8)
    assert mark_seen_objects(nav, OnePerson(), frame, MODEL.K, r, cam) == 1
    assert not grid.occupied().any()  # one sighting of two
    assert mark_seen_objects(nav, OnePerson(), frame, MODEL.K, r, cam) == 1
    assert grid.occupied()[grid.cell(4.0, 2.0)] and nav.map_version == 2
