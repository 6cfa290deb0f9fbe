"""Generate the firmware's airframe constants and LQR gains (``fc_firmware/generated/gains.h``).

DESIGN.md §6: gains come from the airframe model through python-control, never typed by hand.
For each attitude axis the plant is the rigid body with the motors' first-order lag,

    theta' = omega,   omega' = tau / J,   tau' = (tau_cmd - tau) / T_m,

discretised with a zero-order hold at the firmware loop rate, and ``control.dlqr`` gives
``tau_cmd = -K [theta_err, omega_err, tau_est]`` (the firmware estimates the delivered torque
``tau_est`` by running its own commands through the same lag: a model-based observer).

Two presets:

* ``veg`` (default): Q = diag(1/theta_ref^2, q_omega, 0) and R = 1/tau_ref^2 (Bryson's rule).
  The weights are chosen *saturation-aware*: ``tau_ref`` is searched so that a 5 degree step
  on the linear model asks for at most ``PEAK_TORQUE_FRACTION`` of the torque the mixer can
  give around hover, and ``q_omega`` is the least damping that keeps the step's overshoot
  within 1 % (the first value on a x1.6 ladder up from 1e-5 q_theta that does; starting the
  ladder at 1e-3 q_theta, as before, already met the bound and left the loop more damped
  and 10 ms slower than the rule asks). A faster design would only saturate the motors on
  the very step it is judged by.
* ``paper``: the paper's Q = diag(5, 0.1) (roll/pitch), diag(1, 0.05) (yaw), R = 0.01 on the
  2-state model without lag (its third gain is 0), discretised the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import control
import numpy as np

from companion.airframe import Airframe, load_airframe

LOOP_HZ = 100  # firmware loop rate: the measured AVR step (simavr) fits 100 Hz, not more
PEAK_TORQUE_FRACTION = 0.9  # of the torque available, on a 5 deg step (0.8: 80.3 ms SITL rise)
MAX_OVERSHOOT = 0.01
STEP_RAD = math.radians(5.0)
GAINS_HEADER = Path(__file__).resolve().parents[2] / "fc_firmware" / "generated" / "gains.h"


@dataclass(frozen=True)
class AxisGains:
    """LQR gain row for one axis and the weights that produced it."""

    k: tuple[float, float, float]
    q: tuple[float, float, float]
    r: float


def axis_torque_limit_nm(af: Airframe, axis: str) -> float:
    """Largest torque about ``axis`` the X mixer can give around hover without losing lift.

    Each rotor can move by ``min(T_max - T_hover, T_hover)`` from hover thrust; roll/pitch use
    all four rotors at lever ``L/sqrt(2)``, yaw uses them at lever ``km/kf``.
    """
    t_hover = af.mass_kg * af.gravity_m_s2 / 4
    dt = min(af.max_thrust_per_rotor_n - t_hover, t_hover)
    lever = af.yaw_moment_ratio_m if axis == "yaw" else af.arm_xy_m
    return 4 * dt * lever


def _inertia(af: Airframe, axis: str) -> float:
    return {"roll": af.inertia_kg_m2.xx, "pitch": af.inertia_kg_m2.yy, "yaw": af.inertia_kg_m2.zz}[
        axis
    ]


def discrete_axis_model(j: float, tau_m: float, dt: float, with_lag: bool = True):
    """ZOH-discretised (A, B) of the attitude axis model."""
    if with_lag:
        a = np.array([[0, 1, 0], [0, 0, 1 / j], [0, 0, -1 / tau_m]])
        b = np.array([[0], [0], [1 / tau_m]])
    else:
        a = np.array([[0, 1], [0, 0]])
        b = np.array([[0], [1 / j]])
    sysd = control.c2d(control.ss(a, b, np.eye(a.shape[0]), 0), dt, method="zoh")
    return np.asarray(sysd.A), np.asarray(sysd.B)


def step_response(ad, bd, k, tau_m, dt, step_rad=STEP_RAD, t_end_s=1.0):
    """Closed-loop step on the discrete model with the firmware's torque observer.

    Returns (time, angle, commanded torque).
    """
    n = int(t_end_s / dt)
    x = np.zeros(ad.shape[0])
    tau_est = 0.0
    alpha = math.exp(-dt / tau_m)
    k = np.asarray(k, dtype=float).ravel()
    theta = np.zeros(n)
    u_log = np.zeros(n)
    for i in range(n):
        err = np.array([x[0] - step_rad, x[1], tau_est])[: len(k)]
        u = -float(k @ err) if len(k) == 3 else -float(k[:2] @ err[:2])
        x = ad @ x + bd.ravel() * u
        tau_est = alpha * tau_est + (1 - alpha) * u
        theta[i] = x[0]
        u_log[i] = u
    return np.arange(n) * dt, theta, u_log


def _lqr(ad, bd, q, r):
    k, _, _ = control.dlqr(ad, bd, np.diag(q), np.array([[r]]))
    return np.asarray(k).ravel()


def design_veg_axis(af: Airframe, axis: str, dt: float = 1 / LOOP_HZ) -> AxisGains:
    """Saturation-aware LQR for one axis (see the module docstring)."""
    j = _inertia(af, axis)
    tau_m = af.motor_time_constant_s
    ad, bd = discrete_axis_model(j, tau_m, dt)
    tau_avail = axis_torque_limit_nm(af, axis)
    q_theta = 1 / STEP_RAD**2

    def design(tau_ref: float, q_omega: float):
        q = (q_theta, q_omega, 0.0)
        r = 1 / tau_ref**2
        k = _lqr(ad, bd, q, r)
        _, th, u = step_response(ad, bd, k, tau_m, dt)
        return k, q, r, float(np.max(np.abs(u))), float(th.max() / STEP_RAD - 1)

    # Bisect tau_ref (log scale) for the peak-torque target; raise damping from almost none
    # until the overshoot fits (the least-damped, fastest design within the bound).
    q_omega = 1e-5 * q_theta
    for _ in range(40):
        lo, hi = 1e-4 * tau_avail, 10 * tau_avail
        for _ in range(60):
            mid = math.sqrt(lo * hi)
            _, _, _, peak, _ = design(mid, q_omega)
            if peak > PEAK_TORQUE_FRACTION * tau_avail:
                hi = mid
            else:
                lo = mid
        k, q, r, peak, overshoot = design(lo, q_omega)
        if overshoot <= MAX_OVERSHOOT:
            break
        q_omega *= 1.6
    return AxisGains(tuple(float(v) for v in k), q, r)


def design_paper_axis(af: Airframe, axis: str, dt: float = 1 / LOOP_HZ) -> AxisGains:
    """The paper's weights on the 2-state model (no motor lag)."""
    j = _inertia(af, axis)
    ad, bd = discrete_axis_model(j, af.motor_time_constant_s, dt, with_lag=False)
    q = (1.0, 0.05) if axis == "yaw" else (5.0, 0.1)
    r = 0.01
    k = _lqr(ad, bd, q, r)
    return AxisGains((float(k[0]), float(k[1]), 0.0), (*q, 0.0), r)


