"""Fly a stored mission in lockstep SITL with the executor, navigator and a map built in
flight: the loop shared by ``veg demo`` and ``veg bench maze``.

Map points come from :func:`sitl.mappoints.visible_wall_points` (ground-truth landmarks in
the forward camera's field of view, 5 Hz) until VIO supplies them; callers say so.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.link.framing import Codec
from companion.mapping.grid import L_MAX, L_MIN, GridSpec, OccupancyGrid
from companion.mapping.navigator import Navigator
from companion.mission.executor import MissionExecutor

CAMERA_HFOV_RAD = math.radians(62.2)  # Raspberry Pi camera v2
MAP_PERIOD_S = 0.2  # map points at 5 Hz (VIO keyframe rate)


def world_grid(world) -> OccupancyGrid:
    """An empty grid over the world with a 0.5 m border."""
    return OccupancyGrid(GridSpec(origin_ne=(-0.5, -0.5),
                                  size_m=(world.size_m[0] + 1.0, world.size_m[1] + 1.0)))


def surveyed_grid(world) -> OccupancyGrid:
    """:func:`world_grid` filled with the world's true obstacles, everything else known free:
    the map of a surveyed site (the emergency tests route on it without exploring first)."""
    grid = world_grid(world)
    truth = world.obstacles(grid.spec.cell_m)
    r0, c0 = grid.cell(0.0, 0.0)
    grid.logodds[:] = L_MIN
    grid.logodds[r0:r0 + truth.shape[0], c0:c0 + truth.shape[1]][truth] = L_MAX
    return grid


@dataclass
class FlightOutcome:
    """How a mission flight ended, and its traces."""

    state: str  # executor state: done | stopped | ...
    reason: str
    reached: list[int]
    t_end_s: float
    commanded: np.ndarray  # (k, 2) position setpoints streamed while flying (north, east)
    stopped_at_s: float = 0.0
    landed: bool = False
    events: list[tuple[float, str]] = field(default_factory=list)


class MappedFlight:
    """The executor + navigator + ground-truth map feed around a :class:`sitl.lockstep.Lockstep`."""

    def __init__(self, sim, executor: MissionExecutor, navigator: Navigator, seed: int,
                 truth_map: bool = True, fdi=None) -> None:
        self.sim = sim
        self.fdi = fdi  # companion.fdi.component.FdiComponent listening beside the executor
        self.world = sim.vehicle.world
        self.executor = executor
        self.navigator = navigator
        self._rng = np.random.default_rng(seed)
        self._open_rng = np.random.default_rng(seed + 1_000_003)  # open-ground floor points
        self._codec = Codec(1, 191)
        self._next_map_s = 0.0
        self.truth_map = truth_map  # False: something else (VIO) feeds the navigator's map

    def look(self) -> None:
        """Add what the forward camera's landmarks show now to the map (ground truth)."""
        if not self.truth_map:
            return
        from sitl.mappoints import visible_wall_points
        from sitl.rigid_body import quat_to_euler

        s = self.sim.vehicle.state
        yaw = float(quat_to_euler(s.q)[2])
        pts = visible_wall_points(self.world, (s.pos_m[0], s.pos_m[1]), yaw, self._rng,
                                  open_rng=self._open_rng,
                                  fov_rad=CAMERA_HFOV_RAD)
        self.navigator.update_map(pts, tuple(s.pos_m))

    def fly(self, timeout_s: float = 180.0,
            on_event: Callable[[float, str], None] | None = None) -> FlightOutcome:
        """Start the executor and step until it is done (or stopped) and the FC disarmed.

        A mission that stops (a goal the map made unreachable) is landed where it is; one the
        FDI component aborts is the FDI's to land (its emergency route to a zone).
        """
        sim, ex = self.sim, self.executor
        events: list[tuple[float, str]] = []

        def event(text: str) -> None:
            events.append((sim.t_s, text))
            if on_event:
                on_event(sim.t_s, text)

        self.look()
        ex.start()
        seen = len(sim.messages)
        reported = 0
        stopped_at = 0.0
        commanded: list[tuple[float, float]] = []
        deadline = sim.t_s + timeout_s
        while sim.t_s < deadline:
            inbox = sim.messages[seen:]
            for msg in ex.step(sim.t_s, inbox):
                sim.send(msg, self._codec)
                if msg.get_type() == "SET_POSITION_TARGET_LOCAL_NED" and ex.state == "fly":
                    commanded.append((msg.x, msg.y))
            if self.fdi is not None:
                for msg in self.fdi.step(sim.t_s, inbox):
                    sim.send(msg, self._codec)
                    if msg.get_type() == "STATUSTEXT":
                        text = msg.text
                        event(text.decode(errors="replace") if isinstance(text, bytes) else text)
            seen = len(sim.messages)
            sim.step()
            if sim.t_s >= self._next_map_s:
                self._next_map_s = sim.t_s + MAP_PERIOD_S
                self.look()
            while reported < len(ex.reached):
                event(f"mission item {ex.reached[reported]} reached")
                reported += 1
            if ex.state == "stopped" and not stopped_at:
                stopped_at = sim.t_s  # the mission cannot go on: say why and land here
                event(f"mission stopped: {ex.reason}")
                if self.fdi is None or not self.fdi.reports:
                    sim.command(sim.mav.MAV_CMD_NAV_LAND)
            if ex.state in ("done", "stopped") and not sim.fw.debug().armed:
                break
        return FlightOutcome(ex.state, ex.reason, list(ex.reached), sim.t_s,
                             np.array(commanded).reshape(-1, 2), stopped_at,
                             not sim.fw.debug().armed, events)


