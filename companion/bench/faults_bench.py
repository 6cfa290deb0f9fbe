"""``veg bench faults``: rotor faults in SITL, the model-based FDI against the paper's
threshold rule, emergency landing on a zone (paper Tables 8 and 13).

Each trial is the real firmware in lockstep with the reference rigid body (motor lag,
saturation, IMU noise, Dryden turbulence), flying one scenario: hover, straight line,
turning, or the maze (pybullet, a seeded 6 x 6 maze with its three landing pads in dead
ends: start cell to goal cell through the corridors, the emergency routed to a pad by the
navigator's A*; walls count collisions). STAGE of the maze scenario: position from mocap
and the map surveyed (the true maze), not VIO's (issue 6). The FC's telemetry, as
it would reach the companion, feeds the detector under test; at its confirmation the bench
does what the companion's emergency path does (companion/fdi/emergency.py): commands the FC
into motor-loss mode (a loss estimated at >= 50 %; a smaller one keeps four-rotor
control), picks a landing zone (``reachable`` policy) and streams the route-then-descend
profile. Seeded per trial: faulty rotor, total or partial loss, fault time, wind.

The false-alarm campaign flies fault-free segments (aggressive steps, 5 m/s turbulence,
hard landings at 1.5 m/s and take-offs, payload mass -20 % and +20 %) with both detectors
listening; every alarm there is false.
"""

from __future__ import annotations

import csv
import math
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from companion.airframe import load_airframe
from companion.bench.controllers_bench import _airframe_variant
from companion.bench.results import (
    RESULTS_DIR,
    count_text,
    print_provenance,
    print_table,
    proportion_ci95,
    write_result,
)
from companion.fdi.baseline import ThresholdFdi
from companion.fdi.detector import ModelFdi
from companion.fdi.emergency import (
    EmergencyConfig,
    EmergencyLanding,
    LandingZone,
    choose_zone,
    navigator_planner,
    stopping_point,
    straight_route,
    thrust_to_weight,
)
from companion.fdi.model import RotorModel
from companion.fdi.samples import FcSampleCollator
from companion.mapping.navigator import PREFERRED_CLEARANCE_M
from companion.missionrun import polyline_distances
from sitl.lockstep import Lockstep, LockstepConfig

ALT_M = 1.5
SCENARIOS = ("hover", "line", "turn", "maze")
DETECTORS = ("model", "threshold")
ZONES = [LandingZone("A", 3.0, -2.0), LandingZone("B", -3.0, 3.0), LandingZone("C", 9.0, 3.0),
         LandingZone("D", 4.0, 5.0)]
PAPER_T8 = {"line": (1.2, 1.1, 0.6), "maze": (1.5, 2.3, 0.8), "hover": (0.9, 0.5, 0.3),
            "turn": (1.6, 2.9, 1.2)}  # detection s, path deviation m, touchdown offset m
PAPER_T13 = {"landing_offset": "0.65 +- 0.12 m", "detection": "1.3 +- 0.2 s",
             "recovery": "8/10", "deviation": "0.32 +- 0.06 m"}
LOSS_FOR_MOTOR_LOSS_MODE = 0.5


def _nominal(scenario: str, t: float) -> tuple[np.ndarray, np.ndarray]:
    """Nominal target (NED) and velocity of an open-ground scenario at ``t`` s after its
    start (the maze's comes from the navigator: :class:`_MazeRoute`)."""
    if scenario == "hover":
        return np.array([0.0, 0.0, -ALT_M]), np.zeros(3)
    if scenario == "line":  # 12 m north at 1 m/s
        d = min(t, 12.0)
        v = 1.0 if t < 12.0 else 0.0
        return np.array([d, 0.0, -ALT_M]), np.array([v, 0.0, 0.0])
    if scenario == "turn":  # circle of 2 m radius at 1 m/s, centred 2 m east
        w = 0.5
        a = w * t
        pos = np.array([2.0 * math.sin(a), 2.0 - 2.0 * math.cos(a), -ALT_M])
        vel = np.array([math.cos(a), math.sin(a), 0.0])
        return pos, vel
    raise ValueError(scenario)


