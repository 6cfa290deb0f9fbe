"""Worlds for the simulator: a seeded maze, an open field and an indoor hall.

Every world is described in NED (x north, y east, z down; the floor is z = 0) by plain data:
wall boxes, landing pads and objects for the vision module, plus a start pose. ``build``
turns that description into pybullet bodies; the mapping and planning tests read the same
description as ground truth. All geometry and textures are made here (pybullet primitives
with procedurally generated textures); nothing is downloaded or copied from elsewhere:

* walls and floor: seeded value-noise + stripe + blob textures, dense enough in corners and
  edges for FAST/ORB feature tracking;
* people: a cylinder body (0.18 m radius) and a sphere head (1.7 m), standing against a
  wall in the maze (out of the corridor's flight line); cars: box body, box cabin, four wheels;
  backpacks: a 0.3 x 0.2 x 0.45 m box; cell phones: a 0.15 x 0.075 x 0.01 m slab on a table.
"""

from __future__ import annotations

import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.errors import VegError

WORLDS = ("maze", "field", "hall")
WALL_HEIGHT_M = 2.2
WALL_THICKNESS_M = 0.1
MIN_CORRIDOR_M = 1.2


#: Half extents (along the object's heading, across it) of what sitl.worlds.build creates.
OBJECT_FOOTPRINT_HALF_M = {"person": (0.18, 0.18), "car": (2.0, 0.85),
                           "backpack": (0.15, 0.1), "cell phone": (0.3, 0.3)}


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: centre (NED, m) and half extents (m)."""

    center: tuple[float, float, float]
    half: tuple[float, float, float]


@dataclass(frozen=True)
class LandingPad:
    """A flat, visible landing zone."""

    name: str
    center: tuple[float, float]  # north, east
    half_size_m: float = 0.4


@dataclass(frozen=True)
class WorldObject:
    """Something the vision module should find (COCO class name)."""

    cls: str  # person | car | backpack | cell phone
    center: tuple[float, float, float]  # NED of the object's centre
    yaw_rad: float = 0.0


@dataclass
class World:
    """A world as data (NED)."""

    name: str
    seed: int
    size_m: tuple[float, float]  # north, east extent from the origin corner
    walls: list[Box] = field(default_factory=list)
    pads: list[LandingPad] = field(default_factory=list)
    objects: list[WorldObject] = field(default_factory=list)
    start: tuple[float, float, float] = (0.0, 0.0, 0.0)  # north, east, yaw
    goal: tuple[float, float] | None = None
    cell_m: float = 0.0  # maze cell size (0 for open worlds)
    ground_ids: tuple[int, ...] = ()
    # body id -> index in ``objects`` once built (build), to name what a collision hit
    object_bodies: dict[int, int] = field(default_factory=dict, repr=False, compare=False)

    def occupancy(self, resolution_m: float = 0.1) -> np.ndarray:
        """Ground-truth 2-D occupancy (True = wall) at ``resolution_m`` over ``size_m``."""
        n = math.ceil(self.size_m[0] / resolution_m)
        e = math.ceil(self.size_m[1] / resolution_m)
        grid = np.zeros((n, e), dtype=bool)
        for w in self.walls:
            (cx, cy, _), (hx, hy, _) = w.center, w.half
            i0, i1 = int((cx - hx) / resolution_m), math.ceil((cx + hx) / resolution_m)
            j0, j1 = int((cy - hy) / resolution_m), math.ceil((cy + hy) / resolution_m)
            grid[max(i0, 0):max(i1, 0), max(j0, 0):max(j1, 0)] = True
        return grid

    def obstacles(self, resolution_m: float = 0.1) -> np.ndarray:
        """Ground-truth 2-D occupancy of walls *and* objects (their footprints, as built by
        sitl.worlds.build: a person a 0.18 m disc, seen as its square; a car 4.0 x 1.7 m; a
        backpack 0.3 x 0.2 m; a phone's table 0.6 x 0.6 m)."""
        grid = self.occupancy(resolution_m)
        n_idx, e_idx = np.meshgrid((np.arange(grid.shape[0]) + 0.5) * resolution_m,
                                   (np.arange(grid.shape[1]) + 0.5) * resolution_m,
                                   indexing="ij")
        for obj in self.objects:
            along, across = OBJECT_FOOTPRINT_HALF_M[obj.cls]
            yaw = 0.0 if obj.cls == "cell phone" else obj.yaw_rad  # the table is not turned
            dn, de = n_idx - obj.center[0], e_idx - obj.center[1]
            u = dn * math.cos(yaw) + de * math.sin(yaw)
            v = -dn * math.sin(yaw) + de * math.cos(yaw)
            grid |= (np.abs(u) <= along + resolution_m / 2) & \
                    (np.abs(v) <= across + resolution_m / 2)
        return grid

    def build(self, client: int) -> None:
        """Create the world's bodies in a pybullet client (and fill ``object_bodies``)."""
        from sitl.worlds.build import build_world

        self.object_bodies = {}
        self.ground_ids = build_world(self, client, self.object_bodies)

    def body_kind(self, body_id: int) -> str:
        """What a body of the built world is: an object's class, else "wall"."""
        k = self.object_bodies.get(body_id)
        return self.objects[k].cls if k is not None else "wall"


def maze(seed: int = 0, cells: tuple[int, int] = (6, 6), cell_m: float = 1.5) -> World:
    """A perfect maze (one path between any two cells, with dead ends) by seeded DFS.

    Corridors are ``cell_m - WALL_THICKNESS_M`` wide (>= 1.2 m). Start in the first cell,
    goal in the last; landing pads in three dead ends; objects along the corridors.
    """
    if cell_m - WALL_THICKNESS_M < MIN_CORRIDOR_M:
        raise VegError(f"maze cell {cell_m} m leaves corridors narrower than {MIN_CORRIDOR_M} m")
    rng = np.random.default_rng(seed)
    rows, cols = cells
    # walls between cells: h[r][c] = wall south of (r, c) ... as sets of open passages
    visited = np.zeros(cells, dtype=bool)
    open_pass: set[tuple[tuple[int, int], tuple[int, int]]] = set()
    stack = [(0, 0)]
    visited[0, 0] = True
    while stack:
        r, c = stack[-1]
        nbrs = [(r + dr, c + dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
                if 0 <= r + dr < rows and 0 <= c + dc < cols and not visited[r + dr, c + dc]]
        if not nbrs:
            stack.pop()
            continue
        nxt = nbrs[int(rng.integers(len(nbrs)))]
        open_pass.add(((r, c), nxt))
        open_pass.add((nxt, (r, c)))
        visited[nxt] = True
        stack.append(nxt)
    t = WALL_THICKNESS_M / 2
    hz = WALL_HEIGHT_M / 2
    walls: list[Box] = []
    # outer walls
    walls += [Box((rows * cell_m / 2, 0.0, -hz), (rows * cell_m / 2 + t, t, hz)),
              Box((rows * cell_m / 2, cols * cell_m, -hz), (rows * cell_m / 2 + t, t, hz)),
              Box((0.0, cols * cell_m / 2, -hz), (t, cols * cell_m / 2 + t, hz)),
              Box((rows * cell_m, cols * cell_m / 2, -hz), (t, cols * cell_m / 2 + t, hz))]
    for r in range(rows):
        for c in range(cols):
            if r + 1 < rows and ((r, c), (r + 1, c)) not in open_pass:  # wall on the north side
                walls.append(Box(((r + 1) * cell_m, (c + 0.5) * cell_m, -hz),
                                 (t, cell_m / 2 + t, hz)))
            if c + 1 < cols and ((r, c), (r, c + 1)) not in open_pass:  # wall on the east side
                walls.append(Box(((r + 0.5) * cell_m, (c + 1) * cell_m, -hz),
                                 (cell_m / 2 + t, t, hz)))
    degree = {(r, c): 0 for r in range(rows) for c in range(cols)}
    for a, _ in open_pass:
        degree[a] += 1
    dead_ends = [cell for cell, d in degree.items() if d == 1 and cell != (0, 0)]
    others = [cell for cell, d in degree.items() if d > 1 and cell != (0, 0)]
    pad_cells_list = [dead_ends[k] for k in rng.permutation(len(dead_ends))]
    pad_cells_list += [others[k] for k in rng.permutation(len(others))]  # if few dead ends
    pad_cells_list = pad_cells_list[:3]
    pads = [LandingPad(f"pad{i + 1}", ((r + 0.5) * cell_m, (c + 0.5) * cell_m))
            for i, (r, c) in enumerate(pad_cells_list)]
    pad_cells = set(pad_cells_list)
    free = [cell for cell in degree if cell not in pad_cells and cell != (0, 0)]
    rng.shuffle(free)
    classes = ["person", "person", "backpack", "cell phone", "person", "backpack"]
    objects = []
    for cls, (r, c) in zip(classes, free, strict=False):
        # stand against one of the cell's walls, out of the corridor (the flight line)
        walls_here = [(dr, dc) for dr, dc in ((1, 0), (-1, 0), (0, 1), (0, -1))
                      if ((r, c), (r + dr, c + dc)) not in open_pass]
        dr, dc = walls_here[int(rng.integers(len(walls_here)))]
        along = float(rng.uniform(-0.3, 0.3))
        n = (r + 0.5) * cell_m + dr * 0.5 + (along if dr == 0 else 0.0)
        e = (c + 0.5) * cell_m + dc * 0.5 + (along if dc == 0 else 0.0)
        objects.append(WorldObject(cls, (n, e, -_object_half_height(cls)),
                                   float(rng.uniform(-math.pi, math.pi))))
    return World("maze", seed, (rows * cell_m, cols * cell_m), walls, pads, objects,
                 start=(0.5 * cell_m, 0.5 * cell_m, 0.0),
                 goal=((rows - 0.5) * cell_m, (cols - 0.5) * cell_m), cell_m=cell_m)


def _object_half_height(cls: str) -> float:
    # centre height above the floor; a phone lies on a 0.74 m table
    return {"person": 0.85, "car": 0.7, "backpack": 0.225, "cell phone": 0.745}[cls]


def field_world(seed: int = 0) -> World:
    """An open 30 x 30 m field with cars, people and pads; no walls."""
    rng = np.random.default_rng(seed)
    objects = []
    for cls, count in (("car", 3), ("person", 5), ("backpack", 3), ("cell phone", 2)):
        for _ in range(count):
            n, e = rng.uniform(4, 26, 2)
            objects.append(WorldObject(cls, (float(n), float(e), -_object_half_height(cls)),
                                       float(rng.uniform(-math.pi, math.pi))))
    pads = [LandingPad("pad1", (3.0, 3.0)), LandingPad("pad2", (27.0, 5.0)),
            LandingPad("pad3", (15.0, 27.0))]
    return World("field", seed, (30.0, 30.0), [], pads, objects, start=(2.0, 2.0, 0.0))


def hall_world(seed: int = 0) -> World:
    """An indoor hall, 16 x 12 m, walls and a few pillars, people and backpacks."""
    rng = np.random.default_rng(seed)
    t, hz = WALL_THICKNESS_M / 2, WALL_HEIGHT_M / 2
    n, e = 16.0, 12.0
    walls = [Box((n / 2, 0, -hz), (n / 2, t, hz)), Box((n / 2, e, -hz), (n / 2, t, hz)),
             Box((0, e / 2, -hz), (t, e / 2, hz)), Box((n, e / 2, -hz), (t, e / 2, hz))]
    for pn, pe in ((5.0, 4.0), (5.0, 8.0), (11.0, 4.0), (11.0, 8.0)):
        walls.append(Box((pn, pe, -hz), (0.25, 0.25, hz)))
    objects = []
    for cls, count in (("person", 4), ("backpack", 2), ("cell phone", 2)):
        for _ in range(count):
            pn, pe = rng.uniform(1.5, n - 1.5), rng.uniform(1.5, e - 1.5)
            objects.append(WorldObject(cls, (float(pn), float(pe), -_object_half_height(cls)),
                                       float(rng.uniform(-math.pi, math.pi))))
    pads = [LandingPad("pad1", (2.0, 2.0)), LandingPad("pad2", (14.0, 10.0))]
    return World("hall", seed, (n, e), walls, pads, objects, start=(1.5, 1.5, 0.0))


def make_world(name: str, seed: int = 0) -> World:
    """The named world for a seed; unknown names raise a VegError listing the valid ones."""
    if name == "maze":
        return maze(seed)
    if name == "field":
        return field_world(seed)
    if name == "hall":
        return hall_world(seed)
    raise VegError(f"unknown world {name!r}; valid worlds: {', '.join(WORLDS)}")


def texture_dir() -> Path:
    """Where generated textures are cached (per user, outside the repository)."""
    d = Path(tempfile.gettempdir()) / "veg-textures"
    d.mkdir(parents=True, exist_ok=True)
    return d
