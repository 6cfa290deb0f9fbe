"""Train Veg's detector on images rendered by the SITL worlds and export it to ONNX.

``python -m companion.vision.train_detector --out companion/vision/models`` (the ``train``
extra: torch and onnx; never needed at run time) renders the training set
(sitl.detection_data, world seeds 0-24 of the maze, field and hall; the held-out benchmark
set uses seeds 1000+), trains, and writes ``veg_det.onnx``, ``veg_det.names`` and
``veg_det.json`` (the data card: what it was trained on, how, and its loss curve).

Network: a one-stage, anchor-free, tiny-YOLO-style CNN, 8 convolutions (3x3 conv + batch
norm + leaky ReLU, four of stride 2, then two at the 20 x 20 grid, a 1x1 head), 320 x 320
input, one output cell per 16 x 16 pixels predicting objectness, the four class scores
and the box (centre offset 2 sigmoid(.) - 0.5 in cells, size exp(.) x 64 px). Each
ground-truth box is assigned to the cell of its centre and to the two neighbours nearest
its centre along x and y (YOLOv5's rule, Jocher et al. 2020: three times the positives).
Augmentation: horizontal flips and a random zoom of 0.75-1.25 about the image centre.
Loss: binary cross-entropy on objectness (all cells) and classes (assigned cells), L1 on
the centre offset and log-size (assigned cells). The export decodes in the graph and
writes the YOLOv5 layout (1, N, 5 + C), boxes in input pixels, which
companion.vision.detector reads like any YOLOv5 export.
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import cv2
import numpy as np

from companion.vision.detector import CLASSES

INPUT_PX = 320
STRIDE = 16
SIZE_PRIOR_PX = 64.0
WIDTHS = (8, 16, 32, 32, 64, 64, 64)  # 0.5 x (16, 32, 64, 64, 128, 128, 128): 60 img/s here


def letterbox(img: np.ndarray, boxes: np.ndarray, size: int = INPUT_PX):
    """Aspect-keeping resize onto a grey square (as companion.vision.detector does)."""
    h, w = img.shape[:2]
    k = min(size / w, size / h)
    nw, nh = round(w * k), round(h * k)
    x0, y0 = (size - nw) // 2, (size - nh) // 2
    canvas = np.full((size, size, 3), 114, np.uint8)
    canvas[y0:y0 + nh, x0:x0 + nw] = cv2.resize(img, (nw, nh), interpolation=cv2.INTER_AREA)
    b = boxes.copy()
    if len(b):
        b[:, [1, 3]] = b[:, [1, 3]] * k + x0
        b[:, [2, 4]] = b[:, [2, 4]] * k + y0
    return canvas, b


def load_split(root: Path) -> list[tuple[np.ndarray, np.ndarray]]:
    """(letterboxed RGB image, boxes [cls, x1, y1, x2, y2] in input pixels) per image."""
    out = []
    for img_path in sorted((root / "images").glob("*.png")):
        img = cv2.imread(str(img_path))
        h, w = img.shape[:2]
        rows = []
        lab = root / "labels" / (img_path.stem + ".txt")
        for ln in lab.read_text().splitlines():
            c, cx, cy, bw, bh = map(float, ln.split())
            rows.append([c, (cx - bw / 2) * w, (cy - bh / 2) * h, (cx + bw / 2) * w,
                         (cy + bh / 2) * h])
        canvas, b = letterbox(img, np.array(rows, np.float32).reshape(-1, 5))
        out.append((canvas[:, :, ::-1].copy(), b))
    return out


def _zoom(img: np.ndarray, boxes: np.ndarray, k: float):
    """Scale the image by ``k`` about its centre (grey border), boxes with it, clipped;
    boxes that lose most of themselves are dropped."""
    c = INPUT_PX / 2
    m = np.array([[k, 0, c - k * c], [0, k, c - k * c]], np.float32)
    out = cv2.warpAffine(np.ascontiguousarray(img), m, (INPUT_PX, INPUT_PX),
                         borderValue=(114, 114, 114))
    if not len(boxes):
        return out, boxes
    b = boxes.copy()
    b[:, 1:] = b[:, 1:] * k + (c - k * c)
    area0 = (b[:, 3] - b[:, 1]) * (b[:, 4] - b[:, 2])
    b[:, 1:] = np.clip(b[:, 1:], 0, INPUT_PX)
    area = (b[:, 3] - b[:, 1]) * (b[:, 4] - b[:, 2])
    return out, b[area > 0.4 * np.maximum(area0, 1e-6)]


def build_model():
    """The network (module docstring)."""
    import torch.nn as nn

    def block(i, o, s):
        return nn.Sequential(nn.Conv2d(i, o, 3, s, 1, bias=False), nn.BatchNorm2d(o),
                             nn.LeakyReLU(0.1, inplace=True))

    w = WIDTHS
    return nn.Sequential(block(3, w[0], 2), block(w[0], w[1], 2), block(w[1], w[2], 2),
                         block(w[2], w[3], 1), block(w[3], w[4], 2), block(w[4], w[5], 1),
                         block(w[5], w[6], 1), nn.Conv2d(w[6], 5 + len(CLASSES), 1))


def targets(boxes_list, grid: int):
    """Per image: objectness, class, offset (2), log-size (2) maps and the positive mask."""
    import torch

    n = len(boxes_list)
    obj = torch.zeros(n, grid, grid)
    cls = torch.zeros(n, len(CLASSES), grid, grid)
    box = torch.zeros(n, 4, grid, grid)
    for i, b in enumerate(boxes_list):
        # larger boxes first, so that a small one sharing a cell wins it
        for c, x1, y1, x2, y2 in sorted(b.tolist(), key=lambda r: -(r[3] - r[1]) * (r[4] - r[2])):
            cx, cy, bw, bh = (x1 + x2) / 2, (y1 + y2) / 2, max(x2 - x1, 1), max(y2 - y1, 1)
            fx, fy = cx / STRIDE, cy / STRIDE
            gx, gy = min(int(fx), grid - 1), min(int(fy), grid - 1)
            nx = gx - 1 if fx - gx < 0.5 else gx + 1  # the neighbour nearer the centre
            ny = gy - 1 if fy - gy < 0.5 else gy + 1
            for cx_, cy_ in ((gx, gy), (nx, gy), (gx, ny)):
                if not (0 <= cx_ < grid and 0 <= cy_ < grid):
                    continue
                obj[i, cy_, cx_] = 1
                cls[i, :, cy_, cx_] = 0
                cls[i, int(c), cy_, cx_] = 1
                box[i, :, cy_, cx_] = torch.tensor([fx - cx_, fy - cy_,
                                                    math.log(bw / SIZE_PRIOR_PX),
                                                    math.log(bh / SIZE_PRIOR_PX)])
    return obj, cls, box


def giou(pxy, pwh, txy, twh):
    """(GIoU, IoU) of boxes given by centre and size (Rezatofighi et al., CVPR 2019)."""
    import torch

    p1, p2, t1, t2 = pxy - pwh / 2, pxy + pwh / 2, txy - twh / 2, txy + twh / 2
    inter = (torch.min(p2, t2) - torch.max(p1, t1)).clamp(min=0).prod(1)
    union = pwh.prod(1) + twh.prod(1) - inter + 1e-9
    iou = inter / union
    hull = (torch.max(p2, t2) - torch.min(p1, t1)).prod(1) + 1e-9
    return iou - (hull - union) / hull, iou


def loss_fn(pred, obj, cls, box):
    """Objectness BCE everywhere (target: the IoU of the cell's box where one is assigned,
    YOLOv5's IoU-aware objectness, so that the score ranks boxes by how well they fit), class
    BCE and box L1 + GIoU where a box is assigned."""
    import torch
    import torch.nn.functional as fn

    pos = obj > 0
    obj_t = obj.clone()
    if pos.any():
        p_cls = pred[:, 5:].permute(0, 2, 3, 1)[pos]
        t_cls = cls.permute(0, 2, 3, 1)[pos]
        l_cls = fn.binary_cross_entropy_with_logits(p_cls, t_cls)
        p_box = pred[:, :4].permute(0, 2, 3, 1)[pos]
        t_box = box.permute(0, 2, 3, 1)[pos]
        p_xy = 2 * torch.sigmoid(p_box[:, :2]) - 0.5
        k = SIZE_PRIOR_PX / STRIDE  # sizes in cells, as the offsets
        g, iou = giou(p_xy, torch.exp(p_box[:, 2:].clamp(max=4.0)) * k, t_box[:, :2],
                      torch.exp(t_box[:, 2:]) * k)
        l_box = (fn.l1_loss(p_xy, t_box[:, :2]) + fn.l1_loss(p_box[:, 2:], t_box[:, 2:])
                 + (1.0 - g).mean())
        obj_t[pos] = iou.detach().clamp(min=0.0)
    else:
        l_cls = l_box = pred.sum() * 0
    l_obj = fn.binary_cross_entropy_with_logits(pred[:, 4], obj_t, pos_weight=torch.tensor(5.0))
    return l_obj + l_cls + 2.0 * l_box


class Exported:
    """The trained network with the YOLOv5-layout decode in the graph (for ONNX)."""

    @staticmethod
    def wrap(net):
        import torch
        import torch.nn as nn

        class Decode(nn.Module):
            def __init__(self, net):
                super().__init__()
                self.net = net
                g = INPUT_PX // STRIDE
                ys, xs = torch.meshgrid(torch.arange(g), torch.arange(g), indexing="ij")
                self.register_buffer("gx", xs.float().reshape(1, 1, g, g))
                self.register_buffer("gy", ys.float().reshape(1, 1, g, g))

            def forward(self, x):
                p = self.net(x)
                cx = (2 * torch.sigmoid(p[:, 0:1]) - 0.5 + self.gx) * STRIDE
                cy = (2 * torch.sigmoid(p[:, 1:2]) - 0.5 + self.gy) * STRIDE
                wh = torch.exp(p[:, 2:4].clamp(max=4.0)) * SIZE_PRIOR_PX
                rest = torch.sigmoid(p[:, 4:])
                out = torch.cat([cx, cy, wh, rest], dim=1)  # (1, 5 + C, g, g)
                return out.flatten(2).transpose(1, 2)  # (1, N, 5 + C)

        return Decode(net)


def train(train_dir: Path, out_dir: Path, epochs: int, seed: int, batch: int = 32,
          lr: float = 3e-3) -> dict:
    """Train, export and write the data card; returns the card."""
    import torch

    from sitl.detection_data import rendered_version

    torch.manual_seed(seed)
    rng = np.random.default_rng(seed)
    data = load_split(train_dir)
    net = build_model()
    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=5e-4)
    steps = epochs * math.ceil(len(data) / batch)
    sched = torch.optim.lr_scheduler.OneCycleLR(opt, max_lr=lr, total_steps=steps)
    grid = INPUT_PX // STRIDE
    curve = []
    t0 = time.time()
    for ep in range(epochs):
        net.train()
        order = rng.permutation(len(data))
        total = 0.0
        for k in range(0, len(order), batch):
            imgs, boxes = [], []
            for i in order[k:k + batch]:
                img, b = data[i]
                if rng.random() < 0.5:  # horizontal flip
                    img = img[:, ::-1]
                    b = b.copy()
                    if len(b):
                        b[:, [1, 3]] = INPUT_PX - b[:, [3, 1]]
                img, b = _zoom(img, b, float(rng.uniform(0.75, 1.25)))
                imgs.append(np.ascontiguousarray(img))
                boxes.append(b)
            x = torch.from_numpy(np.stack(imgs)).permute(0, 3, 1, 2).float() / 255.0
            obj, cls, box = targets(boxes, grid)
            loss = loss_fn(net(x), obj, cls, box)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            total += loss.item() * len(imgs)
        curve.append(total / len(data))
        print(f"epoch {ep + 1}/{epochs}: loss {curve[-1]:.4f} ({time.time() - t0:.0f} s)",
              flush=True)
    net.eval()
    out_dir.mkdir(parents=True, exist_ok=True)
    onnx_path = out_dir / "veg_det.onnx"
    torch.onnx.export(Exported.wrap(net), torch.zeros(1, 3, INPUT_PX, INPUT_PX),
                      str(onnx_path), dynamo=False, opset_version=13,
                      input_names=["images"], output_names=["output"])
    (out_dir / "veg_det.names").write_text("\n".join(CLASSES) + "\n")
    card = {
        "model": "veg_det", "input": f"{INPUT_PX}x{INPUT_PX} RGB, letterboxed, /255",
        "output": "YOLOv5 layout (1, N, 5 + 4): cx, cy, w, h (input px), objectness, classes",
        "classes": list(CLASSES), "architecture": "8 conv (module docstring of "
        "companion/vision/train_detector.py), widths " + ", ".join(map(str, WIDTHS)),
        "parameters": int(sum(p.numel() for p in net.parameters())),
        "training_data": f"{len(data)} images rendered by sitl.detection_data from the maze, "
                         "field and hall worlds, world seeds 0-24 (the held-out benchmark set "
                         "uses 1000+); labels from the renderer's segmentation mask",
        "render_version": rendered_version(train_dir) or "unknown (no stamp)",
        "not_trained_on": "any real image (COCO, ORL or other): expect little transfer to "
                          "real photographs; veg bench vision measures it on coco128",
        "epochs": epochs, "batch": batch, "optimiser": f"AdamW, one-cycle lr {lr}",
        "seed": seed, "loss_per_epoch": [round(v, 4) for v in curve],
        "train_time_s": round(time.time() - t0, 1), "torch": torch.__version__,
        "size_bytes": onnx_path.stat().st_size,
    }
    (out_dir / "veg_det.json").write_text(json.dumps(card, indent=2) + "\n")
    return card


def main() -> None:
    """Render the training set (unless ``--data`` has one of the current look) and train."""
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).parent / "models")
    ap.add_argument("--data", type=Path, default=Path("build/detector_data/train"))
    ap.add_argument("--epochs", type=int, default=60)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    from sitl.detection_data import ensure_dataset

    ensure_dataset(args.data, range(0, 25), seed=1)
    card = train(args.data, args.out, args.epochs, args.seed)
    print(json.dumps({k: card[k] for k in ("parameters", "train_time_s", "size_bytes")}))


if __name__ == "__main__":
    main()
