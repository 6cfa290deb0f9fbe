"""Objects the detector sees, as obstacles for the occupancy grid.

VIO maps what has texture and stands still; a person in plain clothes, or one who walks,
gives it no landmarks, and a navigator on VIO's map alone flies into them (``veg bench
maze --nav vio``: 5 person contacts in 20 trials while the simulator's people were one
flat colour; 2 since they wear textured clothes, sitl.worlds.build.make_cloth_texture).
The onboard detector does see them: the bottom centre of a box is where the object meets the floor
(companion.vision.tracker.ground_position, on the camera pose VIO estimates), and the
object's footprint is a disc behind that point along the ray (the box's bottom edge is the
near side of the object). Each sighting is one hit on the disc's cells
(OccupancyGrid.mark_footprint), so a map that needs two hits for a wall needs two sightings
of an object too, and a single false detection does not close a corridor.

Only classes that stand on the floor and reach the flight altitude are obstacles: people
and cars. A backpack (0.45 m) is below it, and a phone's box is on a table top, not on the
floor, so its ground point would be wrong.

A box is used only when it can say where the object stands: not cut by the frame's sides or
top, and with its top at the height the class has at the range its bottom gives (a person
1.3-2.1 m). A person nearer than ~2.6 m has its feet below a 48.8 deg camera's view at
1.2 m, and its box ends at the image's bottom edge: it is placed from its top instead, where
the ray through the top meets the class's nominal height (a person 1.7 m; a real person's
height varies, so the range is good to ~20 % at 0.5 m above the camera). Without these
checks, replayed on ``veg bench maze --nav vio`` seed 13, 62 of 73 sightings fell more than
0.3 m from every person, most of them 1-5 m away, with the true camera pose as much as with
VIO's: boxes cut by the frame or by a wall's edge, and a backpack taken for a person.

Status: opt-in (``veg bench maze --nav vio --objects``), not a gain yet. On the 20 mazes
it gave 13/20 against 14/20 without (the spread between runs is about +-2), before the
placement from the top as after it (commit e162fd4: 0.70 collisions a trial, 3 of them
people, 7.7 footprints a trial). Seed 8 strikes the same two people either way; of its
footprints 2 of 9 (6 of 13 with the placement from the top) lay within 0.3 m of a person.
Boxes whose bottom the frame does show land 0.3-0.8 m off along the ray, with the true pose
as well: the detector's bottom edge is that far from the feet at 3-5 m.
"""

from __future__ import annotations

import math
from collections.abc import Iterable

import numpy as np

from companion.vision.tracker import ground_position

#: footprint radius by class [m]: a person 0.18 m (sitl.worlds: a 0.18 m cylinder; a person
#: seen from the front is about 0.4 m wide), a car half its 1.7 m width (its length is not
#: known from one box; the map grows with each sighting)
FOOTPRINT_RADIUS_M = {"person": 0.2, "car": 0.85}
#: the heights [m] a box's top may show for its class (a person 1.7 m, a car 1.4 m)
HEIGHT_RANGE_M = {"person": (1.3, 2.1), "car": (1.0, 2.0)}
#: the height [m] taken for a box whose bottom the frame cuts (its range from its top)
NOMINAL_HEIGHT_M = {"person": 1.7, "car": 1.45}
MAX_RANGE_M = 6.0  # farther ground points are too uncertain (a pixel is ~0.1 m at 6 m)
EDGE_PX = 2  # a box this close to the image's edge is cut by it


def _ray(k_matrix: np.ndarray, r_ned_cam: np.ndarray, u: float, v: float) -> np.ndarray:
    """The NED direction of pixel (u, v)."""
    return r_ned_cam @ np.linalg.solve(k_matrix, np.array([u, v, 1.0]))


