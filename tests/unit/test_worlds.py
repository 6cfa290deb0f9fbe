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
