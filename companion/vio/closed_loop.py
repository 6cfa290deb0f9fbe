"""VIO in the loop (issue 6 item 7): the firmware hovers and flies a square on VIO alone.

No mocap: the FC's only position source is VIO's VISION_POSITION_ESTIMATE
(companion.vio.sitl_loop.SitlVio: camera rendered at the true pose, the FC's HIGHRES_IMU,
estimates delivered with a fixed latency). The flight: on the ground at rest (VIO takes
gravity and the gyro bias), arm, take off to ``alt_m``, hover ``hover_s``, fly a square of
``side_m`` (targets moving along each side at ``speed_m_s``, as the executor streams them,
a short hold at each corner), land. Scored on the ground truth, which never reaches the FC:

* take-off excursion: how far the truth strays horizontally from home while VIO has too
  few landmarks and leans on the IMU (the climb), until it has tracked "ok" and the FC has
  held its point (its own estimate within ``HOLD_TOLERANCE_M`` of the target) for
  ``HOVER_START_SETTLE_S``: the vehicle's own knowledge decides, no ground truth;
* hover drift: how far the true position then wanders from where the hover began (max and
  end-to-end) while the FC holds what it believes is one point;
* camera blackout (``blackout_s`` > 0): after the hover, the lens is covered for
  ``blackout_s`` while the FC holds its point on what VIO's IMU prediction says, then
  uncovered for ``BLACKOUT_RECOVERY_S``: VIO's error at its worst and at the end, how far
  the truth wandered, the relocalisations (the hover's view is seen again: the keyframe
  database should recognise it);
* square: the true path's distance from the commanded square (mean and max), the error at
  each corner after its hold;
* VIO error against the truth over the flight, resets, and where the vehicle landed.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass, field, fields

import numpy as np

HOVER_START_SETTLE_S = 3.0  # VIO "ok" and the FC on its point this long before the hover
HOLD_TOLERANCE_M = 0.05  # "on its point": the FC's estimate this close to its target
CORNER_HOLD_S = 2.0
BLACKOUT_RECOVERY_S = 5.0  # hover after the lens is uncovered, before the square
TARGET_HZ = 20.0


@dataclass(frozen=True)
class ClosedLoopResult:
    """Ground-truth scores of one VIO-in-the-loop flight [m, s]."""

    world: str
    takeoff_excursion_m: float  # horizontal, from home, until the hover is scored
    hover_start_after_takeoff_s: float
    hover_s: float
    hover_drift_max_m: float  # max distance from the hover's start (3-D)
    hover_drift_end_m: float  # start to end of the hover
    blackout_s: float  # lens covered after the hover (0: not flown)
    blackout_vio_err_before_m: float  # VIO vs truth as the lens is covered
    blackout_vio_err_peak_m: float  # worst, covered and recovering
    blackout_vio_err_after_m: float  # at the end of the recovery hover
    blackout_truth_drift_m: float  # how far the truth wandered from the hover point
    relocalisations: int  # over the flight
    square_side_m: float
    square_dev_mean_m: float  # true path vs the commanded square, horizontal
    square_dev_max_m: float
    square_corner_err_max_m: float  # after each corner's hold
    vio_err_mean_m: float  # VIO estimate vs truth at each output
    vio_err_max_m: float
    vio_resets: int
    vio_sent: int
    landed: bool
    landing_offset_m: float  # from the take-off point, horizontal
    hard_contacts: int
    frame_ms_mean: float  # VIO per frame on this machine (the loop waits: lockstep)
    # for figures: truth (hover and square, N x 3), the commanded square's corners, VIO's
    # positions over the flight
    tracks: dict = field(default_factory=dict, compare=False, repr=False)

    def as_dict(self, prefix: str = "") -> dict[str, float]:
        """Flat, prefixed, for a benchmark's JSON (numbers only)."""
        return {prefix + f.name: float(getattr(self, f.name)) for f in fields(self)
                if f.name not in ("world", "tracks")}


def _segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> float:
    ab = b - a
    s = float(np.clip(np.dot(p - a, ab) / max(float(np.dot(ab, ab)), 1e-12), 0.0, 1.0))
    return float(np.linalg.norm(p - (a + s * ab)))


