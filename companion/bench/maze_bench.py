"""``veg bench maze``: start-to-goal navigation in seeded SITL mazes (paper Table 12).

Per trial (maze seed = seed + trial, 6 x 6 cells of 1.5 m, corridors 1.4 m): the real
firmware in pybullet; the companion's executor flies take-off, one waypoint at the goal
cell and a landing there, every move through the navigator (A* on the occupancy grid built
in flight, string pulling, timed trajectory, 1 Hz replanning) — the planner does not know
the maze in advance and explores through unknown space optimistically.

STAGE, said in the output and the JSON: by default position comes from ground truth
(mocap) and map points from ground-truth landmarks in the camera's field of view. With
``--nav vio`` it is the run issue 7 asks for, no ground truth in the loop: the companion's
VIO component (companion.vio.sitl_loop) on the rendered camera is the FC's only position
source and its landmarks (two hits per wall) the map's only points; the navigator creeps
into unseen space (a monocular map grows only while the camera translates, so waiting to
see first waits for ever) and turns the camera toward unseen cells beside the path ahead
(``sitl_loop.vio_navigator_options``). VIO's
error against the truth, its resets and its relocalisations are reported (``--no-reloc``:
VIO without its keyframe database, for comparison).

Metrics per trial: success (mission done, landed within 0.5 m of the goal, the most the
navigator moves a goal off an obstacle it turns out to be next to, and no collision),
flown path length, the shortest collision-free length in the true maze (A* on the truth
inflated by the same margin), mean and max deviation from the planned path (setpoints)
while at altitude, mission time, collisions, replans and path switches. A figure per trial
under results/bench/maze/. Targets (issue 7): 20/20 success, mean deviation <= 0.15 m.
"""

from __future__ import annotations

import math

import numpy as np

from companion.bench.results import (
    RESULTS_DIR,
    count_text,
    print_provenance,
    print_table,
    proportion_ci95,
    write_result,
)

ALT_M = 1.2
PAPER = {"path_m": 13.2, "deviation_m": "< 0.35 avg", "relocalizations": "1-2 per run"}
PAPER_SUCCESS = (5, 5)  # Table 12: 5 of 5 mazes


def _items(world, origin):
    from companion.mission.convert import Item, ned_to_global

    def item(seq, cmd, n=0.0, e=0.0, z=ALT_M):
        lat, lon = ned_to_global(origin, n, e)
        return Item(seq, cmd, (0.0, 0.0, 0.0, 0.0), round(lat * 1e7), round(lon * 1e7), z)

    gn, ge = world.goal
    return [item(0, 22), item(1, 16, gn, ge), item(2, 21, gn, ge, 0.0)]


def _true_shortest_m(world, start_ne, radius_m) -> float:
    from companion.mapping.grid import inflate
    from companion.mapping.planner import shortest_path

    cell = 0.1
    blocked = inflate(world.obstacles(cell), radius_m, cell)
    s = (int(start_ne[0] / cell), int(start_ne[1] / cell))
    g = (int(world.goal[0] / cell), int(world.goal[1] / cell))
    p = shortest_path(blocked, s, g)
    return math.nan if p is None else p.length_m(cell)


