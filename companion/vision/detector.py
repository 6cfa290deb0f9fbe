"""Object detection with OpenCV's DNN module: person, car, backpack, cell phone.

A model is a Darknet pair (``.cfg`` + ``.weights``, e.g. Yolo-Fastest) or an ONNX file,
with a class-names file (one name per line, the model's class order). Its classes are
mapped to Veg's four by name (COCO's ``person``, ``car``, ``backpack``, ``cell phone``);
the others are dropped. Output layouts decoded (detected from the output's shape):

* Darknet YOLO layers through ``cv2.dnn``: rows ``[cx, cy, w, h, objectness, scores...]``
  normalised to the image;
* YOLOv5 ONNX export: ``(1, N, 5 + C)`` rows ``[cx, cy, w, h, obj, scores...]`` in input
  pixels;
* YOLOv8 ONNX export: ``(1, 4 + C, N)``, no objectness, input pixels.

Confidence = objectness x class score (YOLOv8: the class score); boxes under
``conf_threshold`` are dropped, then per-class non-maximum suppression
(``cv2.dnn.NMSBoxes``) at ``nms_iou``. The input is letterboxed to ``input_px`` square
(aspect kept, grey padding) so that boxes map back exactly.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from companion.errors import VegError
from companion.mission.schema import CLASSES  # the mission's classes, VEG_OBJECT_CLASS order

#: Veg's own detector, shipped with the package (companion/vision/train_detector.py)
DEFAULT_MODEL = Path(__file__).resolve().parent / "models" / "veg_det.onnx"


@dataclass(frozen=True)
class Detection:
    """One object in image pixels (x1, y1, x2, y2)."""

    cls: str
    conf: float
    box: tuple[float, float, float, float]


@dataclass(frozen=True)
class DetectorConfig:
    """Settings of :class:`Detector`."""

    input_px: int = 320
    conf_threshold: float = 0.25
    nms_iou: float = 0.45
    classes: tuple[str, ...] = CLASSES  # the class filter (a subset of CLASSES)
    threads: int = 1  # OpenCV threads: one core, as on the Pi beside VIO
    # keep the aspect with grey bars (True), stretch (False), or the model's own convention
    # (None: Darknet resizes, measured on coco128 with Yolo-Fastest-xl mAP 0.28 vs 0.20
    # letterboxed; YOLOv5/v8 exports letterbox)
    letterbox: bool | None = None


def _read_names(path: Path) -> list[str]:
    if not path.is_file():
        raise VegError(f"detector: class-names file {path} not found")
    names = [ln.strip() for ln in path.read_text().splitlines() if ln.strip()]
    if not names:
        raise VegError(f"detector: class-names file {path} is empty")
    return names


@dataclass
class Detector:
    """A loaded model and its decoder (see the module docstring)."""

    model_path: Path
    names: list[str]
    cfg: DetectorConfig = field(default_factory=DetectorConfig)

    def __post_init__(self) -> None:
        bad = [c for c in self.cfg.classes if c not in CLASSES]
        if bad:
            raise VegError(f"detector: unknown class(es) {', '.join(bad)}; "
                           f"valid: {', '.join(CLASSES)}")
        self.model_path = Path(self.model_path)
        p = self.model_path
        try:
            if p.suffix == ".cfg":
                weights = p.with_suffix(".weights")
                if not p.is_file() or not weights.is_file():
                    raise VegError(f"detector: Darknet model needs {p} and {weights}")
                self.net = cv2.dnn.readNetFromDarknet(str(p), str(weights))
                self.layout = "darknet"
            elif p.suffix == ".onnx":
                if not p.is_file():
                    raise VegError(f"detector: model file {p} not found")
                self.net = cv2.dnn.readNetFromONNX(str(p))
                self.layout = "onnx"
            else:
                raise VegError(f"detector: {p}: give a Darknet .cfg (with its .weights beside "
                               "it) or an .onnx file")
        except cv2.error as err:
            raise VegError(f"detector: {p} is not a model OpenCV can load "
                           f"({str(err).strip().splitlines()[-1][:120]})") from None
        # OpenCV's thread count is process-wide: set once here (the pipeline has a process of
        # its own on the vehicle), not on every frame
        cv2.setNumThreads(self.cfg.threads)
        self.net.setPreferableBackend(cv2.dnn.DNN_BACKEND_OPENCV)
        self.net.setPreferableTarget(cv2.dnn.DNN_TARGET_CPU)
        self.out_names = self.net.getUnconnectedOutLayersNames()
        # model class index -> Veg class name, for the classes kept
        self.keep = {i: n for i, n in enumerate(self.names) if n in self.cfg.classes}
        if not self.keep:
            raise VegError(f"detector: none of {', '.join(self.cfg.classes)} is among the "
                           f"model's {len(self.names)} class names")

    @classmethod
    def load(cls, model: str | Path, names: str | Path | None = None,
             cfg: DetectorConfig | None = None) -> Detector:
        """Load ``model`` (``.cfg`` or ``.onnx``); ``names`` defaults to ``<model>.names``,
        else ``coco.names`` in the same folder."""
        model = Path(model)
        if not model.is_file():
            raise VegError(f"detector: model file {model} not found")
        if names is None:
            for cand in (model.with_suffix(".names"), model.parent / "coco.names"):
                if cand.is_file():
                    names = cand
                    break
            else:
                raise VegError(f"detector: no class-names file for {model} (looked for "
                               f"{model.with_suffix('.names').name} and coco.names); give one")
        return cls(model, _read_names(Path(names)), cfg or DetectorConfig())

    def _letterbox(self, image: np.ndarray) -> tuple[np.ndarray, float | tuple, float, float]:
        h, w = image.shape[:2]
        s = self.cfg.input_px
        if not (self.cfg.letterbox if self.cfg.letterbox is not None
                else self.layout != "darknet"):
            return cv2.resize(image, (s, s), interpolation=cv2.INTER_AREA), (s / w, s / h), 0, 0
        k = min(s / w, s / h)
        nw, nh = round(w * k), round(h * k)
        px, py = (s - nw) / 2, (s - nh) / 2
        canvas = np.full((s, s, 3), 114, dtype=np.uint8)
        x0, y0 = int(px), int(py)
        canvas[y0:y0 + nh, x0:x0 + nw] = cv2.resize(image, (nw, nh), interpolation=cv2.INTER_AREA)
        return canvas, k, x0, y0

    def detect(self, image: np.ndarray) -> list[Detection]:
        """Detections in ``image`` (BGR uint8) in its own pixels; a clear error for a bad
        frame (the caller skips it and goes on with the next)."""
        img = np.asarray(image)
        if img.size == 0 or img.ndim != 3 or img.shape[2] != 3 or img.dtype != np.uint8:
            raise VegError(f"detector: frame of shape {img.shape} and dtype {img.dtype} is not "
                           "a BGR uint8 image")
        canvas, k, x0, y0 = self._letterbox(img)
        s = self.cfg.input_px
        blob = cv2.dnn.blobFromImage(canvas, 1 / 255.0, (s, s), swapRB=True, crop=False)
        self.net.setInput(blob)
        outs = self.net.forward(self.out_names)
        boxes, confs, ids = self._decode(outs)
        dets = []
        h, w = img.shape[:2]
        for c in set(ids):
            idx = [i for i, v in enumerate(ids) if v == c]
            b = [boxes[i] for i in idx]
            keep = cv2.dnn.NMSBoxes(b, [confs[i] for i in idx], self.cfg.conf_threshold,
                                    self.cfg.nms_iou)
            for j in np.asarray(keep).ravel():
                bx, by, bw, bh = b[int(j)]
                kx, ky = k if isinstance(k, tuple) else (k, k)
                x1, y1 = (bx - x0) / kx, (by - y0) / ky
                box = (max(x1, 0.0), max(y1, 0.0), min(x1 + bw / kx, w), min(y1 + bh / ky, h))
                dets.append(Detection(self.keep[c], float(confs[idx[int(j)]]), box))
        return sorted(dets, key=lambda d: -d.conf)

    def _decode(self, outs) -> tuple[list, list, list]:
        """(xywh boxes in input pixels, confidences, model class ids) above the threshold."""
        s = self.cfg.input_px
        rows, scale, has_obj = [], 1.0, True
        for o in outs:
            a = np.asarray(o)
            if self.layout == "darknet":
                rows.append(a.reshape(-1, a.shape[-1]))
                scale = s
            elif a.ndim == 3 and a.shape[1] == 4 + len(self.names):  # YOLOv8: (1, 4+C, N)
                rows.append(a[0].T)
                has_obj = False
            elif a.ndim == 3 and a.shape[2] == 5 + len(self.names):  # YOLOv5: (1, N, 5+C)
                rows.append(a[0])
            else:
                raise VegError(f"detector: output of shape {a.shape} is neither YOLOv5 "
                               f"(1, N, {5 + len(self.names)}) nor YOLOv8 "
                               f"(1, {4 + len(self.names)}, N) for {len(self.names)} classes")
        r = np.concatenate(rows) if rows else np.zeros((0, 5 + len(self.names)))
        cls_scores = r[:, 5:] if has_obj else r[:, 4:]
        kept = np.array(sorted(self.keep))
        sc = cls_scores[:, kept] * (r[:, 4:5] if has_obj else 1.0)
        best = sc.argmax(axis=1)
        conf = sc[np.arange(len(sc)), best]
        m = conf >= self.cfg.conf_threshold
        xywh = r[m, :4] * scale
        boxes = [[float(cx - w / 2), float(cy - h / 2), float(w), float(h)]
                 for cx, cy, w, h in xywh]
        return boxes, conf[m].astype(float).tolist(), [int(kept[b]) for b in best[m]]
