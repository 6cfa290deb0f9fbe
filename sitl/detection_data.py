"""Object-detection images rendered from the SITL worlds, with automatic box labels.

Each image: a seeded world (maze, field or hall) and a camera pose near one of its objects
(distance, height, heading jitter and the tilt a multirotor flies with), pybullet's
TinyRenderer with a random light (direction, colour, ambient/diffuse share, shadows), then
the camera's defects: exposure and contrast, motion blur along a random direction, sensor
noise. The boxes come from the renderer's segmentation mask: every pixel names the body it
shows, so a box is the extent of an object's *visible* pixels (occluded parts excluded);
objects with fewer than ``min_pixels`` visible are not labelled (and not counted as
misses). Written in the YOLO layout (``images/*.png``, ``labels/*.txt`` with
``class cx cy w h`` normalised, ``names.txt``) that companion.vision.evaluate reads.

Which world seeds go where is the caller's choice: the training script renders from one
range and the held-out benchmark set from another, so no scene is in both.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pybullet as pb

from companion.mission.schema import CLASSES
from sitl import frames
from sitl.worlds import make_world
from sitl.worlds.build import CLOTH_VERSION, build_world

WORLDS = ("maze", "field", "hall")
#: what the images look like, written beside a finished set: a set rendered before the
#: worlds' looks changed (v2: people in textured clothes) is rendered again, not reused
RENDER_VERSION = f"v2-cloth{CLOTH_VERSION}"
STAMP_FILE = "render_version.txt"
#: camera distance ranges to an object (m): a car is seen from further away than a phone
DISTANCE_M = {"person": (1.5, 9.0), "car": (3.0, 14.0), "backpack": (1.0, 5.0),
              "cell phone": (0.6, 2.5)}


@dataclass(frozen=True)
class RenderConfig:
    """Image size and the ranges the scene and camera are drawn from."""

    width: int = 320
    height: int = 240
    vfov_deg: float = 48.8  # Pi Camera v2
    height_m: tuple[float, float] = (0.6, 3.0)
    roll_pitch_deg: float = 12.0
    heading_jitter_deg: float = 20.0
    blur_px: tuple[int, int] = (1, 9)
    noise_sigma: tuple[float, float] = (0.0, 8.0)
    min_pixels: int = 25
    images_per_world: int = 40


def _look(client, eye_ned, target_ned, roll_rad, cfg: RenderConfig, light):
    fwd = np.asarray(target_ned, float) - np.asarray(eye_ned, float)
    fwd /= np.linalg.norm(fwd)
    down = np.array([0.0, 0.0, 1.0])
    right = np.cross(down, fwd)
    right /= max(np.linalg.norm(right), 1e-9)
    img_down = np.cross(fwd, right)  # the image's "down" in NED (z forward x x right)
    # roll about the optical axis: (right, down) turned together
    img_down, right = (math.cos(roll_rad) * img_down + math.sin(roll_rad) * right,
                       math.cos(roll_rad) * right - math.sin(roll_rad) * img_down)
    view = pb.computeViewMatrix(frames.ned_to_enu(np.asarray(eye_ned)).tolist(),
                                frames.ned_to_enu(np.asarray(target_ned)).tolist(),
                                frames.ned_to_enu(-img_down).tolist(), physicsClientId=client)
    proj = pb.computeProjectionMatrixFOV(cfg.vfov_deg, cfg.width / cfg.height, 0.05, 60.0,
                                         physicsClientId=client)
    _, _, rgba, _, seg = pb.getCameraImage(cfg.width, cfg.height, view, proj,
                                           renderer=pb.ER_TINY_RENDERER,
                                           physicsClientId=client, **light)
    img = np.reshape(np.asarray(rgba, dtype=np.uint8), (cfg.height, cfg.width, 4))[:, :, :3]
    r_ned_cam = np.column_stack([right, img_down, fwd])  # optical x right, y down, z fwd
    return (np.ascontiguousarray(img[:, :, ::-1]), np.reshape(np.asarray(seg), img.shape[:2]),
            r_ned_cam)


def _camera_defects(img: np.ndarray, rng: np.random.Generator, cfg: RenderConfig
                    ) -> np.ndarray:
    out = img.astype(np.float32) * rng.uniform(0.6, 1.3) + rng.uniform(-25, 25)
    mean = out.mean()
    out = (out - mean) * rng.uniform(0.75, 1.25) + mean  # contrast
    n = int(rng.integers(cfg.blur_px[0], cfg.blur_px[1] + 1))
    if n > 1:  # linear motion blur
        k = np.zeros((n, n), np.float32)
        k[n // 2, :] = 1.0 / n
        rot = cv2.getRotationMatrix2D(((n - 1) / 2, (n - 1) / 2), rng.uniform(0, 180), 1.0)
        k = cv2.warpAffine(k, rot, (n, n))
        k /= max(k.sum(), 1e-6)
        out = cv2.filter2D(out, -1, k)
    out += rng.normal(0.0, rng.uniform(*cfg.noise_sigma), out.shape)
    return np.clip(out, 0, 255).astype(np.uint8)


def _boxes(seg: np.ndarray, bodies: dict[int, int], world, min_pixels: int) -> list:
    uid = seg & ((1 << 24) - 1)  # low 24 bits: the body; the link is in the high ones
    out = []
    for k, obj in enumerate(world.objects):
        ids = [b for b, i in bodies.items() if i == k]
        mask = np.isin(uid, ids) & (seg >= 0)
        if int(mask.sum()) < min_pixels:
            continue
        ys, xs = np.nonzero(mask)
        out.append((obj.cls, (int(xs.min()), int(ys.min()), int(xs.max()) + 1,
                              int(ys.max()) + 1)))
    return out


def render_world(world_name: str, seed: int, n_images: int, rng: np.random.Generator,
                 cfg: RenderConfig = RenderConfig(), poses: list | None = None
                 ) -> list[tuple[np.ndarray, list]]:
    """``n_images`` (BGR image, [(class, (x1, y1, x2, y2))]) of one seeded world; ``poses``,
    when given, receives (camera optical -> NED rotation, camera NED position, world) each."""
    world = make_world(world_name, seed)
    client = pb.connect(pb.DIRECT)
    try:
        bodies: dict[int, int] = {}
        build_world(world, client, bodies)
        out = []
        for _ in range(n_images):
            obj = world.objects[int(rng.integers(len(world.objects)))] if world.objects \
                else None
            cls = obj.cls if obj else "person"
            target = np.array(obj.center if obj else (world.size_m[0] / 2,
                                                      world.size_m[1] / 2, -0.8))
            d = rng.uniform(*DISTANCE_M[cls])
            bearing = rng.uniform(0, 2 * math.pi)
            h = rng.uniform(*cfg.height_m)
            eye = target + np.array([d * math.cos(bearing), d * math.sin(bearing), 0.0])
            eye[2] = -h
            jitter = math.radians(cfg.heading_jitter_deg)
            look = target + rng.uniform(-1, 1, 3) * np.array([d * jitter, d * jitter, 0.3])
            light = {"lightDirection": [float(v) for v in rng.uniform([-1, -1, 0.3], [1, 1, 1])],
                     "lightColor": [float(v) for v in rng.uniform(0.7, 1.0, 3)],
                     "lightAmbientCoeff": float(rng.uniform(0.3, 0.7)),
                     "lightDiffuseCoeff": float(rng.uniform(0.3, 0.7)),
                     "lightSpecularCoeff": float(rng.uniform(0.0, 0.3)),
                     "shadow": int(rng.random() < 0.5)}
            roll = math.radians(rng.uniform(-cfg.roll_pitch_deg, cfg.roll_pitch_deg))
            img, seg, r_ned_cam = _look(client, eye, look, roll, cfg, light)
            if poses is not None:
                poses.append((r_ned_cam, eye.copy(), world))
            out.append((_camera_defects(img, rng, cfg),
                        _boxes(seg, bodies, world, cfg.min_pixels)))
        return out
    finally:
        pb.disconnect(client)


def write_dataset(out: Path, world_seeds: range, seed: int,
                  cfg: RenderConfig = RenderConfig()) -> int:
    """Render ``cfg.images_per_world`` images from each world kind at each seed into
    ``out`` (YOLO layout); returns the number of images."""
    out = Path(out)
    (out / "images").mkdir(parents=True, exist_ok=True)
    (out / "labels").mkdir(parents=True, exist_ok=True)
    (out / "names.txt").write_text("\n".join(CLASSES) + "\n")
    rng = np.random.default_rng(seed)
    n = 0
    for ws in world_seeds:
        for name in WORLDS:
            for img, boxes in render_world(name, ws, cfg.images_per_world, rng, cfg):
                stem = f"{name}_{ws:04d}_{n:06d}"
                cv2.imwrite(str(out / "images" / f"{stem}.png"), img)
                h, w = img.shape[:2]
                lines = [f"{CLASSES.index(c)} {(x1 + x2) / 2 / w:.6f} {(y1 + y2) / 2 / h:.6f} "
                         f"{(x2 - x1) / w:.6f} {(y2 - y1) / h:.6f}"
                         for c, (x1, y1, x2, y2) in boxes]
                (out / "labels" / f"{stem}.txt").write_text("\n".join(lines) + ("\n" if lines
                                                                               else ""))
                n += 1
    (out / STAMP_FILE).write_text(RENDER_VERSION + "\n")
    return n


def rendered_version(out: Path) -> str | None:
    """The RENDER_VERSION a finished set in ``out`` was rendered with (None: no stamp)."""
    stamp = Path(out) / STAMP_FILE
    return stamp.read_text().strip() if stamp.is_file() else None


def ensure_dataset(out: Path, world_seeds: range, seed: int,
                   cfg: RenderConfig = RenderConfig()) -> Path:
    """``out`` holding a finished set of the current RENDER_VERSION: rendered (write_dataset)
    unless one is there; a set from another version, or one whose rendering was cut short
    (no stamp), is removed first."""
    import shutil

    out = Path(out)
    if rendered_version(out) == RENDER_VERSION:
        return out
    if out.exists():
        shutil.rmtree(out)
    print(f"rendering {out} (world seeds {world_seeds.start}-{world_seeds.stop - 1}, "
          f"images {RENDER_VERSION})", flush=True)
    write_dataset(out, world_seeds, seed, cfg)
    return out