def _f(v: float) -> str:
    s = f"{v:.6g}"  # 6 digits: float32 precision, stable across library versions
    if "." not in s and "e" not in s:
        s += ".0"
    return s + "f"


def render_header(af: Airframe) -> str:
    """The text of gains.h for ``af``."""
    axes = ("roll", "pitch", "yaw")
    veg = {a: design_veg_axis(af, a) for a in axes}
    paper = {a: design_paper_axis(af, a) for a in axes}
    lines = [
        "/* GENERATED by `veg fw gains` (companion/fw/gains.py) from the airframe",
        f" * '{af.name}'. Do not edit: change the airframe or the tool and regenerate;",
        " * `veg fw gains --check` (run by the tests) fails when this file is stale. */",
        "#ifndef FC_GAINS_H",
        "#define FC_GAINS_H",
        "",
        f"#define FC_LOOP_HZ {LOOP_HZ}",
        f"#define FC_AF_MASS_KG {_f(af.mass_kg)}",
        f"#define FC_AF_GRAVITY_M_S2 {_f(af.gravity_m_s2)}",
        f"#define FC_AF_IXX {_f(af.inertia_kg_m2.xx)}",
        f"#define FC_AF_IYY {_f(af.inertia_kg_m2.yy)}",
        f"#define FC_AF_IZZ {_f(af.inertia_kg_m2.zz)}",
        f"#define FC_AF_KF {_f(af.thrust_coeff_n_s2)}",
        f"#define FC_AF_KM {_f(af.drag_torque_coeff_nm_s2)}",
        f"#define FC_AF_ARM_XY_M {_f(af.arm_xy_m)}  /* L / sqrt(2) */",
        f"#define FC_AF_YAW_RATIO_M {_f(af.yaw_moment_ratio_m)}  /* km / kf */",
        f"#define FC_AF_W_MAX_RAD_S {_f(af.max_rotor_speed_rad_s)}",
        f"#define FC_AF_T_MAX_N {_f(af.max_thrust_per_rotor_n)}  /* per rotor */",
        f"#define FC_AF_MOTOR_TAU_S {_f(af.motor_time_constant_s)}",
        f"#define FC_AF_TAU_MAX_RP_NM {_f(axis_torque_limit_nm(af, 'roll'))}",
        f"#define FC_AF_TAU_MAX_YAW_NM {_f(axis_torque_limit_nm(af, 'yaw'))}",
        "",
        "/* LQR rows K = [angle, rate, delivered torque], tau_cmd = -K x (N m).",
        f" * veg preset: saturation-aware, 5 deg step peak <= {PEAK_TORQUE_FRACTION:.0%} of the",
        f" * available torque, overshoot <= {MAX_OVERSHOOT:.0%} (linear model with motor lag). */",
    ]
    for preset, table in (("VEG", veg), ("PAPER", paper)):
        for axis, g in table.items():
            name = f"FC_LQR_{preset}_{axis.upper()}"
            lines.append(
                f"#define {name} {{{', '.join(_f(v) for v in g.k)}}}"
                f"  /* Q=diag({', '.join(f'{v:.6g}' for v in g.q)}) R={g.r:.6g} */"
            )
    lines += ["", "#endif", ""]
    return "\n".join(lines)


def generate(airframe: str = "veg_quad", path: Path = GAINS_HEADER) -> Path:
    """Write gains.h from the named airframe; return its path."""
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(render_header(load_airframe(airframe)))
    return path


def is_current(airframe: str = "veg_quad", path: Path = GAINS_HEADER) -> bool:
    """True when the committed header equals what the tool generates now."""
    return path.is_file() and path.read_text() == render_header(load_airframe(airframe))