class _MazeRoute:
    """The maze scenario's nominal flight: start cell to goal cell through the corridors on
    the surveyed map, timed by the navigator (0.8 m/s), which also routes the emergency."""

    def __init__(self, world, t0_s: float, pos_ned: np.ndarray,
                 clearance_m: float | None = None) -> None:
        from companion.mapping.navigator import Navigator
        from companion.missionrun import surveyed_grid

        self.nav = Navigator(surveyed_grid(world), v_max_m_s=0.8, require_seen=False,
                             prefer_clearance_m=clearance_m or PREFERRED_CLEARANCE_M)
        self.t0 = t0_s
        if not self.nav.plan(t0_s, tuple(pos_ned), (*world.goal, -ALT_M)):
            raise RuntimeError(f"maze seed {world.seed}: {self.nav.reason}")

    def __call__(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        sp = self.nav.setpoint(self.t0 + t)
        if sp is None:
            raise RuntimeError(f"maze route lost: {self.nav.reason}")
        return np.array(sp[0]), np.array(sp[1])


@dataclass
class _Listener:
    """FC telemetry -> detectors, as the companion's FDI component receives it."""

    model: RotorModel
    kinds: tuple[str, ...]
    collator: FcSampleCollator = field(default_factory=FcSampleCollator)
    reports: list = field(default_factory=list)
    seen: int = 0
    timeline: list = field(default_factory=list)

    def __post_init__(self) -> None:
        self.model_fdi = ModelFdi(self.model) if "model" in self.kinds else None
        self.threshold = ThresholdFdi(self.model) if "threshold" in self.kinds else None

    def __call__(self, sim: Lockstep) -> None:
        msgs = sim.messages
        for m in msgs[self.seen:]:
            if self.model_fdi is not None:
                for iv in self.collator.feed(m):
                    for r in self.model_fdi.update(iv):
                        self.reports.append(("model", sim.t_s, r))
            if self.threshold is not None:
                for r in self.threshold.feed(m):
                    self.reports.append(("threshold", sim.t_s, r))
        self.seen = len(msgs)
        if len(msgs) > 20000:  # keep memory flat over 30-minute campaigns
            del msgs[:]
            self.seen = 0
        if self.model_fdi is not None and sim.step_count % 10 == 0:
            s = sim.vehicle.state
            self.timeline.append((sim.t_s, float(self.model_fdi.s_dyn.max()),
                                  float(self.model_fdi.s_esc.max()), *sim.u.tolist(),
                                  float(s.pos_m[2])))


def _tilt_deg(q) -> float:
    return math.degrees(math.acos(max(-1.0, min(1.0, 1 - 2 * (q[1] ** 2 + q[2] ** 2)))))


def _take_off(sim: Lockstep) -> None:
    if not sim.wait_healthy(5.0):
        raise RuntimeError("vehicle not healthy")
    sim.arm()
    sim.command(sim.mav.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, float("nan"), 0, 0, ALT_M)
    sim.run_until(lambda: sim.mode() == "HOLD", 15.0)
    sim.run(1.0)
    p = sim.vehicle.state.pos_m
    sim.goto(float(p[0]), float(p[1]), -ALT_M)
    sim.set_mode("OFFBOARD")


def trial(scenario: str, seed: int, detector: str, clearance_m: float | None = None) -> dict:
    """One seeded fault flight with ``detector`` in charge; returns its metrics.
    ``clearance_m``: the maze route's preferred clearance (None: the navigator's default)."""
    rng = np.random.default_rng(1000 * SCENARIOS.index(scenario) + seed)
    motor = int(rng.integers(4))
    remaining = 0.0 if rng.random() < 0.6 else float(rng.uniform(0.3, 0.7))
    maze = scenario == "maze"
    # outdoors 1-4 m/s wind with turbulence; in the maze's corridors a 0.3-1 m/s draught
    wind = float(rng.uniform(0.3, 1.0) if maze else rng.uniform(1.0, 4.0))
    t_fault = float(rng.uniform(3.0, 12.0) if maze else rng.uniform(2.0, 6.0))
    cfg = LockstepConfig(seed=seed, wind_m_s=wind, wind_dir_rad=float(rng.uniform(0, 2 * math.pi)),
                         **({"backend": "pybullet", "world": "maze"} if maze else {}))
    sim = Lockstep(cfg)
    try:
        return _fly_trial(sim, scenario, seed, detector, motor, remaining, t_fault,
                          clearance_m)
    finally:
        if maze:
            sim.vehicle.close()


def _fly_trial(sim: Lockstep, scenario: str, seed: int, detector: str, motor: int,
               remaining: float, t_fault: float, clearance_m: float | None = None) -> dict:
    model = RotorModel.from_airframe(load_airframe(sim.cfg.airframe))
    listen = _Listener(model, (detector,))
    sim.ticks_hook.append(listen)
    _take_off(sim)
    t0 = sim.t_s
    if scenario == "maze":
        world = sim.vehicle.world
        route = _MazeRoute(world, t0, sim.vehicle.state.pos_m.copy(), clearance_m)
        nominal = route
        zones = [LandingZone(p.name, *p.center) for p in world.pads]
        planner = navigator_planner(route.nav)
    else:
        nominal = lambda t: _nominal(scenario, t)  # noqa: E731
        zones, planner = ZONES, straight_route
    out = {"scenario": scenario, "seed": seed, "detector": detector, "motor": motor,
           "thrust_left": remaining, "wind_m_s": sim.cfg.wind_m_s, "t_fault_s": t_fault,
           "t0_abs_s": t0}
    injected = False
    emergency = None
    flown: list[np.ndarray] = []
    last_vz = 0.0
    while sim.t_s - t0 < t_fault + 60.0:
        t = sim.t_s - t0
        if not injected and t >= t_fault:
            sim.vehicle.rotors.faults.thrust_scale[motor] = remaining
            injected = True
        if listen.reports and emergency is None:
            _, t_det, rep = listen.reports[0]
            out.update(detected=1, detection_s=t_det - t0 - t_fault, identified=rep.motor,
                       correct=int(rep.motor == motor), channel=rep.channel,
                       loss_at_alarm=rep.thrust_loss)
            if listen.model_fdi is not None:  # it refines its thrust-loss estimate first
                sim.run_until(lambda: not listen.model_fdi.refining, 1.0)
            loss = (listen.model_fdi.loss[rep.motor] if listen.model_fdi is not None
                    else math.nan)
            out["loss_est"] = float(loss)
            ml_mode = not (loss < LOSS_FOR_MOTOR_LOSS_MODE)  # NaN (no estimate): motor-loss
            out["motor_loss_mode"] = int(ml_mode)
            twr = thrust_to_weight(model, rep.motor, 1.0 if ml_mode else loss)
            pos, vel = sim.vehicle.state.pos_m.copy(), sim.vehicle.state.vel_m_s.copy()
            cfg = EmergencyConfig()
            choice = choose_zone(zones, stopping_point(pos, vel, cfg), twr, cfg, planner)
            emergency = EmergencyLanding(choice, pos, sim.t_s, twr, cfg, vel)
            out["zone"] = choice.zone.name
            out["route_m"] = choice.route_m
            if ml_mode:  # the command, then the route's first target in the same UART
                # batch, as the FDI component sends them (companion/fdi/component.py)
                sim.send(sim.mav.MAVLink_command_long_message(
                    1, 1, sim.mav.VEG_CMD_DO_MOTOR_LOSS, 0, rep.motor, 0, 0, 0, 0, 0, 0))
        if emergency is not None:
            if out["motor_loss_mode"] and "motor_loss_entered_s" not in out \
                    and sim.mode() == "MOTOR_LOSS":
                out["motor_loss_entered_s"] = sim.t_s - t0 - t_fault
            pos, vel = emergency.target(sim.t_s)
            st = sim.vehicle.state
            if sim.t_s - emergency.t0 < emergency.t_cruise_end:
                flown.append(st.pos_m[:2].copy())
        else:
            pos, vel = nominal(t)
        sim.goto(*map(float, pos), vel=tuple(map(float, vel)))
        for _ in range(5):
            sim.run(0.01)
            st = sim.vehicle.state
            if st.pos_m[2] < -0.05:
                last_vz = float(st.vel_m_s[2])
            if injected and st.pos_m[2] > -0.02:
                break
        st = sim.vehicle.state
        if injected and st.pos_m[2] > -0.02:  # touchdown
            break
    st = sim.vehicle.state
    out.setdefault("detected", 0)
    touched = st.pos_m[2] > -0.02
    out["touchdown"] = int(touched)
    out["touchdown_vz_m_s"] = last_vz if touched else math.nan
    out["tilt_at_touchdown_deg"] = _tilt_deg(st.q) if touched else math.nan
    sim.run(1.0)  # does it stay upright?
    out["upright"] = int(touched and _tilt_deg(sim.vehicle.state.q) < 30.0)
    if emergency is not None and touched:
        z = emergency.choice.zone
        out["touchdown_offset_m"] = float(np.hypot(st.pos_m[0] - z.north_m,
                                                   st.pos_m[1] - z.east_m))
        if flown:
            d = polyline_distances(np.array(flown), emergency.route)
            out["route_dev_mean_m"] = float(d.mean())
            out["route_dev_max_m"] = float(d.max())
    out["collisions"] = int(sim.vehicle.collisions)
    # reports after the first: a second fault that was never injected is a false alarm
    out["later_reports"] = max(len(listen.reports) - 1, 0)
    out["recovered"] = int(out.get("correct", 0) == 1 and out["upright"] == 1
                           and out.get("touchdown_offset_m", math.inf) <= 0.3
                           and out["touchdown_vz_m_s"] <= 1.0 and out["collisions"] == 0)
    out["timeline"] = listen.timeline
    return out


# ---- fault-free campaign ----
FA_SEGMENTS = ("aggressive", "turbulence", "hard_landings", "mass_minus_20", "mass_plus_20")


def false_alarm_segment(kind: str, seed: int, seconds: float, tmp: Path) -> dict:
    """Fly ``seconds`` of fault-free flight of one kind with both detectors listening."""
    rng = np.random.default_rng(seed)
    airframe = "veg_quad"
    wind = 2.0
    if kind == "turbulence":
        wind = 5.0
    if kind.startswith("mass"):
        airframe = _airframe_variant(tmp, mass=0.8 if "minus" in kind else 1.2)
    sim = Lockstep(LockstepConfig(seed=seed, airframe=airframe, wind_m_s=wind,
                                  wind_dir_rad=float(rng.uniform(0, 2 * math.pi))))
    model = RotorModel.from_airframe(load_airframe("veg_quad"))  # the detectors' nominal model
    listen = _Listener(model, DETECTORS)
    sim.ticks_hook.append(listen)
    _take_off(sim)
    t_end = sim.t_s + seconds
    tested0 = 0
    while sim.t_s < t_end:
        if kind == "hard_landings":
            p = sim.vehicle.state.pos_m
            for _ in range(60):  # 1.5 m/s down into the ground
                sim.goto(float(p[0]), float(p[1]), 1.0, vel=(0.0, 0.0, 1.5))
                sim.run(0.05)
            sim.command(sim.mav.MAV_CMD_COMPONENT_ARM_DISARM, 0, 21196)
            sim.run(1.0)
            _take_off(sim)
            sim.run(2.0)
            continue
        goal = np.array([rng.uniform(-4, 4), rng.uniform(-4, 4), -rng.uniform(1.0, 2.5)])
        hold = 1.5 if kind == "aggressive" else 4.0
        for _ in range(int(hold * 20)):
            sim.goto(*map(float, goal))
            sim.run(0.05)
    m = listen.model_fdi
    return {"kind": kind, "seed": seed, "seconds": seconds,
            "alarms_model": sum(1 for r in listen.reports if r[0] == "model"),
            "alarms_threshold": sum(1 for r in listen.reports if r[0] == "threshold"),
            "tested_intervals": m.samples_tested - tested0 if m else 0,
            "hard_contacts": int(sim.vehicle.hard_contacts),
            "max_stat_fraction": max((row[1] for row in listen.timeline), default=0.0)
            / m.cfg.cusum_h if m else math.nan,
            "reports": [(r[0], round(r[1], 2), r[2].motor, r[2].channel)
                        for r in listen.reports]}


# ---- report ----
def _plot_timeline(path: Path, tr: dict) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tl = np.array(tr["timeline"])
    if tl.size == 0:
        return
    fig, ax = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    t = tl[:, 0]
    ax[0].semilogy(t, np.maximum(tl[:, 1], 1e-3), label="CUSUM dynamics (max over rotors)")
    ax[0].semilogy(t, np.maximum(tl[:, 2], 1e-3), label="CUSUM ESC")
    ax[0].axhline(20.0, color="k", ls=":", label="threshold h")
    for a in ax:
        a.axvline(tr["t_abs_fault_s"], color="r", ls="--", label="fault")
        if "t_abs_detect_s" in tr:
            a.axvline(tr["t_abs_detect_s"], color="g", ls="--", label="confirmed")
    ax[0].legend(fontsize=7)
    for i in range(4):
        ax[1].plot(t, tl[:, 3 + i], label=f"rotor {i}")
    ax[1].set_ylabel("command u")
    ax[1].legend(fontsize=7)
    ax[2].plot(t, -tl[:, 7])
    ax[2].set_ylabel("altitude m")
    ax[2].set_xlabel("time s")
    fig.suptitle(f"{tr['scenario']} seed {tr['seed']}: rotor {tr['motor']} at "
                 f"{tr['thrust_left']:.0%} thrust")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


TRIAL_COLUMNS = ("scenario", "detector", "seed", "motor", "thrust_left", "wind_m_s",
                 "t_fault_s", "detected", "detection_s", "identified", "loss_at_alarm",
                 "loss_est", "motor_loss_mode", "motor_loss_entered_s", "zone", "route_m",
                 "route_dev_max_m", "touchdown_offset_m", "touchdown_vz_m_s", "upright",
                 "collisions", "later_reports", "recovered")


def _write_trials(path: Path, rows: list[dict]) -> None:
    """One row per trial (what the tables summarise), for finding the one that failed."""
    with path.open("w", newline="") as f:
        w = csv.DictWriter(f, TRIAL_COLUMNS, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow({k: (round(v, 4) if isinstance(v, float) else v)
                        for k, v in r.items() if k in TRIAL_COLUMNS})


def _mean(rows, key) -> float:
    vals = [r[key] for r in rows if key in r and r[key] == r[key]]
    return float(np.mean(vals)) if vals else math.nan


def run(quick: bool = False, seed: int = 0, trials: int | None = None,
        false_alarm_minutes: float | None = None,
        clearance_m: float | None = None) -> dict[str, float]:
    """Fly the campaign, print the tables beside the paper's, write JSON and figures.
    ``clearance_m``: the maze route's preferred clearance (None: the navigator's default)."""
    n = trials or (2 if quick else 10)
    fa_min = false_alarm_minutes if false_alarm_minutes is not None else (1.0 if quick else 30.0)
    out_dir = RESULTS_DIR / "bench" / "faults"
    out_dir.mkdir(parents=True, exist_ok=True)
    rows: list[dict] = []
    for scenario in SCENARIOS:
        for det in DETECTORS:
            for k in range(n):
                r = trial(scenario, seed + k, det, clearance_m)
                if k == 0 and det == "model":
                    t_f = r["t0_abs_s"] + r["t_fault_s"]
                    _plot_timeline(out_dir / f"timeline_{scenario}.png", {
                        **r, "t_abs_fault_s": t_f,
                        **({"t_abs_detect_s": t_f + r["detection_s"]} if r["detected"] else {})})
                r.pop("timeline")
                rows.append(r)
                print(f"{scenario:6s} {det:9s} seed {seed + k}: rotor {r['motor']} "
                      f"{r['thrust_left']:.0%} left -> "
                      + (f"detected {r['detection_s'] * 1e3:.0f} ms as {r['identified']} "
                         f"loss {r.get('loss_est', math.nan):.2f} "
                         f"offset {r.get('touchdown_offset_m', math.nan):.2f} m "
                         f"vz {r['touchdown_vz_m_s']:.2f} upright {r['upright']}"
                         if r["detected"] else "NOT detected"), flush=True)
    # false alarms
    seg_s = fa_min * 60.0 / len(FA_SEGMENTS)
    fa = []
    with tempfile.TemporaryDirectory() as tmp:
        for i, kind in enumerate(FA_SEGMENTS):
            fa.append(false_alarm_segment(kind, seed + 100 + i, seg_s, Path(tmp)))
            print(f"fault-free {kind}: {seg_s:.0f} s, false alarms model "
                  f"{fa[-1]['alarms_model']} threshold {fa[-1]['alarms_threshold']}", flush=True)
    m = _summarise(rows, fa, n, fa_min)
    m["maze_route_clearance_m"] = clearance_m or PREFERRED_CLEARANCE_M
    path = write_result("faults", m, seed)
    _write_trials(out_dir / "trials.csv", rows)
    for r in rows:
        if r["detector"] == "model" and not r["recovered"]:
            why = [k for k, bad in (("collision", r["collisions"]),
                                    ("not upright", not r["upright"]),
                                    ("offset > 0.3 m", r.get("touchdown_offset_m", math.inf) > 0.3),
                                    ("wrong rotor", not r.get("correct", 0))) if bad]
            print(f"not recovered (model): {r['scenario']} seed {r['seed']}: {', '.join(why)}")
    print(f"per trial: {out_dir}/trials.csv; figures: {out_dir}/timeline_*.png")
    print_provenance(seed, path)
    return m


def _summarise(rows: list[dict], fa: list[dict], n: int, fa_min: float) -> dict:
    m: dict[str, float] = {"trials_per_scenario": n, "false_alarm_minutes": fa_min}
    table = []
    for scenario in SCENARIOS:
        for det in DETECTORS:
            rs = [r for r in rows if r["scenario"] == scenario and r["detector"] == det]
            det_rs = [r for r in rs if r["detected"]]
            pre = f"{scenario}_{det}_"
            m[pre + "detected"] = len(det_rs)
            m[pre + "detection_s_mean"] = _mean(det_rs, "detection_s")
            m[pre + "detection_s_max"] = max((r["detection_s"] for r in det_rs),
                                             default=math.nan)
            m[pre + "identified_correct"] = sum(r.get("correct", 0) for r in rs)
            errs = [abs(r["loss_est"] - (1 - r["thrust_left"])) for r in det_rs
                    if r.get("loss_est", math.nan) == r.get("loss_est", math.nan)]
            m[pre + "loss_abs_error_mean"] = float(np.mean(errs)) if errs else math.nan
            m[pre + "route_dev_mean_m"] = _mean(rs, "route_dev_mean_m")
            m[pre + "route_dev_max_m"] = max((r.get("route_dev_max_m", math.nan) for r in rs),
                                             default=math.nan)
            m[pre + "touchdown_offset_m_mean"] = _mean(rs, "touchdown_offset_m")
            vzs = [r["touchdown_vz_m_s"] for r in rs if math.isfinite(r["touchdown_vz_m_s"])]
            m[pre + "touchdown_vz_m_s_max"] = max(vzs, default=math.nan)
            m[pre + "upright"] = sum(r["upright"] for r in rs)
            m[pre + "recovered"] = sum(r["recovered"] for r in rs)
            m[pre + "collisions"] = sum(r["collisions"] for r in rs)
            m[pre + "false_second_reports"] = sum(r["later_reports"] for r in rs)
            paper = PAPER_T8[scenario]
            table.append([scenario, det, f"{len(det_rs)}/{len(rs)}",
                          f"{m[pre + 'detection_s_mean'] * 1e3:.0f} ms "
                          f"(max {m[pre + 'detection_s_max'] * 1e3:.0f})",
                          f"{m[pre + 'identified_correct']}/{len(rs)}",
                          f"{m[pre + 'loss_abs_error_mean']:.2f}",
                          f"{m[pre + 'route_dev_mean_m']:.3f} / {m[pre + 'route_dev_max_m']:.2f}",
                          f"{m[pre + 'touchdown_offset_m_mean']:.3f}",
                          f"{m[pre + 'touchdown_vz_m_s_max']:.2f}",
                          f"{m[pre + 'upright']}/{len(rs)}", m[pre + "collisions"],
                          f"{m[pre + 'recovered']}/{len(rs)}",
                          f"{paper[0]} s / {paper[1]} m / {paper[2]} m"])
    print_table("veg bench faults: rotor faults in SITL (paper Table 8 beside; "
                "maze: mocap + surveyed map)",
                ["scenario", "FDI", "detected", "detection", "rotor right", "|loss err|",
                 "route dev mean/max m", "offset m", "vz max m/s", "upright", "collisions",
                 "recovered",
                 "paper det / dev / offset"], table)
    for det in DETECTORS:
        rs = [r for r in rows if r["detector"] == det]
        m[f"{det}_false_second_reports"] = sum(r["later_reports"] for r in rs)
        m[f"{det}_recovered"] = sum(r["recovered"] for r in rs)
        m[f"{det}_trials"] = len(rs)
        m[f"{det}_recovered_ci95_low"], m[f"{det}_recovered_ci95_high"] = proportion_ci95(
            m[f"{det}_recovered"], len(rs))
        m[f"{det}_false_alarms"] = sum(f[f"alarms_{det}"] for f in fa)
    for f in fa:
        m[f"fa_{f['kind']}_model"] = f["alarms_model"]
        m[f"fa_{f['kind']}_threshold"] = f["alarms_threshold"]
        m[f"fa_{f['kind']}_max_stat_fraction"] = f["max_stat_fraction"]
    allm = [r for r in rows if r["detector"] == "model"]
    allt = [r for r in rows if r["detector"] == "threshold"]
    m["target_detection_le_0_1_s"] = int(all(r.get("detection_s", math.inf) <= 0.1 for r in allm))
    m["target_identification_100pct"] = int(all(r.get("correct", 0) for r in allm))
    m["target_zero_false_alarms"] = int(m["model_false_alarms"] == 0 and fa_min >= 30)
    m["target_recoveries_all"] = int(m["model_recovered"] == len(allm))
    print_table("veg bench faults: repeatability and false alarms (paper Table 13 beside)",
                ["metric", "model-based (ours)", "threshold (paper's rule)", "paper Table 13"],
                [["detection time (mean)",
                  f"{_mean([r for r in allm if r['detected']], 'detection_s') * 1e3:.0f} ms",
                  f"{_mean([r for r in allt if r['detected']], 'detection_s') * 1e3:.0f} ms",
                  PAPER_T13["detection"]],
                 ["emergency landing offset (mean)",
                  f"{_mean(allm, 'touchdown_offset_m'):.3f} m",
                  f"{_mean(allt, 'touchdown_offset_m'):.3f} m",
                  PAPER_T13["landing_offset"]],
                 ["route deviation (mean)", f"{_mean(allm, 'route_dev_mean_m'):.3f} m",
                  f"{_mean(allt, 'route_dev_mean_m'):.3f} m",
                  PAPER_T13["deviation"]],
                 ["recovered (upright, <= 0.3 m, <= 1 m/s, no collision)",
                  count_text(m["model_recovered"], m["model_trials"]),
                  count_text(m["threshold_recovered"], m["threshold_trials"]),
                  PAPER_T13["recovery"]],
                 [f"false alarms in {fa_min:g} min fault-free", m["model_false_alarms"],
                  m["threshold_false_alarms"], "-"],
                 ["false second faults after a real one", m["model_false_second_reports"],
                  m["threshold_false_second_reports"], "-"]])
    return m
