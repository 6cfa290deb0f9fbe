"""VIO health: init until a landmark exists, lost for a second after a failed update (with
a new reset_counter), and the estimate held by the zero-velocity update at rest (only with
tracks to show the rest: a black frame is no evidence)."""

from __future__ import annotations

import numpy as np
import pytest

from companion.vio.backend import VioBackend
from companion.vio.calibration import sitl_calibration
from companion.vio.frontend import TrackedFrame


def _frame(t: float, keyframe: bool = True, n_tracked: int = 0) -> TrackedFrame:
    """A frame without landmarks; ``n_tracked`` tracks carried over, none moving."""
    z = np.zeros((0, 2))
    return TrackedFrame(0, t, np.zeros(0, dtype=np.int64), z, z, np.zeros(0, dtype=np.int64),
                        keyframe, n_tracked, 0, 0, 0, 0, 0.0, 0.0)


def _at_rest(vio: VioBackend, t0: float, t1: float) -> None:
    for t in np.arange(t0, t1, 0.01):
        vio.add_imu(float(t), np.zeros(3), np.array([0.0, 0.0, -9.81]))


def test_health_states_and_reset_counter(monkeypatch):
    vio = VioBackend(sitl_calibration())
    _at_rest(vio, 0.0, 0.6)
    s = vio.add_frame(_frame(0.6))
    assert s.tracking == "init" and s.reset_counter == 0
    _at_rest(vio, 0.6, 1.1)
    vio.add_frame(_frame(1.1))  # no tracks (a black frame): no evidence of rest, no ZUPT
    assert vio.zupts == 0
    _at_rest(vio, 1.1, 1.6)
    s = vio.add_frame(_frame(1.6, n_tracked=50))  # tracks that do not move: ZUPT holds it
    assert np.linalg.norm(s.pos) < 1e-3 and np.linalg.norm(s.vel) < 1e-2 and vio.zupts == 1

    def fail(tf):
        raise RuntimeError("Indeterminant linear system")

    monkeypatch.setattr(vio, "_add_keyframe", fail)
    _at_rest(vio, 1.6, 2.6)
    s = vio.add_frame(_frame(2.6))
    assert s.tracking == "lost" and s.reset_counter == 1
    monkeypatch.undo()
    _at_rest(vio, 2.6, 3.8)
    s = vio.add_frame(_frame(3.8))
    assert s.tracking == "init" and s.reset_counter == 1  # lost only for a second


def test_depth_sigma_is_small_with_baseline_across_the_ray_and_large_along_it():
    """The map takes only landmarks whose depth the views determine (estimator's
    MAP_DEPTH_SIGMA_M): a point 2 m to the side of a 0.5 m pass is known to centimetres, one
    straight ahead of the same pass is not known at all."""
    import math

    from companion.vio.backend import depth_sigma_m

    sigma = 1.0 / 250.0  # one pixel at f = 250 px
    pass_m = np.array([[0.0, 0.0, 0.0], [0.25, 0.0, 0.0], [0.5, 0.0, 0.0]])
    side = depth_sigma_m(np.array([0.25, 2.0, 0.0]), pass_m, sigma)
    theta = 2 * math.atan(0.25 / 2.0)  # the widest angle: from the two ends of the pass
    assert side == pytest.approx(math.hypot(0.25, 2.0) * sigma / math.sin(theta), rel=1e-6)
    assert side < 0.05
    ahead = depth_sigma_m(np.array([3.0, 0.01, 0.0]), pass_m, sigma)
    assert ahead > 1.0
    assert depth_sigma_m(np.array([1.0, 1.0, 0.0]), pass_m[:1], sigma) == math.inf
