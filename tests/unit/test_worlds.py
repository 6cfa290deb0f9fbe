"""Worlds: seeded, corridors wide enough, pads reachable, everything inside the bounds."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from companion.errors import VegError
from sitl.worlds import MIN_CORRIDOR_M, WORLDS, make_world, maze


def test_maze_is_seeded_and_seeds_differ():
    a, b, c = maze(3), maze(3), maze(4)
    assert a.walls == b.walls and a.objects == b.objects
    assert a.walls != c.walls


@pytest.mark.parametrize("seed", range(5))
def test_maze_corridors_and_connectivity(seed):
    w = maze(seed)
    assert w.cell_m - 0.1 >= MIN_CORRIDOR_M
    grid = w.occupancy(0.05)
    free = ~grid
    # inflate walls by half the minimum corridor less a margin: free space stays connected
    clearance = ndimage.distance_transform_edt(free) * 0.05
    passable = clearance > 0.5
    labels, _ = ndimage.label(passable)
    to_cell = lambda n, e: (int(n / 0.05), int(e / 0.05))  # noqa: E731
    start = labels[to_cell(*w.start[:2])]
    assert start != 0
    assert labels[to_cell(*w.goal)] == start
    for pad in w.pads:
        assert labels[to_cell(*pad.center)] == start
    # a perfect maze has dead ends
    assert len(w.pads) == 3


@pytest.mark.parametrize("name", WORLDS)
def test_every_world_builds_in_pybullet(name):
    import pybullet as pb

    w = make_world(name, 1)
    cid = pb.connect(pb.DIRECT)
    try:
        w.build(cid)
        assert pb.getNumBodies(physicsClientId=cid) > len(w.objects)  # walls are compounds
    finally:
        pb.disconnect(cid)
    classes = {o.cls for o in w.objects}
    assert {"person", "backpack", "cell phone"} <= classes
    for o in w.objects:
        assert 0 <= o.center[0] <= w.size_m[0] and 0 <= o.center[1] <= w.size_m[1]
        assert o.center[2] < 0  # above the floor (NED)


def test_unknown_world_lists_the_valid_ones():
    with pytest.raises(VegError, match="valid worlds: maze, field, hall"):
        make_world("moon")


def test_textures_have_features():
    import cv2

    from sitl.worlds.build import make_texture

    img = make_texture(5)
    corners = cv2.FastFeatureDetector_create(threshold=20).detect(
        cv2.cvtColor(img, cv2.COLOR_BGR2GRAY))
    assert len(corners) > 50
    assert not np.array_equal(img, make_texture(6))


def test_clothes_are_seeded_in_their_colour_and_have_corners():
    import cv2

    from sitl.worlds.build import make_cloth_texture

    red = (0.8, 0.2, 0.2, 1)
    img = make_cloth_texture(3, red)
    assert np.array_equal(img, make_cloth_texture(3, red))
    assert not np.array_equal(img, make_cloth_texture(4, red))
    # the garment's colour dominates (BGR): the person is still "a red person"
    b, _, r = np.median(img.reshape(-1, 3), axis=0)
    assert r > b
    grey = cv2.cvtColor(img, cv2.COLOR_BGR2GRAY)
    corners = cv2.goodFeaturesToTrack(grey, 200, 0.01, 5)
    assert corners is not None and len(corners) > 20


def test_a_rendered_person_shows_corners_to_track():
    """VIO can only map what has corners: a person's pixels in a rendered frame carry some
    (a flat-coloured cylinder carried none: the map never held people)."""
    import cv2
    import pybullet as pb

    from sitl.detection_data import RenderConfig, _look
    from sitl.worlds.build import build_world

    client = pb.connect(pb.DIRECT)
    try:
        world = make_world("maze", 0)
        bodies: dict[int, int] = {}
        build_world(world, client, object_bodies=bodies)
        person = next(k for k, o in enumerate(world.objects) if o.cls == "person")
        n, e, _ = world.objects[person].center
        cfg = RenderConfig(width=640, height=480)
        ids = [b for b, k in bodies.items() if k == person]
        views = []  # from 1.5 m on each side (walls hide some)
        for dn, de in ((-1.5, 0), (1.5, 0), (0, -1.5), (0, 1.5)):
            img, seg, _ = _look(client, (n + dn, e + de, -1.0), (n, e, -1.0), 0.0, cfg, {})
            mask = np.isin(seg & ((1 << 24) - 1), ids) & (seg >= 0)
            views.append((int(mask.sum()), img, mask))
        _, img, mask = max(views, key=lambda v: v[0])
    finally:
        pb.disconnect(client)
    # corners inside the body, not on its outline against the background
    mask = cv2.erode(mask.astype(np.uint8) * 255, np.ones((9, 9), np.uint8))
    assert (mask > 0).sum() > 2000, "the person is in view"
    corners = cv2.goodFeaturesToTrack(cv2.cvtColor(img, cv2.COLOR_BGR2GRAY), 500, 0.01, 5,
                                      mask=mask)
    assert corners is not None and len(corners) >= 10
