"""Faces in flight: the onboard face path on frames the simulator's camera renders.

The SITL worlds' people have no faces (an untextured head), so ``veg bench vision`` builds a
scene of its own: one person on open ground, a real face image on a plate in front of the
head (sitl.worlds.build, ``faces``), the vehicle hovering at ``ALTITUDE_M`` facing the
person from each of ``DISTANCES_M``. Each frame goes through the vision pipeline as in
flight (companion.vision.pipeline: Veg's detector -> the person's crop -> Haar -> aligned
crop -> eigenfaces + Mahalanobis), and the face match it reports is scored.

Faces are the ORL people in the shared data (``--faces DIR``; never copied into the
repository: each test image is written as a texture to the temporary texture folder). The
split is the one of ``veg faces eval`` (companion.vision.facedb.evaluate) with one fixed
draw: the first ``watched`` people enrolled with their first ``enroll`` images, the next
``background`` people enrolled as background people (all their images), the people after
that strangers never enrolled. Tested: the watched people's other images and ``strangers``
people's first two images, at every distance.
"""

from __future__ import annotations

import math
import time
from pathlib import Path

import numpy as np

from companion.errors import VegError

DISTANCES_M = (1.5, 2.5, 4.0)  # camera to the person's face [m]
ALTITUDE_M = 1.45  # the camera level with the face (heads at 1.55 m, camera 2 cm below body)
STRANGER_IMAGES = 2  # test images per stranger


def _people(faces_dir: Path) -> list[Path]:
    """The person folders of an ORL-style set (s1, s2, ... in numeric order)."""
    dirs = [d for d in faces_dir.iterdir() if d.is_dir()]

    def key(d: Path):
        digits = "".join(ch for ch in d.name if ch.isdigit())
        return (int(digits) if digits else math.inf, d.name)

    return sorted(dirs, key=key)


def _scene(width: int, height: int):
    """A pybullet client with one person facing south at (5, 5) and a face plate on it;
    returns (client, face body id, camera model)."""
    import pybullet as pb

    from sitl.camera import CameraModel
    from sitl.worlds import World, WorldObject
    from sitl.worlds.build import build_world

    world = World("faces", 0, (10.0, 10.0),
                  objects=[WorldObject("person", (5.0, 5.0, -0.7), math.pi)])
    client = pb.connect(pb.DIRECT)
    blank = _texture(np.full((112, 92), 128, np.uint8), "blank")
    bodies: dict[int, int] = {}
    build_world(world, client, bodies, faces={0: str(blank)})
    face_body = max(b for b, k in bodies.items() if k == 0)  # the plate is made last
    return client, face_body, CameraModel(width, height)


def _texture(gray: np.ndarray, name: str) -> Path:
    import cv2

    from sitl.worlds import texture_dir

    path = texture_dir() / f"face_{name}.png"
    cv2.imwrite(str(path), gray)
    return path


