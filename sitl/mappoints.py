"""Ground-truth map points: what a VIO front end would triangulate on the walls in view.

For building and testing the mapping module before (and beside) VIO: rays from a camera
position go out over a horizontal field of view until they meet a wall or an object (person,
car, backpack, table) of the world's ground-truth obstacles; each meeting point becomes a
landmark on its surface at a random height, with seeded Gaussian noise. Floor points
(landmarks on the ground texture) are added between the camera and the wall, as a real
front end sees them too, and on rays that meet nothing within range (open ground), so that
free space is seen where there is no wall to see.
"""

from __future__ import annotations

import math

import numpy as np

from sitl.worlds import World

_OCCUPANCY: dict[tuple[int, float], tuple[World, np.ndarray]] = {}


def _occupancy(world: World, resolution_m: float) -> np.ndarray:
    """The world's ground-truth obstacles, rasterised once per world and resolution."""
    key = (id(world), resolution_m)
    hit = _OCCUPANCY.get(key)
    if hit is None or hit[0] is not world:  # keep the world alive so its id is not reused
        hit = _OCCUPANCY[key] = (world, world.obstacles(resolution_m))
    return hit[1]


def visible_wall_points(world: World, camera_ne: tuple[float, float], yaw_rad: float,
                        rng: np.random.Generator, n_rays: int = 120, fov_rad: float = 1.6,
                        max_range_m: float = 6.0, noise_m: float = 0.03,
                        floor_fraction: float = 0.2, resolution_m: float = 0.05,
                        open_rng: np.random.Generator | None = None) -> np.ndarray:
    """(k, 3) NED landmarks seen from ``camera_ne`` looking along ``yaw_rad``; the floor
    points of rays that meet nothing are drawn from ``open_rng`` when given (so that the
    wall points of a seeded world do not depend on how much open ground is in view)."""
    occ = _occupancy(world, resolution_m)
    rows, cols = occ.shape
    out = []
    step = resolution_m * 0.5
    for a in yaw_rad + rng.uniform(-fov_rad / 2, fov_rad / 2, n_rays):
        dn, de = math.cos(a), math.sin(a)
        r = 0.0
        while r < max_range_m:
            r += step
            n, e = camera_ne[0] + r * dn, camera_ne[1] + r * de
            i, j = int(n / resolution_m), int(e / resolution_m)
            if not (0 <= i < rows and 0 <= j < cols):
                break
            if occ[i, j]:
                up = rng.uniform(0.1, 2.1)
                out.append((n, e, -up))
                if rng.random() < floor_fraction:
                    f = rng.uniform(0.2, 0.9) * r
                    out.append((camera_ne[0] + f * dn, camera_ne[1] + f * de, 0.0))
                break
        else:  # nothing within range (open ground, a long hall): the floor is still seen
            f = (open_rng or rng).uniform(0.3, 1.0) * max_range_m
            out.append((camera_ne[0] + f * dn, camera_ne[1] + f * de, 0.0))
    pts = np.asarray(out, dtype=float).reshape(-1, 3)
    return pts + rng.normal(0.0, noise_m, pts.shape)
