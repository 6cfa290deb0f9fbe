"""Object detection: the DNN decoder on a real model (when the shared data is present), its
errors, the AP evaluation, the rendered training data and Veg's shipped model."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from companion.errors import VegError
from companion.vision.data import shared_data
from companion.vision.detector import DEFAULT_MODEL, Detection, Detector, DetectorConfig
from companion.vision.evaluate import Sample, average_precision, evaluate, iou, load_yolo

YF = shared_data() / "models" / "yolo-fastest-1.1"
COCO = shared_data() / "coco128"
OURS = DEFAULT_MODEL
needs_yf = pytest.mark.skipif(not (YF / "yolo-fastest-1.1.cfg").is_file() or not COCO.is_dir(),
                              reason=f"shared evaluation data absent: {YF}, {COCO}")


@needs_yf
def test_yolo_fastest_finds_the_person_in_a_coco_image():
    det = Detector.load(YF / "yolo-fastest-1.1-xl.cfg")
    (sample,) = [s for s in load_yolo(COCO) if s.image.stem == "000000000036"]
    found = det.detect(cv2.imread(str(sample.image)))
    (gt,) = [b for c, b in sample.boxes if c == "person"]
    assert any(d.cls == "person" and iou(d.box, gt) > 0.7 for d in found)
    assert {d.cls for d in found} <= {"person", "car", "backpack", "cell phone"}
    only_cars = Detector.load(YF / "yolo-fastest-1.1-xl.cfg",
                              cfg=DetectorConfig(classes=("car",)))
    assert all(d.cls == "car" for d in only_cars.detect(cv2.imread(str(sample.image))))


def test_bad_models_and_frames_get_clear_errors(tmp_path):
    with pytest.raises(VegError, match="not found"):
        Detector.load(tmp_path / "none.onnx", names=tmp_path / "x.names")
    (tmp_path / "m.pt").write_bytes(b"")
    (tmp_path / "m.names").write_text("person\n")
    with pytest.raises(VegError, match=r"give a Darknet \.cfg"):
        Detector.load(tmp_path / "m.pt")
    (tmp_path / "bad.onnx").write_bytes(b"this is no onnx")
    (tmp_path / "bad.names").write_text("person\n")
    with pytest.raises(VegError, match="not a model OpenCV can load"):
        Detector.load(tmp_path / "bad.onnx")
    with pytest.raises(VegError, match="no class-names file"):
        Detector.load(_touch(tmp_path / "alone.onnx"))
    if OURS.is_file():
        (tmp_path / "dogs.names").write_text("dog\ncat\n")
        with pytest.raises(VegError, match="none of person"):
            Detector.load(OURS, names=tmp_path / "dogs.names")
        det = Detector.load(OURS)
        for frame in (np.zeros((0, 0, 3), np.uint8), np.zeros((240, 320), np.uint8),
                      np.zeros((240, 320, 3), np.float32)):
            with pytest.raises(VegError, match="not a BGR uint8 image"):
                det.detect(frame)
        assert isinstance(det.detect(np.zeros((240, 320, 3), np.uint8)), list)
    with pytest.raises(VegError, match="unknown class"):
        Detector(OURS, ["person"], DetectorConfig(classes=("dog",)))


def test_average_precision_of_perfect_missing_and_spurious_detections():
    gt = [Sample(Path("a.png"), [("person", (0, 0, 10, 10)), ("car", (20, 20, 40, 30))])]
    perfect = [[Detection("person", 0.9, (0, 0, 10, 10)), Detection("car", 0.8, (21, 20, 40, 30))]]
    assert evaluate(gt, perfect)["map50"] == pytest.approx(1.0)
    assert evaluate(gt, [[]])["map50"] == 0.0
    # a confident false positive ranked above the true one: AP 0.5 for that class
    noisy = [[Detection("person", 0.95, (50, 50, 60, 60)),
              Detection("person", 0.9, (0, 0, 10, 10))]]
    r = evaluate(gt, noisy, classes=("person",))
    assert r["per_class"]["person"]["ap50"] == pytest.approx(0.5)
    assert r["per_class"]["person"]["precision"] == 0.5 and r["per_class"]["person"]["recall"] == 1
    assert average_precision(np.array([0.5, 1.0]), np.array([1.0, 0.5])) == pytest.approx(0.75)


def test_rendered_images_come_with_boxes_of_what_is_visible():
    from sitl.detection_data import RenderConfig, render_world

    rng = np.random.default_rng(3)
    frames = render_world("field", 7, 6, rng, RenderConfig())
    assert len(frames) == 6
    labelled = 0
    for img, boxes in frames:
        assert img.shape == (240, 320, 3) and img.dtype == np.uint8
        for cls, (x1, y1, x2, y2) in boxes:
            assert cls in ("person", "car", "backpack", "cell phone")
            assert 0 <= x1 < x2 <= 320 and 0 <= y1 < y2 <= 240
        labelled += bool(boxes)
    assert labelled >= 4  # the camera is aimed at an object each time (occlusion aside)


@pytest.mark.skipif(not OURS.is_file(), reason=f"Veg's detector not trained: {OURS}")
def test_the_shipped_detector_finds_objects_in_held_out_renders():
    from sitl.detection_data import RenderConfig, render_world

    det = Detector.load(OURS)
    rng = np.random.default_rng(11)
    frames = render_world("maze", 2001, 12, rng, RenderConfig())  # a seed no set uses
    samples = [Sample(Path(f"{i}.png"), b) for i, (_, b) in enumerate(frames)]
    found = [det.detect(img) for img, _ in frames]
    assert evaluate(samples, found)["per_class"]["person"]["recall"] >= 0.5  # generous
    assert OURS.stat().st_size < 5_000_000


def test_the_shipped_detector_was_trained_on_the_worlds_as_they_look_now():
    """A change to how the worlds render (sitl.detection_data.RENDER_VERSION) needs the model
    retrained: trained on flat-coloured people, it found none at 1.5-2.5 m once they wore
    textured clothes."""
    import json

    from sitl.detection_data import RENDER_VERSION

    card = json.loads(OURS.with_suffix(".json").read_text())
    assert card["render_version"] == RENDER_VERSION, \
        "retrain: python -m companion.vision.train_detector (the train extra)"


def _touch(p: Path) -> Path:
    p.write_bytes(b"")
    return p