def polyline_distances(points: np.ndarray, line: np.ndarray) -> np.ndarray:
    """Distance of each 2-D point to the polyline through ``line`` (vectorised)."""
    p = np.asarray(points, dtype=float)[:, None, :]
    a, b = line[:-1][None], line[1:][None]
    ab = b - a
    denom = np.maximum(np.sum(ab * ab, axis=2), 1e-12)
    t = np.clip(np.sum((p - a) * ab, axis=2) / denom, 0.0, 1.0)
    d = np.linalg.norm(p - (a + t[..., None] * ab), axis=2)
    return d.min(axis=1)


def collision_points(vehicle, world) -> list[tuple[float, float, str]]:
    """(north, east, what was hit: "wall" or the object's class) of each of the vehicle's
    collisions, rounded to the centimetre."""
    return [(round(float(pt[0]), 2), round(float(pt[1]), 2), world.body_kind(body))
            for pt, body in vehicle.collision_log]


def collision_text(points) -> str:
    """:func:`collision_points` in words: "wall at (4.5, 4.5), person at (2.0, 4.8)"."""
    return ", ".join(f"{kind} at ({n:.1f}, {e:.1f})" for n, e, kind in points)


def plot_flight(path: Path, world, log, planned: np.ndarray, grid=None, commanded=None,
                title: str = "top view of the maze", collisions=None) -> Path:
    """Top view (true walls, the map built in flight, waypoints, setpoints, flown,
    ``collisions``: :func:`collision_points`) and altitude."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    t = np.array([s.t_s for s in log])
    pos = np.array([s.pos for s in log])
    fig, (ax1, ax2) = plt.subplots(1, 2, figsize=(11, 4.5))
    occ = world.occupancy(0.05)
    ax1.imshow(occ, origin="lower", cmap="Greys", extent=(0, world.size_m[1], 0, world.size_m[0]),
               alpha=0.35)
    if grid is not None:  # the map built in flight: occupied red, seen-free light
        o, (sn, se) = grid.spec.origin_ne, grid.spec.size_m
        shown = np.where(grid.occupied(), 1.0, np.where(grid.known(), 0.15, np.nan))
        ax1.imshow(shown, origin="lower", cmap="Reds", vmin=0, vmax=1, alpha=0.6,
                   extent=(o[1], o[1] + se, o[0], o[0] + sn))
    ax1.plot(pos[:, 1], pos[:, 0], "b-", lw=1, label="flown (ground truth)")
    ax1.plot(planned[:, 1], planned[:, 0], "r--", lw=1, label="mission (waypoints)")
    if commanded is not None and len(commanded) > 1:
        ax1.plot(commanded[:, 1], commanded[:, 0], "g-", lw=0.8, label="planned (setpoints)")
    for pad in world.pads:
        ax1.plot(pad.center[1], pad.center[0], "s", color="orange", ms=6)
    if collisions is not None and len(collisions):
        c = np.array([p[:2] for p in collisions], dtype=float)
        ax1.plot(c[:, 1], c[:, 0], "kx", ms=8, mew=2, label="collision")
    ax1.set_xlabel("east [m]")
    ax1.set_ylabel("north [m]")
    ax1.set_title(title)
    ax1.legend(loc="upper right", fontsize=8)
    ax2.plot(t, -pos[:, 2], "b-")
    ax2.set_xlabel("time [s]")
    ax2.set_ylabel("altitude [m]")
    ax2.set_title("altitude")
    ax2.grid(True)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
