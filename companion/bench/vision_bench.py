"""``veg bench vision``: object detection and face recognition (paper Tables 9 and 14).

Detectors, in the same run and on the same images: Veg's own (companion/vision/models,
trained on SITL renders by companion/vision/train_detector.py), Yolo-Fastest 1.1 and 1.1-xl
(Darknet, COCO-trained; from the shared evaluation data) and OpenCV's HOG people detector.
Data sets: the held-out rendered set (sitl.detection_data, world seeds 1000-1004, never in
training; rendered on first use into build/detector_data/heldout, and again when the worlds'
looks change) and the real coco128 images with labels (``--coco DIR``, default the shared
data). Per detector and set: AP@0.5 per class (VOC all-point), mAP over the classes
present, precision and recall at the operating threshold 0.25, and per frame on one core at
320 x 320: latency (median, mean), FPS and CPU time. Faces (``--faces DIR``, the ORL
layout): companion.vision.facedb.evaluate on the still images, then the in-flight path on
SITL renders of those faces on a person at 1.5, 2.5 and 4 m (companion.vision.sitl_faces).
A data set or model that is absent is said so and skipped; nothing is downloaded.
Targets (issue 9): >= 15 FPS, mAP >= 0.9 on the held-out set and above Yolo-Fastest
1.1-xl there; faces >= 96 % accuracy with <= 2 % false positives, <= 10 ms per face.
"""

from __future__ import annotations

import math
import resource
import time
from pathlib import Path

import numpy as np

from companion.bench.results import RESULTS_DIR, print_provenance, print_table, write_result
from companion.vision.data import shared_data
from companion.vision.detector import CLASSES, DEFAULT_MODEL, Detector, DetectorConfig

HELDOUT_DIR = Path("build/detector_data/heldout")
HELDOUT_SEEDS = range(1000, 1005)
PAPER = {"detection_precision": "91.7 %", "detection_fps": "~2 FPS (Pi 4)",
         "face_accuracy": "94.6 %", "face_latency": "~120 ms per face"}


def _detectors(quick: bool) -> dict:
    """name -> (detect callable, classes it can find) for the detectors present."""
    from companion.vision.evaluate import hog_people

    cfg = DetectorConfig(conf_threshold=0.01)  # the whole PR curve for AP
    out, missing = {}, []
    ours = DEFAULT_MODEL
    if ours.is_file():
        out["veg (ours)"] = (Detector.load(ours, cfg=cfg).detect, CLASSES)
    else:
        missing.append(f"veg: {ours} absent (python -m companion.vision.train_detector)")
    yf = shared_data() / "models" / "yolo-fastest-1.1"
    for name in ("yolo-fastest-1.1", "yolo-fastest-1.1-xl"):
        p = yf / f"{name}.cfg"
        if p.is_file():
            out[name] = (Detector.load(p, cfg=cfg).detect, CLASSES)
        else:
            missing.append(f"{name}: {p} absent")
    if not quick:
        out["HOG people (OpenCV)"] = (hog_people(), ("person",))
    return out, missing


def _heldout(quick: bool) -> Path:
    """The held-out rendered set (quick: its first world seed only), rendered once."""
    out = HELDOUT_DIR.with_name(HELDOUT_DIR.name + "_quick") if quick else HELDOUT_DIR
    seeds = HELDOUT_SEEDS[:1] if quick else HELDOUT_SEEDS
    from sitl.detection_data import ensure_dataset

    return ensure_dataset(out, seeds, seed=2)


def _time_frames(detect, samples) -> dict:
    import cv2

    imgs = [cv2.imread(str(s.image)) for s in samples]
    detect(imgs[0])  # warm-up (allocations, first-call setup)
    wall, cpu = [], []
    for img in imgs:
        t, c = time.perf_counter(), time.process_time()
        detect(img)
        wall.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)
    w = np.array(wall)
    return {"latency_ms_median": float(np.median(w) * 1e3),
            "latency_ms_mean": float(w.mean() * 1e3), "fps": float(1.0 / w.mean()),
            "cpu_ms_mean": float(np.mean(cpu) * 1e3)}