def _centre_from_top(cls: str, box, k_matrix: np.ndarray, r_ned_cam: np.ndarray,
                     cam_ned: np.ndarray, height_px: int) -> tuple[float, float] | None:
    """Where an object whose feet are below the frame stands: the ray through its box's top
    centre meets its class's NOMINAL_HEIGHT_M there (a person's head is over its axis); None
    when that ray does not rise to it, or when the point is so far out that the frame would
    show its feet (then the box's bottom is not the frame's doing)."""
    x1, y1, x2, _ = box
    top = _ray(k_matrix, r_ned_cam, (x1 + x2) / 2, y1)
    rise = -NOMINAL_HEIGHT_M[cls] - cam_ned[2]  # NED: up is negative
    if top[2] * rise <= 0.0 or abs(top[2]) < 1e-9:
        return None
    t = rise / top[2]
    n, e = cam_ned[0] + t * top[0], cam_ned[1] + t * top[1]
    reach = math.hypot(n - cam_ned[0], e - cam_ned[1])
    low = _ray(k_matrix, r_ned_cam, (x1 + x2) / 2, height_px)  # the frame's bottom edge
    if low[2] <= 0.0:
        return None
    floor_seen_from = -cam_ned[2] * math.hypot(low[0], low[1]) / low[2]
    if reach > floor_seen_from:
        return None
    return n, e


def footprints(detections: Iterable, k_matrix: np.ndarray, r_ned_cam: np.ndarray,
               cam_ned: np.ndarray, image_size: tuple[int, int],
               min_confidence: float = 0.5) -> list[tuple[str, float, float, float]]:
    """(class, north, east, radius) of the footprint of each detection of an obstacle class
    (FOOTPRINT_RADIUS_M) at ``min_confidence`` or more whose box the frame does not cut,
    whose ground point is within MAX_RANGE_M of the camera and whose top is at its class's
    height there (HEIGHT_RANGE_M); a box cut only at the bottom (the feet below the frame)
    is placed from its top at NOMINAL_HEIGHT_M instead (the module notes).

    Parameters
    ----------
    detections
        companion.vision.detector.Detection (``cls``, ``conf``, ``box`` in pixels).
    k_matrix
        Camera intrinsics (3 x 3).
    r_ned_cam, cam_ned
        Camera optical -> NED rotation and the camera's NED position
        (sitl.camera.camera_pose_ned of the estimated vehicle pose).
    image_size
        (width, height) of the frame [px].
    min_confidence
        Detections below this are not obstacles.
    """
    out = []
    w, h = image_size
    for d in detections:
        radius = FOOTPRINT_RADIUS_M.get(d.cls)
        x1, y1, x2, y2 = d.box
        if radius is None or d.conf < min_confidence or x1 < EDGE_PX or y1 < EDGE_PX or \
                x2 > w - EDGE_PX:
            continue
        if y2 > h - EDGE_PX:  # the feet below the frame
            centre = _centre_from_top(d.cls, d.box, k_matrix, r_ned_cam, cam_ned, h)
            if centre is not None:
                out.append((d.cls, *centre, radius))
            continue
        p = ground_position(d.box, k_matrix, r_ned_cam, cam_ned, max_range_m=MAX_RANGE_M)
        if not np.all(np.isfinite(p)):
            continue
        dn, de = p[0] - cam_ned[0], p[1] - cam_ned[1]
        reach = max(math.hypot(dn, de), 1e-9)
        # the top: the ray through the box's top centre, as far out as the ground point
        top = _ray(k_matrix, r_ned_cam, (x1 + x2) / 2, y1)
        flat = math.hypot(top[0], top[1])
        if flat < 1e-9:
            continue
        height = -(cam_ned[2] + top[2] * reach / flat)
        lo, hi = HEIGHT_RANGE_M[d.cls]
        if not lo <= height <= hi:
            continue
        k = radius / reach  # the centre: behind the near edge
        out.append((d.cls, float(p[0] + k * dn), float(p[1] + k * de), radius))
    return out


def mark_seen_objects(navigator, detector, image_bgr: np.ndarray, k_matrix: np.ndarray,
                      r_ned_cam: np.ndarray, cam_ned: np.ndarray) -> int:
    """Run ``detector`` (companion.vision.detector.Detector) on one frame and put the
    footprints of what it sees into ``navigator``'s map (Navigator.add_object, seen from the
    camera: none behind a mapped wall); returns the footprints marked."""
    h, w = image_bgr.shape[:2]
    marked = 0
    for _, n, e, radius in footprints(detector.detect(image_bgr), k_matrix, r_ned_cam,
                                      cam_ned, (w, h)):
        marked += navigator.add_object(n, e, radius, seen_from_ne=(cam_ned[0], cam_ned[1])) > 0
    return marked
