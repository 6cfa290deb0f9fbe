"""Onboard vision in `veg companion`: the camera thread (a video file played at its pace) and
the vision component (FC pose on each frame, the worker process, reports to the GCS)."""

from __future__ import annotations

import os
import signal
import time

import numpy as np
import pytest

from companion.errors import VegError
from companion.vision.detector import DEFAULT_MODEL

OURS = DEFAULT_MODEL


def _frames(n: int = 4):
    from sitl.detection_data import RenderConfig, render_world

    return [img for img, _ in render_world("field", 2003, n, np.random.default_rng(8),
                                           RenderConfig())]


def _video(tmp_path, frames, dt_s: float = 0.1):
    import cv2

    path = tmp_path / "cam.avi"
    h, w = frames[0].shape[:2]
    out = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 1.0 / dt_s, (w, h))
    for f in frames:
        out.write(f)
    out.release()
    ts = tmp_path / "cam.txt"
    ts.write_text("".join(f"{k * dt_s:.3f}\n" for k in range(len(frames))))
    return path, ts


def test_camera_thread_plays_a_video_at_its_pace_and_keeps_the_newest_frame(tmp_path):
    from companion.vision.camera import CameraThread, open_camera

    frames = _frames(4)
    video, ts = _video(tmp_path, frames, dt_s=0.2)
    cam = CameraThread(open_camera(str(video), str(ts)))
    try:
        t0 = time.monotonic()
        got = []
        while time.monotonic() - t0 < 5:
            running = cam.running  # before the take: the last frame may come as it ends
            f = cam.latest()
            if f is not None:
                got.append((time.monotonic() - t0, f))
            elif not running:
                break
            time.sleep(0.01)
        assert not cam.running and cam.error == "the camera source ended"
        assert [f.seq for _, f in got] == [0, 1, 2, 3]  # read 10x faster than it comes
        assert got[-1][0] > 0.5  # paced by the timestamps (0.6 s from first to last)
        assert got[0][1].image.shape == frames[0].shape  # colour (BGR) for the detector
        assert cam.latest() is None  # each frame is handed out once
    finally:
        cam.close()
    slow = CameraThread(open_camera(str(video), str(ts)), realtime=False)
    deadline = time.monotonic() + 5
    while slow.running and time.monotonic() < deadline:
        time.sleep(0.01)
    assert slow.frames == 4 and slow.replaced == 3  # nobody took them: only the newest kept
    assert slow.latest().seq == 3
    slow.close()


def test_open_camera_names_what_is_missing(tmp_path):
    from companion.vision.camera import open_camera

    with pytest.raises(VegError, match="no such device or video file"):
        open_camera(str(tmp_path / "nothing.avi"))
    video, _ = _video(tmp_path, _frames(1))
    with pytest.raises(VegError, match="needs --timestamps"):
        open_camera(str(video))
    with pytest.raises(VegError, match="no such device"):
        open_camera("/dev/video97")


def _fc_pose(n: float, e: float, d: float):
    from companion.link import dialect
    from companion.link.framing import Codec

    mav, fc = dialect.load(), Codec(1, 1)
    pos = mav.MAVLink_local_position_ned_message(0, n, e, d, 0.0, 0.0, 0.0)
    att = mav.MAVLink_attitude_quaternion_message(0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)
    return [fc.decode(fc.pack(pos)), fc.decode(fc.pack(att))]


@pytest.mark.skipif(not OURS.is_file(), reason=f"Veg's detector not trained: {OURS}")
def test_vision_component_puts_the_fc_pose_on_frames_and_reports_detections(tmp_path):
    from companion.vio.calibration import sitl_calibration
    from companion.vio.sources import Frame
    from companion.vision.component import VisionComponent
    from companion.vision.worker import VisionWorker, WorkerSettings
    from sitl.camera import CameraModel

    frames = _frames(4)
    calib = sitl_calibration(CameraModel(width=320, height=240))
    queue = [Frame(k, 0.1 * k, img) for k, img in enumerate(frames)]
    worker = VisionWorker(WorkerSettings(str(OURS), tuple(map(tuple, calib.K.tolist())),
                                         str(tmp_path / "s.sqlite"), min_confidence=0.3))
    comp = VisionComponent(lambda: queue.pop(0) if queue else None, worker, calib.r_body_cam,
                           calib.t_body_cam, rate_hz=5.0, image_size=(320, 240))
    try:
        out = comp.step(0.0, [])  # a frame, but no FC pose yet: not sent
        assert out == [] and comp.no_pose == 1 and comp.submitted == 0
        kinds, now = [], 0.0
        while now < 30.0 and (queue or worker.busy):
            now += 0.05
            inbox = _fc_pose(2.0, 1.0, -1.5)
            for m in comp.step(now, inbox):
                kinds.append(m.get_type())
                assert (m.get_srcSystem(), m.get_srcComponent()) == (1, 100)
            if worker.busy:
                time.sleep(0.02)
        assert comp.submitted >= 2 and "VEG_DETECTION" in kinds
        # a degenerate attitude on the link is no attitude: the last good one stays
        bad = _fc_pose(2.0, 1.0, -1.5)[1]
        bad.q1 = bad.q2 = bad.q3 = bad.q4 = 0.0
        comp.step(now + 0.01, [bad])
        assert np.allclose(comp._q, [1.0, 0.0, 0.0, 0.0])
        # the FC's pose goes stale: frames are kept back, not stamped with an old pose
        queue.append(Frame(9, 0.9, frames[0]))
        assert comp.step(now + 5.0, []) == [] and comp.no_pose == 2
        # a frame of another size than the calibration's: refused and said once
        queue += [Frame(10, 1.0, frames[0][:120, :160]), Frame(11, 1.1, frames[0][:120, :160])]
        said = comp.step(now + 6.0, _fc_pose(2.0, 1.0, -1.5))
        assert [m.get_type() for m in said] == ["STATUSTEXT"] and "320x240" in said[0].text
        assert comp.step(now + 7.0, _fc_pose(2.0, 1.0, -1.5)) == [] and comp.wrong_size == 2
        os.kill(worker.pid, signal.SIGKILL)
        worker._proc.join(10)
        lost = comp.step(now + 8.0, [])
        assert any("worker stopped" in m.text for m in lost if m.get_type() == "STATUSTEXT")
        assert comp.step(now + 9.0, []) == []  # said once; the node runs on
    finally:
        worker.close()
