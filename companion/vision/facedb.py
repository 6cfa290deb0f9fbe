"""The enrolled-faces store (``veg faces enroll|list|remove``) and the evaluation protocol
(``veg faces eval``).

The store is one ``.npz`` file: the aligned crops (uint8, N x 128 x 128), their person
index, the names, the background people (enrolled to calibrate the unknown-face threshold,
never named; version 2) and a format version. The model (companion.vision.faces.FaceModel) is
fitted from it when it is needed, so enrolling or removing a person never leaves a model
that disagrees with the crops. Writes go to a temporary file renamed over the old one: a
kill at any moment leaves the old store or the new one, never half of one.
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np

from companion.errors import VegError
from companion.vision.faces import (
    CROP_PX,
    DEFAULT_FEATURES,
    FaceAligner,
    FaceModel,
    image_files,
    read_gray,
)

FORMAT_VERSION = 2
READS_VERSIONS = (1, 2)  # version 1: no background people
DEFAULT_DB = Path(os.environ.get("VEG_FACES_DB", Path.home() / ".veg" / "faces.npz"))


class FaceDB:
    """Enrolled people and their crops (see the module docstring)."""

    def __init__(self, path: Path = DEFAULT_DB) -> None:
        self.path = Path(path)
        self.names: list[str] = []
        self.crops = np.zeros((0, CROP_PX, CROP_PX), dtype=np.uint8)
        self.labels = np.zeros(0, dtype=np.int32)
        self.background: set[str] = set()
        self._model: FaceModel | None = None
        if self.path.exists():
            self._load()

    def _load(self) -> None:
        try:
            with np.load(self.path, allow_pickle=False) as z:
                version = int(z["format_version"])
                if version not in READS_VERSIONS:
                    raise VegError(f"face database {self.path}: format version {version}, this "
                                   f"Veg reads versions {', '.join(map(str, READS_VERSIONS))}; "
                                   "enroll the people again into a new file (--db)")
                self.names = json.loads(str(z["names"]))
                if version >= 2:
                    self.background = set(json.loads(str(z["background"])))
                self.crops = z["crops"]
                self.labels = z["labels"]
        except VegError:
            raise
        except Exception as err:  # a truncated or foreign file
            raise VegError(f"face database {self.path} cannot be read ({type(err).__name__}); "
                           "it is not a Veg face database, or it is damaged") from None
        if self.crops.shape[1:] != (CROP_PX, CROP_PX) or len(self.crops) != len(self.labels):
            raise VegError(f"face database {self.path}: crops {self.crops.shape} and labels "
                           f"{self.labels.shape} do not match")

    def save(self) -> None:
        """Write the store atomically (temporary file + rename)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=self.path.parent, suffix=".npz.tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                np.savez_compressed(f, format_version=FORMAT_VERSION,
                                    names=json.dumps(self.names), crops=self.crops,
                                    labels=self.labels,
                                    background=json.dumps(sorted(self.background)))
                f.flush()
                os.fsync(f.fileno())
            os.replace(tmp, self.path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise

    def counts(self) -> dict[str, int]:
        """Faces enrolled per person."""
        return {n: int(np.sum(self.labels == i)) for i, n in enumerate(self.names)}

    def add(self, name: str, crops: np.ndarray, background: bool | None = None) -> None:
        """Add crops of ``name`` (a new person or more faces of one enrolled); ``background``
        True or False sets whether the person is a background one (None: unchanged, and
        False for a new person)."""
        if not name or not name.strip():
            raise VegError("faces: the person's name is empty")
        if len(crops) == 0:
            raise VegError(f"faces: no face of {name} to enroll")
        if name not in self.names:
            self.names.append(name)
        idx = self.names.index(name)
        self.crops = np.concatenate([self.crops, np.asarray(crops, dtype=np.uint8)])
        self.labels = np.concatenate([self.labels, np.full(len(crops), idx, dtype=np.int32)])
        if background is not None:
            (self.background.add if background else self.background.discard)(name)
        self._model = None

    def remove(self, name: str) -> int:
        """Remove a person; returns the faces removed."""
        if name not in self.names:
            raise VegError(f"faces: {name!r} is not enrolled (enrolled: "
                           f"{', '.join(self.names) or 'nobody'})")
        idx = self.names.index(name)
        keep = self.labels != idx
        removed = int(np.sum(~keep))
        self.crops, self.labels = self.crops[keep], self.labels[keep]
        self.labels = np.where(self.labels > idx, self.labels - 1, self.labels).astype(np.int32)
        del self.names[idx]
        self.background.discard(name)
        self._model = None
        return removed

    def model(self) -> FaceModel:
        """The classifier fitted on everything enrolled (cached until the store changes)."""
        if self._model is None:
            self._model = FaceModel.fit(self.crops, self.labels, self.names,
                                        background=frozenset(self.background))
        return self._model


def crops_from_folder(folder: Path, aligner: FaceAligner) -> tuple[np.ndarray, list[Path]]:
    """The largest face of each image in ``folder``; also the images without a face."""
    crops, missed = [], []
    files = image_files(folder)
    if not files:
        raise VegError(f"faces: no images ({', '.join(('.pgm', '.png', '.jpg'))} ...) "
                       f"in {folder}")
    for f in files:
        found = aligner.faces(read_gray(f))
        if found:
            crops.append(found[0][1])
        else:
            missed.append(f)
    return np.array(crops, dtype=np.uint8).reshape(-1, CROP_PX, CROP_PX), missed


def evaluate(root: Path, enroll_per_person: int = 5, unknown_people: int = 10,
             splits: int = 10, seed: int = 0, features: str = DEFAULT_FEATURES) -> dict:
    """The ORL-style protocol on ``root`` (one folder of images per person).

    Per split (seeded): ``unknown_people`` people are left out of enrolment; every other
    person enrols ``enroll_per_person`` random images and tests on the rest. Accuracy: test
    faces of enrolled people given their own name (a rejection counts as wrong); closed-set
    accuracy: the nearest person is right (no rejection); false-positive rate: faces of the
    people left out given any enrolled name. Detection failures count as wrong answers.
    ``features``: what the model's PCA is fitted on (companion.vision.faces.FEATURE_KINDS).
    """
    root = Path(root)
    people = sorted(p for p in root.iterdir() if p.is_dir()) if root.is_dir() else []
    if len(people) < unknown_people + 2:
        raise VegError(f"faces eval: {root} needs one folder per person and at least "
                       f"{unknown_people + 2} of them (found {len(people)})")
    aligner = FaceAligner()
    t0 = time.perf_counter()
    faces: dict[str, list[np.ndarray | None]] = {}
    n_images = 0
    for p in people:
        faces[p.name] = []
        for f in image_files(p):
            found = aligner.faces(read_gray(f))
            faces[p.name].append(found[0][1] if found else None)
            n_images += 1
    align_ms = (time.perf_counter() - t0) / max(n_images, 1) * 1e3
    rng = np.random.default_rng(seed)
    acc, closed, fp, id_ms = [], [], [], []
    for _ in range(splits):
        order = rng.permutation(len(people))
        known = [people[i].name for i in order[unknown_people:]]
        unknown = [people[i].name for i in order[:unknown_people]]
        x, y, tests = [], [], []
        for ci, name in enumerate(known):
            imgs = faces[name]
            pick = rng.permutation(len(imgs))
            for j in pick[:enroll_per_person]:
                if imgs[j] is not None:
                    x.append(imgs[j])
                    y.append(ci)
            tests += [(name, imgs[j]) for j in pick[enroll_per_person:]]
        model = FaceModel.fit(np.array(x), np.array(y), known, features=features)
        ok = [c for _, c in tests if c is not None]
        t1 = time.perf_counter()
        answers = iter(model.identify(np.array(ok)) if ok else [])
        id_ms.append((time.perf_counter() - t1) / max(len(ok), 1) * 1e3)
        nearest = iter(model.nearest(np.array(ok)) if ok else [])
        right = near = 0
        for name, c in tests:
            if c is None:
                continue
            who, *_ = next(answers)
            right += who == name
            near += known[int(next(nearest))] == name
        acc.append(right / len(tests))
        closed.append(near / len(tests))
        imp = [c for n in unknown for c in faces[n] if c is not None]
        fp.append(sum(who is not None for who, *_ in model.identify(np.array(imp))) / len(imp)
                  if imp else float("nan"))
    return {"people": len(people), "images": n_images,
            "faces_detected": sum(c is not None for v in faces.values() for c in v),
            "splits": splits, "enroll_per_person": enroll_per_person,
            "unknown_people": unknown_people, "seed": seed, "features": features,
            "accuracy_mean": float(np.mean(acc)), "accuracy_std": float(np.std(acc)),
            "closed_set_accuracy_mean": float(np.mean(closed)),
            "false_positive_rate_mean": float(np.nanmean(fp)),
            "false_positive_rate_std": float(np.nanstd(fp)),
            "align_ms_per_face": align_ms, "identify_ms_per_face": float(np.mean(id_ms)),
            "ms_per_face": align_ms + float(np.mean(id_ms))}