def _blackout(sim, vio, blackout_s: float, truth: list) -> tuple[float, float, float, float]:
    """Cover the lens for ``blackout_s`` while the FC holds its point, uncover it for
    ``BLACKOUT_RECOVERY_S``: VIO's error before, at its worst and after; the truth's drift."""
    start = sim.vehicle.state.pos_m.copy()
    n0 = len(vio.errors_m)
    before = vio.errors_m[-1] if vio.errors_m else float("nan")
    drift = 0.0
    for k in range(int((blackout_s + BLACKOUT_RECOVERY_S) * 10)):
        vio.camera_black = k < blackout_s * 10
        sim.run(0.1)
        truth.append(sim.vehicle.state.pos_m.copy())
        drift = max(drift, float(np.linalg.norm(truth[-1] - start)))
    vio.camera_black = False
    errs = vio.errors_m[n0:] or [float("nan")]
    return float(before), float(np.max(errs)), float(errs[-1]), drift


def fly_hover_and_square(world: str = "hall", seed: int = 0, width: int = 320,
                         height: int = 240, hover_s: float = 60.0, side_m: float = 2.0,
                         speed_m_s: float = 0.5, alt_m: float = 1.2,
                         workers: int = 1, blackout_s: float = 3.0,
                         relocalise: bool = True) -> ClosedLoopResult:
    """Fly the VIO-in-the-loop scenario (see the module notes) and score it.

    Parameters
    ----------
    world
        SITL world (``hall``, ``maze``, ``field``); the square starts at its start point and
        goes north, then east.
    seed
        World and noise seed.
    width, height
        Camera image size [px].
    hover_s
        Scored hover [s].
    side_m, speed_m_s
        The square's side [m] and the speed the target moves along it [m/s].
    alt_m
        Flight altitude above the start [m].
    workers
        Render processes.
    blackout_s
        The lens covered this long after the hover (0: no blackout).
    relocalise
        VIO keeps its keyframe database and relocalises (False: for comparison).

    Raises
    ------
    RuntimeError
        A step of the flight the FC refused (arming, take-off, offboard) or VIO never
        started: the message says which.
    """
    from companion.vio.sitl_loop import SitlVio, wait_vio_position
    from sitl.lockstep import Lockstep, LockstepConfig

    sim = Lockstep(LockstepConfig(seed=seed, backend="pybullet", world=world, mocap=False))
    vio = SitlVio(sim, world, seed, width, height, workers=workers, relocalise=relocalise)
    sim.ticks_hook.append(vio)
    mav = sim.mav
    try:
        home = sim.vehicle.state.pos_m.copy()
        if not wait_vio_position(sim):
            raise RuntimeError("the FC never got a fresh VIO position on the ground")
        sim.run(1.0)
        if sim.arm() != mav.MAV_RESULT_ACCEPTED:
            raise RuntimeError("the FC refused to arm on VIO")
        if sim.command(mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, alt_m) != 0:
            raise RuntimeError("the FC refused the take-off on VIO")
        t_takeoff = sim.t_s
        excursion = [0.0]

        def track_excursion() -> None:
            excursion[0] = max(excursion[0], float(np.linalg.norm(
                sim.vehicle.state.pos_m[:2] - home[:2])))

        sim.ticks_hook.append(lambda _s: track_excursion())
        if not sim.run_until(lambda: sim.mode() == "HOLD", 15.0):
            raise RuntimeError(f"take-off did not finish (mode {sim.mode()})")
        # the hover is scored once VIO has said "ok" and the FC has held its point (by its
        # own estimate) for a while: what the vehicle knows, no ground truth. The climb
        # before it is flown on the IMU (few landmarks), and its excursion is scored apart.
        ok_since = [None]

        def settled() -> bool:
            st = vio.vio.states
            d = sim.fw.debug()
            off = np.linalg.norm(np.array(d.pos)[:2] - np.array(d.target_pos)[:2])
            if not st or st[-1].tracking != "ok" or off > HOLD_TOLERANCE_M:
                ok_since[0] = None
                return False
            ok_since[0] = sim.t_s if ok_since[0] is None else ok_since[0]
            return sim.t_s - ok_since[0] >= HOVER_START_SETTLE_S

        if not sim.run_until(settled, 30.0):
            raise RuntimeError("VIO did not settle to 'ok' tracking, or the FC on its hold "
                               "point, within 30 s of the take-off")
        sim.ticks_hook.pop()
        hover_start_s = sim.t_s - t_takeoff
        # hover: the FC holds its point; the truth shows how far VIO lets it wander
        start = sim.vehicle.state.pos_m.copy()
        worst = 0.0
        truth = []
        for _ in range(int(hover_s * 10)):
            sim.run(0.1)
            truth.append(sim.vehicle.state.pos_m.copy())
            worst = max(worst, float(np.linalg.norm(truth[-1] - start)))
        drift_end = float(np.linalg.norm(sim.vehicle.state.pos_m - start))
        bo = _blackout(sim, vio, blackout_s, truth) if blackout_s > 0 else (np.nan,) * 4
        # the square from where the FC believes it is; targets are world NED, which VIO's
        # world is (it starts from the home pose), so the truth is scored against them as sent
        hold = np.array(sim.fw.debug().pos, dtype=float)
        corners = [hold + np.array(c) for c in ((0, 0, 0), (side_m, 0, 0), (side_m, side_m, 0),
                                                (0, side_m, 0), (0, 0, 0))]
        down = corners[0][2]
        sim.goto(*corners[0])
        if sim.set_mode("OFFBOARD") != 0:
            raise RuntimeError("the FC refused OFFBOARD on VIO")
        devs, corner_errs = [], []
        for a, b in itertools.pairwise(corners):
            n = max(1, int(np.linalg.norm(b - a) / speed_m_s * TARGET_HZ))
            vel = (b - a) / np.linalg.norm(b - a) * speed_m_s
            for i in range(1, n + 1):
                p = a + (b - a) * i / n
                sim.goto(float(p[0]), float(p[1]), float(down), 0.0,
                         vel=tuple(map(float, vel)) if i < n else None)
                sim.run(1.0 / TARGET_HZ)
                truth.append(sim.vehicle.state.pos_m.copy())
                devs.append(_segment_distance(truth[-1][:2], a[:2], b[:2]))
            for _ in range(int(CORNER_HOLD_S * TARGET_HZ)):
                sim.goto(float(b[0]), float(b[1]), float(down), 0.0)
                sim.run(1.0 / TARGET_HZ)
                truth.append(sim.vehicle.state.pos_m.copy())
            corner_errs.append(float(np.linalg.norm(sim.vehicle.state.pos_m[:2] - b[:2])))
        sim.command(mav.MAV_CMD_NAV_LAND)
        landed = sim.run_until(lambda: not sim.fw.debug().armed, 20.0)
        end = sim.vehicle.state.pos_m
        err = np.array(vio.errors_m) if vio.errors_m else np.array([np.nan])
        return ClosedLoopResult(
            world=world, takeoff_excursion_m=excursion[0],
            hover_start_after_takeoff_s=hover_start_s,
            hover_s=hover_s, hover_drift_max_m=worst, hover_drift_end_m=drift_end,
            blackout_s=blackout_s, blackout_vio_err_before_m=bo[0],
            blackout_vio_err_peak_m=bo[1], blackout_vio_err_after_m=bo[2],
            blackout_truth_drift_m=bo[3], relocalisations=int(vio.relocalisations),
            square_side_m=side_m, square_dev_mean_m=float(np.mean(devs)),
            square_dev_max_m=float(np.max(devs)),
            square_corner_err_max_m=float(np.max(corner_errs)),
            vio_err_mean_m=float(np.mean(err)), vio_err_max_m=float(np.max(err)),
            vio_resets=int(vio.vio.reset_counter), vio_sent=int(vio.sent), landed=bool(landed),
            landing_offset_m=float(np.linalg.norm(end[:2] - home[:2])),
            hard_contacts=int(sim.vehicle.hard_contacts),
            frame_ms_mean=1e3 * float(np.mean(vio.latencies_s)) if vio.latencies_s else 0.0,
            tracks={"truth": np.array(truth), "square": np.array(corners),
                    "vio": np.array([st.pos for st in vio.vio.states])})
    finally:
        vio.close()
        sim.vehicle.close()
