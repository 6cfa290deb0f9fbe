"""The vision pipeline on rendered SITL frames: detections placed on the ground near the
true object, logged (and surviving a kill), reported on MAVLink; bad frames skipped."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from companion.vision.detector import DEFAULT_MODEL
from companion.vision.survlog import LogRow, SurveillanceLog, export, read_rows

OURS = DEFAULT_MODEL


@pytest.mark.skipif(not OURS.is_file(), reason=f"Veg's detector not trained: {OURS}")
def test_people_in_rendered_frames_are_reported_where_they_stand(tmp_path):
    from companion.vision.detector import Detector
    from companion.vision.pipeline import CameraPose, VisionPipeline
    from sitl.camera import CameraModel
    from sitl.detection_data import RenderConfig, render_world

    poses: list = []
    frames = render_world("field", 2002, 10, np.random.default_rng(5), RenderConfig(), poses)
    k = CameraModel(width=320, height=240).K
    log = SurveillanceLog(tmp_path / "surv.sqlite")
    pipe = VisionPipeline(Detector.load(OURS), k, log=log)
    errors = []
    from companion.vision.evaluate import iou

    for i, ((img, truth), (r, cam, world)) in enumerate(zip(frames, poses, strict=True)):
        msgs = pipe.process(img, i, 1000 * i, CameraPose(r, cam, cam))
        people = [o.center for o in world.objects if o.cls == "person"]
        true_boxes = [b for c, b in truth if c == "person"]
        for m in msgs:
            if m.get_type() != "VEG_DETECTION" or m.object_class != 0 or not np.isfinite(m.x):
                continue
            box = (m.bbox_x * 320, m.bbox_y * 240, (m.bbox_x + m.bbox_w) * 320,
                   (m.bbox_y + m.bbox_h) * 240)
            if any(iou(box, t) > 0.5 for t in true_boxes):  # a true person's box
                err, n, e = min((np.hypot(m.x - n, m.y - e), n, e) for n, e, _ in people)
                # relative to the range: a pixel near the horizon is metres on the ground
                errors.append(err / np.hypot(n - cam[0], e - cam[1]))
    assert pipe.process(np.zeros((0, 0, 3), np.uint8), 99, 0, CameraPose(r, cam, cam)) == []
    assert pipe.bad_frames == 1 and "not a BGR uint8 image" in pipe.last_error
    log.close()
    assert len(errors) >= 4
    assert np.median(errors) < 0.15  # of the range: the box's foot point on the ground
    rows = read_rows(tmp_path / "surv.sqlite")
    assert len(rows) >= len(errors) and all(Path(r["crop"]).is_file() for r in rows)


def test_the_log_survives_a_kill_and_exports(tmp_path):
    db = tmp_path / "surv.sqlite"
    writer = (
        "import sys, time\n"
        "from companion.vision.survlog import LogRow, SurveillanceLog\n"
        f"log = SurveillanceLog({str(db)!r}, crops=False)\n"
        "for k in range(100000):\n"
        "    log.write_frame([LogRow(k, k, 'object', 'person', 0.9, (1, 2, 3, 4), 7,\n"
        "                            (0, 0, -1, 0), (float(k), 2.0, 0.0))])\n"
        "    if k == 20: print('ready', flush=True)\n"
    )
    proc = subprocess.Popen([sys.executable, "-c", writer], stdout=subprocess.PIPE, text=True)
    assert proc.stdout.readline().strip() == "ready"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    rows = read_rows(db)
    assert len(rows) >= 21
    assert [r["frame"] for r in rows] == list(range(len(rows)))  # no frame lost or half-written
    n = export(db, tmp_path / "s.csv", tmp_path / "s.geojson")
    assert n == len(rows)
    assert (tmp_path / "s.csv").read_text().splitlines()[0].startswith("time_us,frame,kind")
    import json

    doc = json.loads((tmp_path / "s.geojson").read_text())
    assert len(doc["features"]) == n and doc["features"][3]["geometry"]["coordinates"] == [2, 3]
    SurveillanceLog(tmp_path / "more.sqlite").write_frame(
        [LogRow(1, 1, "face", "unknown", 0.2, (0, 0, 1, 1), 0, (0, 0, 0, 0),
                (float("nan"),) * 3)])
    assert read_rows(tmp_path / "more.sqlite")[0]["label"] == "unknown"


@pytest.mark.skipif(not OURS.is_file(), reason=f"Veg's detector not trained: {OURS}")
def test_the_worker_process_reports_frames_and_its_death_is_survived(tmp_path):
    from companion.link.framing import FrameScanner
    from companion.vision.worker import VisionWorker, WorkerSettings
    from sitl.camera import CameraModel
    from sitl.detection_data import RenderConfig, render_world

    poses: list = []
    frames = render_world("field", 2003, 4, np.random.default_rng(8), RenderConfig(), poses)
    k = CameraModel(width=320, height=240).K
    worker = VisionWorker(WorkerSettings(str(OURS), tuple(map(tuple, k)),
                                         str(tmp_path / "w.sqlite"), min_confidence=0.3))
    try:
        kinds = []
        scanner = FrameScanner()
        for i, ((img, _), (r, cam, _)) in enumerate(zip(frames, poses, strict=True)):
            assert worker.submit(img, i, 1000 * i, (r, cam, cam, 0.0))
            assert not worker.submit(img, i, 0, (r, cam, cam, 0.0))  # busy: dropped
            packed = worker.poll(timeout_s=60.0)
            kinds += [m.get_type() for m in scanner.feed(b"".join(packed))]
        assert worker.done == 4 and worker.dropped == 4
        assert "VEG_DETECTION" in kinds
        os.kill(worker.pid, signal.SIGKILL)
        worker._proc.join(10)
        assert not worker.alive
        assert not worker.submit(frames[0][0], 9, 0, (r, cam, cam, 0.0))
        assert worker.poll() == []
    finally:
        worker.close()
    assert len(read_rows(tmp_path / "w.sqlite")) >= 1  # what it logged before it died
