"""Detection metrics: AP at IoU 0.5 per class (PASCAL VOC's all-point interpolation, Everingham
et al. 2010), mAP over the classes present, precision and recall at the operating threshold,
on a YOLO-format data set (``images/`` + ``labels/`` with ``class cx cy w h`` normalised)."""

from __future__ import annotations

from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from companion.errors import VegError
from companion.vision.detector import CLASSES, Detection

IMAGE_SUFFIXES = (".jpg", ".jpeg", ".png", ".bmp")


@dataclass(frozen=True)
class Sample:
    """One image and its ground-truth boxes (Veg classes only, image pixels)."""

    image: Path
    boxes: list[tuple[str, tuple[float, float, float, float]]]


def dataset_names(root: Path) -> list[str]:
    """Class names of a YOLO data set: ``names.txt`` or the ``names:`` of a ``*.yaml``."""
    root = Path(root)
    if (root / "names.txt").is_file():
        return [ln.strip() for ln in (root / "names.txt").read_text().splitlines() if ln.strip()]
    import yaml

    for y in sorted(root.glob("*.yaml")):
        names = (yaml.safe_load(y.read_text()) or {}).get("names")
        if isinstance(names, dict):
            return [names[k] for k in sorted(names)]
        if isinstance(names, list):
            return names
    raise VegError(f"data set {root}: no names.txt and no *.yaml with names:")


def load_yolo(root: Path) -> list[Sample]:
    """The samples of a YOLO-format folder (images/ and labels/ side by side, any depth)."""
    root = Path(root)
    if not (root / "images").is_dir():
        raise VegError(f"data set {root}: no images/ folder (YOLO layout: images/, labels/)")
    names = dataset_names(root)
    out = []
    for img in sorted(p for p in (root / "images").rglob("*") if p.suffix.lower()
                      in IMAGE_SUFFIXES):
        lab = root / "labels" / img.relative_to(root / "images").with_suffix(".txt")
        h, w = cv2.imread(str(img), cv2.IMREAD_UNCHANGED).shape[:2]
        boxes = []
        if lab.is_file():
            for ln_no, ln in enumerate(lab.read_text().splitlines(), 1):
                parts = ln.split()
                if not parts:
                    continue
                if len(parts) != 5:
                    raise VegError(f"{lab}:{ln_no}: expected 'class cx cy w h', got {ln!r}")
                c, cx, cy, bw, bh = int(parts[0]), *map(float, parts[1:])
                name = names[c] if 0 <= c < len(names) else None
                if name in CLASSES:
                    boxes.append((name, ((cx - bw / 2) * w, (cy - bh / 2) * h,
                                         (cx + bw / 2) * w, (cy + bh / 2) * h)))
        out.append(Sample(img, boxes))
    if not out:
        raise VegError(f"data set {root}: no images")
    return out


def iou(a, b) -> float:
    """Intersection over union of two (x1, y1, x2, y2) boxes."""
    ix = max(0.0, min(a[2], b[2]) - max(a[0], b[0]))
    iy = max(0.0, min(a[3], b[3]) - max(a[1], b[1]))
    inter = ix * iy
    union = (a[2] - a[0]) * (a[3] - a[1]) + (b[2] - b[0]) * (b[3] - b[1]) - inter
    return inter / union if union > 0 else 0.0


def average_precision(recall: np.ndarray, precision: np.ndarray) -> float:
    """VOC all-point interpolated AP from a precision/recall curve."""
    r = np.concatenate([[0.0], recall, [1.0]])
    p = np.concatenate([[0.0], precision, [0.0]])
    p = np.maximum.accumulate(p[::-1])[::-1]
    i = np.flatnonzero(r[1:] != r[:-1])
    return float(np.sum((r[i + 1] - r[i]) * p[i + 1]))


def evaluate(samples: Iterable[Sample], detections: list[list[Detection]],
             classes: tuple[str, ...] = CLASSES, iou_min: float = 0.5,
             operating_conf: float = 0.25) -> dict:
    """AP@``iou_min`` per class and their mean over the classes with ground truth; precision
    and recall of the detections at or above ``operating_conf``."""
    samples = list(samples)
    out: dict = {"per_class": {}}
    aps = []
    for cls in classes:
        gts = [[b for c, b in s.boxes if c == cls] for s in samples]
        n_gt = sum(len(g) for g in gts)
        dets = sorted(((d.conf, i, d.box) for i, ds in enumerate(detections) for d in ds
                       if d.cls == cls), key=lambda t: -t[0])
        used = [np.zeros(len(g), dtype=bool) for g in gts]
        tp = np.zeros(len(dets))
        for k, (_, i, box) in enumerate(dets):
            best, j_best = iou_min, -1
            for j, g in enumerate(gts[i]):
                o = iou(box, g)
                if o >= best and not used[i][j]:
                    best, j_best = o, j
            if j_best >= 0:
                used[i][j_best] = True
                tp[k] = 1
        conf = np.array([d[0] for d in dets])
        ctp = np.cumsum(tp)
        recall = ctp / n_gt if n_gt else np.zeros(len(dets))
        precision = ctp / np.arange(1, len(dets) + 1) if len(dets) else np.zeros(0)
        ap = average_precision(recall, precision) if n_gt else float("nan")
        at = conf >= operating_conf
        n_at = int(at.sum())
        tp_at = float(tp[at].sum())
        row = {"gt": n_gt, "detections": len(dets), "ap50": ap,
               "precision": tp_at / n_at if n_at else float("nan"),
               "recall": tp_at / n_gt if n_gt else float("nan")}
        out["per_class"][cls] = row
        if n_gt:
            aps.append(ap)
    out["map50"] = float(np.mean(aps)) if aps else float("nan")
    return out


def run_detector(samples: list[Sample], detect: Callable[[np.ndarray], list[Detection]]
                 ) -> tuple[list[list[Detection]], np.ndarray]:
    """Detections per sample and the wall time of each call (s)."""
    import time

    dets, times = [], []
    for s in samples:
        img = cv2.imread(str(s.image), cv2.IMREAD_COLOR)
        t = time.perf_counter()
        dets.append(detect(img))
        times.append(time.perf_counter() - t)
    return dets, np.array(times)


def hog_people(conf_scale: float = 1.0) -> Callable[[np.ndarray], list[Detection]]:
    """OpenCV's HOG + linear SVM people detector (Dalal & Triggs 2005) as a baseline; its SVM
    margin is squashed to 0..1 by a logistic so that it ranks like a confidence."""
    hog = cv2.HOGDescriptor()
    hog.setSVMDetector(cv2.HOGDescriptor_getDefaultPeopleDetector())

    cv2.setNumThreads(1)  # one core, as the CNN detectors are timed (process-wide)

    def detect(img: np.ndarray) -> list[Detection]:
        h, w = img.shape[:2]
        k = min(1.0, 640 / max(h, w))  # its 64 x 128 window needs the full resolution
        small = cv2.resize(img, (round(w * k), round(h * k))) if k < 1 else img
        rects, weights = hog.detectMultiScale(small, winStride=(8, 8), padding=(8, 8),
                                              scale=1.05)
        return [Detection("person", float(1 / (1 + np.exp(-conf_scale * float(wt)))),
                          (x / k, y / k, (x + bw) / k, (y + bh) / k))
                for (x, y, bw, bh), wt in zip(rects, np.ravel(weights), strict=True)]

    return detect