def evaluate_in_flight(faces_dir: Path, watched: int = 10, background: int = 10,
                       strangers: int = 10, enroll: int = 5, width: int = 640,
                       height: int = 480, features: str | None = None) -> dict[str, float]:
    """Enrol, render, run the pipeline; returns flat metrics per distance (see the module
    notes): ``d{cm}_person_found`` (the detector found the person), ``d{cm}_face_found``
    (a face was found in the person's crop and matched against the enrolled people),
    ``d{cm}_named_correct`` (of the watched people's test frames), ``d{cm}_named_wrong``
    (named as another), ``d{cm}_strangers_named`` (of the strangers' frames), each a
    fraction; ``ms_per_frame``. ``features``: the face model's (default: faces.DEFAULT_FEATURES)."""
    import pybullet as pb

    from companion.vision.detector import DEFAULT_MODEL, Detector
    from companion.vision.faces import (
        DEFAULT_FEATURES,
        FaceAligner,
        FaceModel,
        image_files,
        read_gray,
    )
    from companion.vision.pipeline import CameraPose, VisionPipeline
    from sitl.camera import camera_pose_ned, render
    from sitl.rigid_body import quat_from_euler

    if not Path(faces_dir).is_dir():
        raise VegError(f"faces in flight: {faces_dir} is absent (--faces DIR: a folder of "
                       "person folders, the ORL layout)")
    people = _people(Path(faces_dir))
    if len(people) < watched + background + strangers:
        raise VegError(f"faces in flight: {faces_dir} has {len(people)} people, "
                       f"{watched + background + strangers} needed")
    aligner = FaceAligner()
    crops, labels, names = [], [], []
    tests: list[tuple[str | None, Path]] = []
    for i, folder in enumerate(people[:watched + background]):
        files = image_files(folder)
        use = files[:enroll] if i < watched else files
        found = [c for f in use for _, c in aligner.faces(read_gray(f))[:1]]
        if not found:
            raise VegError(f"faces in flight: no face found in {folder}")
        crops += found
        labels += [i] * len(found)
        names.append(folder.name)
        if i < watched:
            tests += [(folder.name, f) for f in files[enroll:]]
    for folder in people[watched + background:watched + background + strangers]:
        tests += [(None, f) for f in image_files(folder)[:STRANGER_IMAGES]]
    model = FaceModel.fit(np.array(crops), np.array(labels), names,
                          background=frozenset(names[watched:]),
                          features=features or DEFAULT_FEATURES)
    client, face_body, cam = _scene(width, height)
    pipe = VisionPipeline(Detector.load(DEFAULT_MODEL), cam.K, faces=model)
    m: dict[str, float] = {"watched_people": watched, "background_people": background,
                           "stranger_people": strangers, "image_width_px": width,
                           "image_height_px": height}
    times = []
    n_watched = sum(1 for t, _ in tests if t is not None)
    n_strangers = len(tests) - n_watched
    try:
        # each test image loaded once for all distances; a file name per image, since
        # pybullet keeps one texture per file name loaded
        textures = [pb.loadTexture(str(_texture(read_gray(path),
                                                f"{path.parent.name}_{path.stem}")),
                                   physicsClientId=client) for _, path in tests]
        q = quat_from_euler(0.0, 0.0, 0.0)  # level, facing north, toward the person
        for d in DISTANCES_M:
            counts = dict.fromkeys(("person", "face", "correct", "wrong", "strangers_named"), 0)
            for k, ((truth, _), tex) in enumerate(zip(tests, textures, strict=True)):
                pb.changeVisualShape(face_body, -1, textureUniqueId=tex, physicsClientId=client)
                veh = np.array([5.0 - d - 0.1, 5.0, -ALTITUDE_M])  # the lens 0.1 m ahead
                frame = np.ascontiguousarray(render(client, cam, veh, q)[:, :, ::-1])  # BGR
                cam_ned, r_ned_cam = camera_pose_ned(veh, q)
                pipe.tracker = type(pipe.tracker)()  # each frame a new scene: no track carried
                t0 = time.perf_counter()
                msgs = pipe.process(frame, k, k * 100_000,
                                    CameraPose(r_ned_cam, cam_ned, veh, 0.0))
                times.append(time.perf_counter() - t0)
                kinds = [x.get_type() for x in msgs]
                counts["person"] += int("VEG_DETECTION" in kinds)
                match = next((x for x in msgs if x.get_type() == "VEG_FACE_MATCH"), None)
                if match is None:
                    continue
                counts["face"] += 1
                name = match.name.decode() if isinstance(match.name, bytes) else match.name
                name = name.rstrip("\x00") or None
                if truth is None:
                    counts["strangers_named"] += int(name is not None)
                elif name == truth:
                    counts["correct"] += 1
                elif name is not None:
                    counts["wrong"] += 1
            key = f"d{round(d * 100)}cm_"
            m[key + "person_found"] = counts["person"] / len(tests)
            m[key + "face_found"] = counts["face"] / len(tests)
            m[key + "named_correct"] = counts["correct"] / max(n_watched, 1)
            m[key + "named_wrong"] = counts["wrong"] / max(n_watched, 1)
            m[key + "strangers_named"] = counts["strangers_named"] / max(n_strangers, 1)
    finally:
        pb.disconnect(client)
    m["frames_per_distance"] = len(tests)
    m["ms_per_frame"] = 1e3 * float(np.mean(times))
    return m