def trial(seed: int, out_dir=None, clearance_m: float | None = None,
          nav_source: str = "mocap", relocalise: bool = True, objects: bool = False) -> dict:
    """One maze flight; returns its metrics. ``clearance_m``: the legs' preferred clearance
    from obstacles (None: the navigator's default, shortest paths at its radius);
    ``nav_source``: ``mocap`` (ground-truth position and landmarks) or ``vio`` (the
    companion's VIO component on the rendered camera, no ground truth in the loop);
    ``objects`` (with ``vio``): the people the detector sees, placed on VIO's pose, are
    obstacles in the map too (companion.mapping.objects)."""
    from companion.mapping.navigator import PREFERRED_CLEARANCE_M, Navigator
    from companion.mission.executor import MissionExecutor
    from companion.mission.protocol import MissionStore
    from companion.mission.schema import Origin
    from companion.missionrun import (
        MappedFlight,
        collision_points,
        plot_flight,
        polyline_distances,
        world_grid,
    )
    from sitl.lockstep import Lockstep, LockstepConfig

    vio_on = nav_source == "vio"
    sim = Lockstep(LockstepConfig(seed=seed, backend="pybullet", world="maze", mocap=not vio_on))
    vio = None
    try:
        world = sim.vehicle.world
        grid, options = world_grid(world), {}
        if vio_on:
            from companion.vio import sitl_loop

            grid, options = sitl_loop.vio_grid(grid), sitl_loop.vio_navigator_options()
        nav = Navigator(grid, v_max_m_s=0.8,
                        prefer_clearance_m=clearance_m or PREFERRED_CLEARANCE_M, **options)
        origin = Origin()
        ex = MissionExecutor(MissionStore(mission=_items(world, origin)), origin, 0.8,
                             navigator=nav)
        if vio_on:
            vio = sitl_loop.SitlVio(sim, "maze", seed, navigator=nav, relocalise=relocalise,
                                    detector=sitl_loop.obstacle_detector() if objects
                                    else None)
            sim.ticks_hook.insert(0, vio)
        if not (sitl_loop.wait_vio_position(sim) if vio_on else sim.wait_healthy(5)):
            return {"seed": seed, "success": 0, "reason": "estimator not healthy"}
        t0 = sim.t_s
        out = MappedFlight(sim, ex, nav, seed, truth_map=not vio_on).fly(timeout_s=240.0)
        pos = np.array([s.pos for s in sim.log])
        air = pos[pos[:, 2] < -0.8 * ALT_M]
        dev = polyline_distances(air[:, :2], out.commanded) if len(air) and \
            len(out.commanded) > 1 else np.array([math.nan])
        flown = float(np.sum(np.linalg.norm(np.diff(air[:, :2], axis=0), axis=1))) \
            if len(air) > 1 else 0.0
        end = sim.vehicle.state.pos_m
        offset = math.hypot(end[0] - world.goal[0], end[1] - world.goal[1])
        collisions = sim.vehicle.collisions
        hits = collision_points(sim.vehicle, world)
        ok = out.state == "done" and out.landed and offset < nav.goal_snap_m and collisions == 0
        m = {"seed": seed, "success": int(ok), "reason": out.reason or "",
             "path_m": flown, "shortest_m": _true_shortest_m(world, world.start[:2],
                                                             nav.radius_m),
             "deviation_mean_m": float(np.mean(dev)), "deviation_max_m": float(np.max(dev)),
             "time_s": out.t_end_s - t0, "collisions": collisions, "collision_points": hits,
             "hard_contacts": sim.vehicle.hard_contacts, "landing_offset_m": offset,
             "replans": nav.replans, "switches": nav.switches, "doubts": nav.doubts}
        if vio is not None:
            err = np.array(vio.errors_m) if vio.errors_m else np.array([math.nan])
            m.update({"vio_error_mean_m": float(np.mean(err)),
                      "vio_error_max_m": float(np.max(err)),
                      "vio_resets": vio.vio.reset_counter,
                      "vio_relocalisations": vio.relocalisations,
                      "objects_marked": vio.objects_marked})
        if out_dir is not None:
            plot_flight(out_dir / f"trial_{seed:03d}.png", world, sim.log,
                        np.array([world.start[:2], world.goal]), grid, out.commanded,
                        title=f"maze seed {seed}: {'success' if ok else 'FAILED'}",
                        collisions=hits)
        return m
    finally:
        if vio is not None:
            vio.close()
        sim.vehicle.close()