def run(quick: bool = False, seed: int = 0, coco: str | None = None,
        faces: str | None = None) -> dict[str, float]:
    """Evaluate every detector present on every set present; faces; print and write."""
    from companion.vision.evaluate import evaluate, load_yolo, run_detector

    coco_dir = Path(coco) if coco else shared_data() / "coco128"
    faces_dir = Path(faces) if faces else shared_data() / "faces" / "orl_faces"
    sets, notes = {}, []
    sets["held-out rendered"] = load_yolo(_heldout(quick))
    if (coco_dir / "images").is_dir():
        sets["coco128 (real)"] = load_yolo(coco_dir)
    else:
        notes.append(f"coco128: {coco_dir} absent, skipped (--coco DIR)")
    if quick:
        sets = {k: v[:40] for k, v in sets.items()}
    dets, missing = _detectors(quick)
    notes += missing
    m: dict[str, float] = {}
    rows = []
    for set_name, samples in sets.items():
        for det_name, (detect, classes) in dets.items():
            found, _ = run_detector(samples, detect)
            r = evaluate(samples, found, classes=classes)
            timing = _time_frames(detect, samples[:30])
            key = f"{set_name.split()[0]}_{det_name.split()[0]}".replace("-", "_")
            m[f"{key}_map50"] = r["map50"]
            for cls, v in r["per_class"].items():
                m[f"{key}_{cls.replace(' ', '_')}_ap50"] = v["ap50"]
                m[f"{key}_{cls.replace(' ', '_')}_gt"] = v["gt"]
            p = r["per_class"].get("person", {})
            m[f"{key}_person_precision"] = p.get("precision", math.nan)
            m[f"{key}_person_recall"] = p.get("recall", math.nan)
            for k, v in timing.items():
                m[f"{key}_{k}"] = v
            aps = " / ".join(f"{r['per_class'][c]['ap50']:.2f}" if c in r["per_class"]
                             and r["per_class"][c]["gt"] else "-" for c in CLASSES)
            rows.append([set_name, det_name, f"{r['map50']:.3f}", aps,
                         f"{p.get('precision', math.nan):.2f} / {p.get('recall', math.nan):.2f}",
                         f"{timing['latency_ms_median']:.1f}", f"{timing['fps']:.1f}",
                         f"{timing['cpu_ms_mean']:.1f}"])
    m["peak_rss_mb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    (RESULTS_DIR / "bench").mkdir(parents=True, exist_ok=True)
    plot = _plot(RESULTS_DIR / "bench" / "vision.png", rows)
    print_table("veg bench vision: detection (AP@0.5, VOC; one core, 320 x 320)",
                ["set", "detector", "mAP@0.5", "AP person / car / backpack / phone",
                 "person P / R @0.25", "ms median", "FPS", "CPU ms"], rows)
    face_row = ["not run", "-", "-"]
    if faces_dir.is_dir():
        face_row = _faces_still(faces_dir, quick, seed, m)
        _faces_in_flight(faces_dir, m)
    else:
        notes.append(f"faces: {faces_dir} absent, skipped (--faces DIR)")
    ours = "held_out_veg"
    m["target_fps_ge_15"] = int(m.get(f"{ours}_fps", 0) >= 15)
    m["target_heldout_map_ge_0_9"] = int(m.get(f"{ours}_map50", 0) >= 0.9)
    m["target_heldout_above_yolo_fastest_xl"] = int(
        m.get(f"{ours}_map50", 0) > m.get("held_out_yolo_fastest_1.1_xl_map50", math.inf))
    m["target_faces"] = int(m.get("faces_accuracy_mean", 0) >= 0.96
                            and m.get("faces_false_positive_rate_mean", 1) <= 0.02
                            and m.get("faces_ms_per_face", 1e9) <= 10)
    best_real = max((m[k] for k in m if k.startswith("coco128_veg") and
                     k.endswith("person_precision")), default=math.nan)
    print_table("veg bench vision: beside the paper's Tables 9 and 14",
                ["metric", "Veg (this run)", "paper"],
                [["detection precision (person, coco128, @0.25)", f"{best_real:.3f}",
                  PAPER["detection_precision"]],
                 ["detection FPS (ours, one core here)", f"{m.get(f'{ours}_fps', math.nan):.1f}",
                  PAPER["detection_fps"]],
                 ["face accuracy / false positives", f"{face_row[0]} / {face_row[1]}",
                  PAPER["face_accuracy"]],
                 ["face latency", f"{face_row[2]} ms", PAPER["face_latency"]]])
    for n in notes:
        print("note:", n)
    print(f"figure: {plot}")
    path = write_result("vision", m, seed)
    print_provenance(seed, path)
    return m


def _faces_still(faces_dir: Path, quick: bool, seed: int, m: dict[str, float]) -> list[str]:
    """The ORL protocol (companion.vision.facedb.evaluate) with the default features
    (metrics ``faces_*``) and, beside it, PCA on the pixels, the classic eigenfaces
    (``faces_pixels_*``); a table of both; returns the default's row for the paper table."""
    from companion.vision.facedb import evaluate as faces_eval
    from companion.vision.faces import DEFAULT_FEATURES, FEATURE_KINDS

    rows = []
    for kind in sorted(FEATURE_KINDS, key=lambda k: k != DEFAULT_FEATURES):
        f = faces_eval(faces_dir, splits=3 if quick else 10, seed=seed, features=kind)
        prefix = "faces_" if kind == DEFAULT_FEATURES else f"faces_{kind}_"
        m.update({prefix + k: v for k, v in f.items() if isinstance(v, (int, float))})
        rows.append([kind + (" (default)" if kind == DEFAULT_FEATURES else ""),
                     f"{f['accuracy_mean']:.3f}", f"{f['closed_set_accuracy_mean']:.3f}",
                     f"{f['false_positive_rate_mean']:.3f}", f"{f['ms_per_face']:.1f}"])
    print_table(f"veg bench vision: faces on {faces_dir.name} ({f['people']} people, "
                f"{f['splits']} splits, {f['enroll_per_person']} enrolled per person, "
                f"{f['unknown_people']} strangers; PCA -> Fisher -> Mahalanobis on)",
                ["features", "accuracy (rejection = wrong)", "closed set", "false positives",
                 "ms per face"], rows)
    return [f"{rows[0][1]} (closed set {rows[0][2]})", rows[0][3], rows[0][4]]


def _faces_in_flight(faces_dir: Path, m: dict[str, float]) -> None:
    """The in-flight face path on SITL renders (companion.vision.sitl_faces): a table per
    distance, metrics ``faces_sitl_*``."""
    from companion.vision.sitl_faces import DISTANCES_M, evaluate_in_flight

    f = evaluate_in_flight(faces_dir)
    m.update({f"faces_sitl_{k}": v for k, v in f.items()})
    rows = []
    for d in DISTANCES_M:
        key = f"d{round(d * 100)}cm_"
        rows.append([f"{d:.1f} m"] + [f"{100 * f[key + k]:.0f} %" for k in (
            "person_found", "face_found", "named_correct", "named_wrong", "strangers_named")])
    print_table(
        f"veg bench vision: faces in flight (SITL camera {f['image_width_px']} x "
        f"{f['image_height_px']}, ORL faces on a rendered person; {f['watched_people']} "
        f"watched people, {f['background_people']} background, {f['stranger_people']} "
        f"strangers; {f['frames_per_distance']} frames a distance, "
        f"{f['ms_per_frame']:.0f} ms a frame)",
        ["distance", "person detected", "face found", "named right", "named wrong",
         "strangers named"], rows)


def _plot(path: Path, rows: list[list[str]]) -> Path:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(9, 4))
    labels = [f"{r[1]}\n{r[0]}" for r in rows]
    ax.bar(range(len(rows)), [float(r[2]) if r[2] != "nan" else 0.0 for r in rows])
    ax.set_xticks(range(len(rows)), labels, fontsize=7, rotation=30, ha="right")
    ax.set_ylabel("mAP@0.5")
    ax.set_ylim(0, 1)
    ax.set_title("veg bench vision: mAP@0.5 per detector and data set")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path
