"""The VIO component: FC IMU in, frames stamped on the FC clock through TIMESYNC, estimates out
as VISION_POSITION_ESTIMATE with a covariance from the tracking state, nothing while lost;
and the estimator in a worker process."""

from __future__ import annotations

import time

import numpy as np
import pytest

from companion.link import dialect
from companion.vio.component import VioComponent, VioOutput, VioOutputSettings, WorkerVio
from companion.vio.sources import Frame

MAV = dialect.load()


class FakeProcessor:
    """Records what it is given; returns the outputs queued in ``pending``."""

    def __init__(self) -> None:
        self.imu: list[tuple[float, tuple, tuple]] = []
        self.frames: list[Frame] = []
        self.pending: list[VioOutput] = []
        self.dropped = 0
        self.alive = True

    def add_imu(self, t_s, gyro, accel) -> None:
        self.imu.append((t_s, tuple(gyro), tuple(accel)))

    def submit(self, frame: Frame) -> bool:
        self.frames.append(frame)
        return True

    def poll(self) -> list[VioOutput]:
        out, self.pending = self.pending, []
        return out

    def close(self) -> None:
        self.alive = False


class State:
    def __init__(self, t_s, tracking="ok", reset_counter=0, landmarks=50):
        self.t_s, self.tracking, self.reset_counter, self.landmarks = (
            t_s, tracking, reset_counter, landmarks)
        self.pos = np.array([1.0, 2.0, -1.5])
        self.q = np.array([np.cos(0.25), 0.0, 0.0, np.sin(0.25)])  # yaw 0.5 rad


def _imu(src=(1, 1), t_us=2_000_000):
    m = MAV.MAVLink_highres_imu_message(t_us, 0.1, 0.2, -9.8, 0.01, 0.02, 0.03, 0, 0, 0, 0, 0,
                                        0, 0, 0x3F)
    m._header.srcSystem, m._header.srcComponent = src
    return m


class Clock:
    """TimeSync.fc_time_us's contract: raises until synchronised."""

    offset_us: int | None = None

    def __call__(self, local_s: float) -> int:
        if self.offset_us is None:
            raise RuntimeError("TIMESYNC: no reply from the FC yet")
        return round(local_s * 1e6) + self.offset_us


def _component(frames):
    proc, clock = FakeProcessor(), Clock()
    comp = VioComponent(lambda: frames.pop(0) if frames else None, proc, clock)
    return comp, proc, clock


def test_fc_imu_is_forwarded_on_fc_time_and_other_sources_are_not():
    comp, proc, _ = _component([])
    comp.step(0.0, [_imu(), _imu(src=(255, 190)), _imu(src=(1, 100))])
    assert proc.imu == [(2.0, (0.01, 0.02, 0.03), (0.1, 0.2, -9.8))]


def test_frames_are_put_on_the_fc_clock_and_dropped_before_timesync():
    img = np.zeros((4, 4), np.uint8)
    comp, proc, clock = _component([Frame(0, 10.0, img), Frame(1, 10.1, img)])
    comp.step(10.0, [])
    assert proc.frames == [] and comp.unsynced == 1  # no offset: it could not be stamped
    clock.offset_us = 5_000_000
    comp.step(10.1, [])
    assert [f.seq for f in proc.frames] == [1]
    assert proc.frames[0].t_s == pytest.approx(15.1)


def test_estimates_carry_stamp_pose_reset_counter_and_a_state_covariance():
    comp, proc, _ = _component([])
    proc.pending = [VioOutput(State(3.25, "ok", reset_counter=258), 0.04)]
    out = comp.step(0.0, [])
    vpe = [m for m in out if m.get_type() == "VISION_POSITION_ESTIMATE"]
    assert len(vpe) == 1
    m = vpe[0]
    assert m.usec == 3_250_000 and (m.x, m.y, m.z) == (1.0, 2.0, -1.5)
    assert m.yaw == pytest.approx(0.5) and abs(m.roll) < 1e-9 and abs(m.pitch) < 1e-9
    assert m.reset_counter == 258 % 256
    sigma = VioOutputSettings().sigma_ok_m
    assert m.covariance[0] == m.covariance[6] == m.covariance[11] == pytest.approx(sigma ** 2)
    texts = [m.text for m in out if m.get_type() == "STATUSTEXT"]
    assert texts and "tracking ok" in texts[0]
    assert comp.health()["sent"] == 1 and comp.health()["latency_ms"] == 40.0