def run(quick: bool = False, seed: int = 0, trials: int | None = None,
        clearance_m: float | None = None, nav_source: str = "mocap",
        relocalise: bool = True, objects: bool = False) -> dict[str, float]:
    """Fly the trials, print the table beside the paper's, write JSON and figures.
    ``clearance_m``: the legs' preferred clearance (None: the navigator's default);
    ``nav_source``: ``mocap`` or ``vio`` (see :func:`trial`); ``relocalise``: VIO keeps
    its keyframe database; ``objects``: detected people are map obstacles (see trial)."""
    from companion.missionrun import collision_text

    n = trials or (3 if quick else 20)
    out_dir = RESULTS_DIR / "bench" / "maze"
    results = []
    for k in range(n):
        r = trial(seed + k, out_dir, clearance_m, nav_source, relocalise, objects)
        results.append(r)
        print(f"trial {k + 1}/{n} (seed {seed + k}): "
              f"{'success' if r['success'] else 'FAILED ' + r.get('reason', '')} "
              f"path {r.get('path_m', math.nan):.1f} m, "
              f"deviation {r.get('deviation_mean_m', math.nan):.3f} m mean"
              + (f", hit {collision_text(r['collision_points'])}"
                 if r.get("collision_points") else ""), flush=True)
    ok = [r for r in results if r["success"]]
    key = ("path_m", "shortest_m", "deviation_mean_m", "deviation_max_m", "time_s",
           "collisions", "replans", "doubts", "vio_error_mean_m", "vio_error_max_m", "vio_resets",
           "vio_relocalisations", "objects_marked")

    def mean(name, rows=results):
        vals = [r[name] for r in rows if name in r and np.isfinite(r[name])]
        return float(np.mean(vals)) if vals else math.nan

    from companion.mapping.navigator import PREFERRED_CLEARANCE_M

    m: dict[str, float] = {"trials": n, "successes": len(ok), "success_rate": len(ok) / n,
                           "leg_clearance_m": clearance_m or PREFERRED_CLEARANCE_M,
                           "stage_ground_truth_in_loop": int(nav_source == "mocap"),
                           "relocalizations": math.nan, "objects_in_map": int(objects)}
    for name in key:
        m[f"{name}_mean"] = mean(name)
    m["deviation_max_m_worst"] = max((r.get("deviation_max_m", math.nan) for r in results),
                                     default=math.nan)
    # what the collisions hit, summed over the trials (walls, or which class of object)
    for _, _, kind in (h for r in results for h in r.get("collision_points", [])):
        name = f"collisions_{kind.replace(' ', '_')}_total"
        m[name] = m.get(name, 0) + 1
    m["success_ci95_low"], m["success_ci95_high"] = proportion_ci95(len(ok), n)
    m["target_success_all"] = int(len(ok) == n)
    m["target_deviation_mean_le_0_15_m"] = int(m["deviation_mean_m_mean"] <= 0.15)
    for r in results:
        for name in (*key, "success", "landing_offset_m"):
            if name in r:
                m[f"seed{r['seed']}_{name}"] = r[name]
    stage = ("mocap + ground-truth landmarks" if nav_source == "mocap" else
             "VIO in the loop, no ground truth; map from VIO's landmarks"
             + (" and the people the detector sees" if objects else ""))
    vio_row = (["VIO error vs truth (mean of means / worst)",
                f"{m['vio_error_mean_m_mean']:.3f} / "
                f"{max(r.get('vio_error_max_m', math.nan) for r in results):.3f} m", "-"]
               if nav_source == "vio" else ["VIO", "not in the loop (--nav vio)", "-"])
    print_table(
        f"veg bench maze: {n} seeded mazes (STAGE: {stage})",
        ["metric", "Veg (this run)", "paper Table 12"],
        [["path length (mean)", f"{m['path_m_mean']:.1f} m (shortest "
                                f"{m['shortest_m_mean']:.1f} m)", f"{PAPER['path_m']} m"],
         ["deviation from planned (mean of means)", f"{m['deviation_mean_m_mean']:.3f} m",
          PAPER["deviation_m"]],
         ["deviation from planned (worst max)", f"{m['deviation_max_m_worst']:.3f} m", "-"],
         ["success", count_text(len(ok), n), count_text(*PAPER_SUCCESS)],
         ["mission time (mean)", f"{m['time_s_mean']:.1f} s", "-"],
         ["collisions (mean)", f"{m['collisions_mean']:.2f}", "-"],
         ["replans (mean)", f"{m['replans_mean']:.1f}", "1 Hz"],
         vio_row,
         ["relocalizations", (f"{m['vio_relocalisations_mean']:.1f} mean (VIO resets "
                              f"{m['vio_resets_mean']:.1f} mean)" if relocalise
                              else "off (--no-reloc)") if nav_source == "vio"
          else "n/a (ground truth)", PAPER["relocalizations"]]])
    path = write_result("maze", m, seed)
    print(f"figures: {out_dir}/trial_*.png")
    print_provenance(seed, path)
    return m
