"""VIO on a recorded SITL flight (maze survey, 320 x 240 camera at 10 Hz, the FC's 100 Hz
HIGHRES_IMU): metric scale from the IMU, position error bounded, no resets."""

from __future__ import annotations

import pytest

pytestmark = [pytest.mark.sitl, pytest.mark.slow]


def test_vio_tracks_a_recorded_maze_flight():
    from companion.vio.calibration import CameraCalibration
    from companion.vio.offline import run_vio
    from sitl.record import record_flight

    rec = record_flight(seed=0, width=320, height=240, workers=2)
    calib = CameraCalibration.model_validate(rec.calibration)
    run = run_vio(rec.arrays(), calib)
    assert run.resets == 0
    assert run.path_gt_m > 12.0  # the vehicle really flew the survey
    assert 0.8 < run.path_vio_m / run.path_gt_m < 1.25  # metric scale, from the IMU
    assert run.ate_rmse_m < 1.5 and run.final_error_m < 2.5  # generous: the bench has figures
    assert run.keyframes > 50
    tracking = [s.tracking for s in run.states]
    assert tracking[0] == "init" and "lost" not in tracking
    assert tracking.count("ok") > 0.7 * len(tracking)  # landmarks in view most of the flight
    assert max(s.features for s in run.states) > 50