def test_degraded_tracking_grows_the_covariance_and_lost_sends_nothing():
    comp, proc, _ = _component([])
    s = VioOutputSettings()
    variances = []
    for t in (1.0, 2.0, 4.0):
        proc.pending = [VioOutput(State(t, "degraded", landmarks=5), 0.01)]
        variances += [m.covariance[0] for m in comp.step(t, [])
                      if m.get_type() == "VISION_POSITION_ESTIMATE"]
    assert variances == pytest.approx([s.sigma_ok_m ** 2, (s.sigma_ok_m + 0.1) ** 2,
                                       (s.sigma_ok_m + 0.3) ** 2])
    proc.pending = [VioOutput(State(4.1, "lost", reset_counter=1), 0.01)]
    out = comp.step(4.1, [])
    assert [m.get_type() for m in out] == ["STATUSTEXT"]  # said, but no estimate
    assert "lost" in out[0].text and out[0].severity == 4
    assert comp.withheld == 1
    proc.pending = [VioOutput(State(5.0, "ok", reset_counter=1), 0.01)]
    m = next(m for m in comp.step(5.0, []) if m.get_type() == "VISION_POSITION_ESTIMATE")
    assert m.covariance[0] == pytest.approx(s.sigma_ok_m ** 2) and m.reset_counter == 1


def test_a_relocalisation_is_reported_and_counted():
    from companion.vio.estimator import RelocEvent

    comp, proc, _ = _component([])
    proc.pending = [VioOutput(State(2.0, "ok"), 0.01)]
    comp.step(2.0, [])
    event = RelocEvent(2.1, jump_m=1.37, inliers=31, keyframe_t_s=1.0, applied=True,
                       residual_m=0.05)
    proc.pending = [VioOutput(State(2.1, "ok", reset_counter=1), 0.01, relocalised=event)]
    out = comp.step(2.1, [])
    texts = [m.text for m in out if m.get_type() == "STATUSTEXT"]
    assert texts == ["VIO: relocalised (reset), 1.37 m, 31 pts"]
    vpe = next(m for m in out if m.get_type() == "VISION_POSITION_ESTIMATE")
    assert vpe.reset_counter == 1  # the FC takes the jump whole
    assert comp.health()["relocalisations"] == 1


def test_a_dead_processor_is_reported_once():
    comp, proc, _ = _component([])
    proc.alive = False
    texts = [m.text for m in comp.step(0.0, []) + comp.step(0.1, [])
             if m.get_type() == "STATUSTEXT"]
    assert texts == ["VIO: worker stopped, no position estimates"]


def test_worker_process_runs_the_estimator():
    from companion.vio.calibration import sitl_calibration

    calib = sitl_calibration()
    worker = WorkerVio(calib, origin_ned=(1.0, 2.0, 0.0))
    try:
        for k in range(80):  # 0.8 s at rest: gravity and the gyro bias
            worker.add_imu(k * 0.01, np.zeros(3), np.array([0.0, 0.0, -9.81]))
        img = np.zeros((calib.height, calib.width), np.uint8)
        assert worker.submit(Frame(0, 0.8, img))
        assert not worker.submit(Frame(1, 0.9, img)) and worker.dropped == 1  # one in flight
        got: list[VioOutput] = []
        deadline = time.monotonic() + 60.0
        while not got and time.monotonic() < deadline:
            got = worker.poll()
            time.sleep(0.05)
        assert len(got) == 1
        st = got[0].state
        assert st.tracking == "init" and st.t_s == pytest.approx(0.8)
        assert np.allclose(st.pos, [1.0, 2.0, 0.0], atol=1e-6)  # the start pose it was given
    finally:
        worker.close()
    assert not worker.alive
