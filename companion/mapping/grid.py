"""2-D probabilistic occupancy grid from sparse 3-D map points (VIO landmarks).

Each cell holds the log-odds of being occupied (Thrun, Burgard & Fox, *Probabilistic
Robotics*, 2005, §9.2: l += l_hit on a hit, l += l_miss along the ray, clamped). Points in
the height band are hits; the cells a camera ray crosses on its way to a point are misses,
so a spurious point in a corridor is cleared again by the rays that later pass through it,
while a wall seen once stays: nothing decays without evidence. A cell never observed keeps
l = 0 exactly and is *unknown*; planning is optimistic through unknown space and replans as
the map grows. Inflation by the vehicle radius + margin uses the Euclidean distance
transform (scipy.ndimage.distance_transform_edt).

Cells: row = north index, col = east index, cell (0, 0) has its corner at ``origin_ne``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.ndimage import distance_transform_edt
from skimage.draw import line as raster_line

from companion.errors import VegError


@dataclass(frozen=True)
class GridSpec:
    """Where the grid lies and how fine it is."""

    origin_ne: tuple[float, float] = (0.0, 0.0)  # north, east of the corner of cell (0, 0) [m]
    size_m: tuple[float, float] = (10.0, 10.0)  # north, east extent [m]
    cell_m: float = 0.1
    band_up_m: tuple[float, float] = (0.3, 2.0)  # heights above the origin that are obstacles

    @property
    def shape(self) -> tuple[int, int]:
        """(rows, cols) of the grid."""
        return (math.ceil(self.size_m[0] / self.cell_m), math.ceil(self.size_m[1] / self.cell_m))


L_HIT = 0.85  # log(0.7 / 0.3): one hit makes a cell occupied
L_MISS = -0.4  # log(0.4 / 0.6): about three passing rays clear one spurious hit
L_MIN, L_MAX = -2.0, 3.5
L_OCCUPIED = 0.5


class OccupancyGrid:
    """Log-odds occupancy grid updated from map points and the camera position."""

    def __init__(self, spec: GridSpec = GridSpec(), occupied_logodds: float = L_OCCUPIED) -> None:
        if not spec.cell_m > 0:
            raise VegError(f"occupancy grid: cell size {spec.cell_m} m must be > 0")
        self.spec = spec
        self.occupied_logodds = occupied_logodds  # 0.5: one hit is a wall; 1.2: two
        self.logodds = np.zeros(spec.shape, dtype=np.float32)
        self.outside = 0  # points that fell outside the grid

    def cell(self, n_m: float, e_m: float) -> tuple[int, int]:
        """(row, col) of a north/east position (may be outside the grid)."""
        o, c = self.spec.origin_ne, self.spec.cell_m
        return math.floor((n_m - o[0]) / c), math.floor((e_m - o[1]) / c)

    def center(self, row: float, col: float) -> tuple[float, float]:
        """North/east of a cell's centre (a fractional row/column: the point between)."""
        o, c = self.spec.origin_ne, self.spec.cell_m
        return o[0] + (row + 0.5) * c, o[1] + (col + 0.5) * c

    def inside(self, row: int, col: int) -> bool:
        """Is (row, col) a cell of this grid?"""
        rows, cols = self.logodds.shape
        return 0 <= row < rows and 0 <= col < cols

    def update(self, points_ned: np.ndarray, camera_ned: tuple[float, float, float],
               free_ends_ned: np.ndarray | None = None) -> int:
        """Fuse one set of map points seen from ``camera_ned``; returns the hits used.
        ``free_ends_ned``: ends of rays that are free space only (no hit at the end: a
        landmark whose depth is uncertain, the ray cut short of it); weaker evidence than
        a point's own ray, they clear only cells with no hit yet (a ray to a point placed
        too far went through walls seen once and erased them).

        Every ray clears the cells it crosses; only points inside the height band are hits
        (floor and ceiling points carve free space but no walls). A hit is placed half a
        cell beyond its landmark along the ray: a landmark lies on a surface facing the
        camera, and a face on a cell boundary would otherwise, with half its noisy points
        on the near side, thicken by a cell (a 0.8 m gap beside an object closed at the
        navigator's radius). Non-finite points are skipped.
        """
        pts = np.asarray(points_ned, dtype=float).reshape(-1, 3)
        lo, hi = self.spec.band_up_m
        cam = self.cell(camera_ned[0], camera_ned[1])
        miss = np.zeros(self.logodds.shape, dtype=bool)
        hit = np.zeros(self.logodds.shape, dtype=bool)
        used = 0
        push = 0.5 * self.spec.cell_m
        for n, e, d in pts:
            if not (math.isfinite(n) and math.isfinite(e) and math.isfinite(d)):
                continue
            in_band = lo <= -d <= hi
            if in_band:  # the surface the landmark lies on: half a cell beyond it (notes)
                dn, de = n - camera_ned[0], e - camera_ned[1]
                k = push / max(math.hypot(dn, de), 1e-9)
                n, e = n + k * dn, e + k * de
            r, c = self.cell(n, e)
            # the ray's cells before the end point are free; the end point is the landmark
            miss[self._ray_before(cam, r, c)] = True
            if not self.inside(r, c):
                self.outside += 1
                continue
            if in_band:
                hit[r, c] = True
                used += 1
        if free_ends_ned is not None:  # weaker evidence: it never clears a hit
            free = np.zeros(self.logodds.shape, dtype=bool)
            for n, e, _ in np.asarray(free_ends_ned, dtype=float).reshape(-1, 3):
                if not (math.isfinite(n) and math.isfinite(e)):
                    continue
                free[self._ray_before(cam, *self.cell(n, e))] = True
            miss |= free & (self.logodds <= 0.0)
        miss &= ~hit
        self.logodds[miss] = np.maximum(self.logodds[miss] + L_MISS, L_MIN)
        self.logodds[hit] = np.minimum(self.logodds[hit] + L_HIT, L_MAX)
        return used

    def _ray_before(self, cam: tuple[int, int], r: int, c: int) -> tuple[np.ndarray, np.ndarray]:
        """The cells of the ray from ``cam`` to (r, c) before (r, c), inside the grid."""
        rows, cols = self.logodds.shape
        rr, cc = raster_line(cam[0], cam[1], r, c)
        rr, cc = rr[:-1], cc[:-1]
        keep = (rr >= 0) & (rr < rows) & (cc >= 0) & (cc < cols)
        return rr[keep], cc[keep]

    def _disc(self, n_m: float, e_m: float, radius_m: float) -> tuple[np.ndarray, np.ndarray]:
        """(rows, cols) of the cells whose centres lie within ``radius_m`` of (n, e)."""
        r0, c0 = self.cell(n_m, e_m)
        k = math.ceil(radius_m / self.spec.cell_m)
        rows, cols = self.logodds.shape
        r_lo, c_lo = max(r0 - k, 0), max(c0 - k, 0)  # clipped to the grid (may be empty)
        rr, cc = np.mgrid[r_lo:max(min(r0 + k + 1, rows), r_lo),
                          c_lo:max(min(c0 + k + 1, cols), c_lo)]
        o, c = self.spec.origin_ne, self.spec.cell_m
        inside = np.hypot(o[0] + (rr + 0.5) * c - n_m, o[1] + (cc + 0.5) * c - e_m) <= radius_m
        return rr[inside], cc[inside]

    def line_occupied(self, from_ne: tuple[float, float], to_ne: tuple[float, float]) -> bool:
        """Does the line from ``from_ne`` to ``to_ne`` (that end's cell excluded) cross a cell
        believed occupied?"""
        rr, cc = self._ray_before(self.cell(*from_ne), *self.cell(*to_ne))
        return bool(self.occupied()[rr, cc].any())

    def mark_free(self, n_m: float, e_m: float, radius_m: float) -> None:
        """Free-space evidence for a disc: where the vehicle is, nothing else is (the camera
        never sees the cells under and behind itself)."""
        disc = self._disc(n_m, e_m, radius_m)
        self.logodds[disc] = np.maximum(self.logodds[disc] + L_MISS, L_MIN)

    def mark_footprint(self, n_m: float, e_m: float, radius_m: float) -> int:
        """Hit evidence for a disc: an object's footprint where the detector sees it (an
        object with no texture, or one that moves, gives VIO no landmarks to map); returns
        the cells marked."""
        disc = self._disc(n_m, e_m, radius_m)
        self.logodds[disc] = np.minimum(self.logodds[disc] + L_HIT, L_MAX)
        return len(disc[0])

    def occupied(self, min_logodds: float | None = None) -> np.ndarray:
        """Cells believed occupied (with ``min_logodds``: only those held more firmly than
        that; n hits on a cell no ray has crossed give it n * L_HIT)."""
        return self.logodds > max(self.occupied_logodds, min_logodds or 0.0)

    def known(self) -> np.ndarray:
        """Cells with any evidence (the rest is unknown)."""
        return self.logodds != 0.0

    def blocked(self, radius_m: float, unknown_is_free: bool = True) -> np.ndarray:
        """Cells the vehicle's centre may not enter: within ``radius_m`` of an occupied cell
        (and unknown cells too, unless ``unknown_is_free``: optimistic planning)."""
        return self.clearance_m(unknown_is_free) <= radius_m + 1e-9

    def clearance_m(self, unknown_is_free: bool = True,
                    min_logodds: float | None = None) -> np.ndarray:
        """Distance from each cell's centre to the nearest occupied cell's centre [m] (and
        to the nearest unknown one too, unless ``unknown_is_free``); inf with none.
        ``min_logodds``: count only the cells held occupied more firmly (see occupied)."""
        occ = self.occupied(min_logodds)
        return clearance(occ if unknown_is_free else occ | ~self.known(), self.spec.cell_m)


def clearance(occupied: np.ndarray, cell_m: float) -> np.ndarray:
    """Distance from each cell's centre to the nearest occupied cell's centre [m] (EDT)."""
    if not occupied.any():
        return np.full(occupied.shape, np.inf)
    return distance_transform_edt(~occupied) * cell_m


def inflate(occupied: np.ndarray, radius_m: float, cell_m: float) -> np.ndarray:
    """Cells whose centre lies within ``radius_m`` of an occupied cell's centre (EDT)."""
    return clearance(occupied, cell_m) <= radius_m + 1e-9  # 3 * 0.1 is 0.30000000000000004
