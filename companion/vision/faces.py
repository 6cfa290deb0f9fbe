"""Face recognition: Haar detection -> aligned 128 x 128 crop -> PCA eigenfaces ->
Mahalanobis distance to each enrolled person, with a calibrated unknown-rejection threshold.

* Detection: OpenCV's Haar frontal-face cascade (Viola & Jones 2001) on the grey image with a
  replicated border (a face that fills its image, as in a tight crop, leaves the cascade no
  context: 278 of the 300 ORL images were found without a border, 300 with one).
* Alignment: the cascade's box, scaled to the crop (its scale and position normalise the
  face), histogram-equalised (lighting). Eye-based alignment (Haar eye cascade, similarity
  transform onto fixed eye points) was tried and dropped: it found both eyes in 2/3 of the
  ORL faces only, and the mix of eye-aligned and box-aligned crops lowered the closed-set
  accuracy from 97 % to 94 %.
* Model: PCA on the enrolled crops and their mirror images (virtual samples; on ORL, ``veg
  faces eval``, 10 splits: false positives 4.8 % -> 3.9 %, closed-set accuracy 96.7 % ->
  97.6 %, accuracy with rejection 80.7 % -> 80.3 %) (eigenfaces, Turk & Pentland 1991;
  ``cv2.PCACompute2``),
  then in that subspace the distance of a face to a person's mean under the pooled
  within-person covariance, shrunk toward its diagonal (Mahalanobis; the shrinkage keeps it
  invertible with a few images per person). The face is the nearest person if the squared
  distance is under the threshold, else unknown.
* Threshold: calibrated on the enrolled faces alone (no test data), leaving one person out
  at a time: a model fitted on the others sees that person's faces as an unknown person's,
  and the threshold accepts ``target_fp`` of those distances. (Distances of training faces,
  or of faces whose person is still in the model, are far too optimistic.)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from companion.errors import VegError

CROP_PX = 128
IMAGE_SUFFIXES = (".pgm", ".png", ".jpg", ".jpeg", ".bmp", ".tif", ".tiff")


def _cascade(name: str) -> cv2.CascadeClassifier:
    path = Path(cv2.data.haarcascades) / name
    c = cv2.CascadeClassifier(str(path))
    if c.empty():
        raise VegError(f"faces: cannot load the Haar cascade {path}; OpenCV 4.x "
                       "(opencv-python-headless<5) ships it")
    return c


def to_gray(image: np.ndarray) -> np.ndarray:
    """8-bit grey from a grey or BGR image; a clear error for anything else."""
    img = np.asarray(image)
    if img.size == 0:
        raise VegError("faces: empty image")
    if img.dtype != np.uint8:
        raise VegError(f"faces: image dtype {img.dtype}, expected uint8")
    if img.ndim == 2:
        return img
    if img.ndim == 3 and img.shape[2] in (3, 4):
        return cv2.cvtColor(img, cv2.COLOR_BGR2GRAY if img.shape[2] == 3 else cv2.COLOR_BGRA2GRAY)
    raise VegError(f"faces: image of shape {img.shape} is neither grey nor BGR")


class FaceAligner:
    """Haar face detection and the normalised, equalised crop."""

    def __init__(self, border_px: int = 20, min_face_px: int = 30) -> None:
        self.face = _cascade("haarcascade_frontalface_default.xml")
        self.border_px = border_px
        self.min_face_px = min_face_px

    def detect(self, gray: np.ndarray) -> list[tuple[int, int, int, int]]:
        """Face boxes (x, y, w, h) in ``gray``'s pixels, largest first."""
        b = self.border_px
        padded = cv2.copyMakeBorder(gray, b, b, b, b, cv2.BORDER_REPLICATE)
        found = self.face.detectMultiScale(padded, 1.1, 3,
                                           minSize=(self.min_face_px, self.min_face_px))
        boxes = [(int(x) - b, int(y) - b, int(w), int(h)) for x, y, w, h in found]
        return sorted(boxes, key=lambda r: -r[2] * r[3])

    def crop(self, gray: np.ndarray, box) -> np.ndarray:
        """The CROP_PX square of ``box`` (scale and position normalised), equalised."""
        x, y, w, _ = box
        k = CROP_PX / w
        m = np.array([[k, 0, -x * k], [0, k, -y * k]], dtype=np.float64)
        out = cv2.warpAffine(gray, m, (CROP_PX, CROP_PX), flags=cv2.INTER_AREA,
                             borderMode=cv2.BORDER_REPLICATE)
        return cv2.equalizeHist(out)

    def faces(self, image: np.ndarray) -> list[tuple[tuple[int, int, int, int], np.ndarray]]:
        """Every face in ``image``: (box, aligned crop), largest first."""
        gray = to_gray(image)
        return [(box, self.crop(gray, box)) for box in self.detect(gray)]


@dataclass
class FaceModel:
    """Eigenfaces + Mahalanobis classifier fitted on enrolled crops (module docstring)."""

    mean: np.ndarray  # (P,) mean face
    basis: np.ndarray  # (k, P) eigenfaces
    class_means: np.ndarray  # (C, k)
    precision: np.ndarray  # (k, k) inverse of the shrunk within-person covariance
    threshold: float  # squared distance above which a face is unknown
    names: list[str]

    @classmethod
    def fit(cls, crops: np.ndarray, labels: np.ndarray, names: list[str],
            variance: float = 0.95, shrinkage: float = 0.1, target_fp: float = 0.02,
            folds: int = 5) -> FaceModel:
        """Fit on enrolled crops; the threshold by ``folds``-fold cross-validation on them."""
        model = cls._fit(crops, labels, names, variance, shrinkage)
        model.threshold = cls._calibrate(crops, labels, names, variance, shrinkage,
                                         target_fp, folds)
        return model

    @classmethod
    def _fit(cls, crops, labels, names, variance, shrinkage) -> FaceModel:
        """PCA keeping ``variance`` of the variance (at most N - C components, so that the
        within-person covariance has the samples it needs), then the class statistics."""
        x = np.asarray(crops).reshape(len(crops), -1).astype(np.float32)
        labels = np.asarray(labels)
        n, n_cls = len(x), len(names)
        if n_cls < 1 or n < n_cls + 1:
            raise VegError(f"faces: {n} enrolled faces of {n_cls} people are too few "
                           "(at least one more face than people)")
        # each enrolled face also enrols its mirror image (a virtual sample: faces are
        # close to symmetric, so it adds pose and lighting variation of the same person)
        mirrored = np.asarray(crops)[:, :, ::-1].reshape(n, -1).astype(np.float32)
        x, labels, n = np.concatenate([x, mirrored]), np.concatenate([labels, labels]), 2 * n
        mean, vecs, vals = cv2.PCACompute2(x, mean=None)
        vals = vals.ravel()
        cum = np.cumsum(vals) / vals.sum()
        k = int(min(np.searchsorted(cum, variance) + 1, max(n - n_cls, 1), len(vals)))
        basis = vecs[:k]
        z = (x - mean) @ basis.T
        cm = np.array([z[labels == c].mean(axis=0) if np.any(labels == c)
                       else np.full(k, np.inf) for c in range(n_cls)])
        seen = labels[np.isfinite(cm[labels, 0])]
        resid = z - cm[labels]
        sw = resid.T @ resid / max(n - len(np.unique(seen)), 1)
        sw = (1 - shrinkage) * sw + shrinkage * np.diag(np.diag(sw))
        sw += 1e-6 * np.trace(sw) / k * np.eye(k)
        return cls(mean.ravel(), basis, cm, np.linalg.inv(sw), math.inf, list(names))

    @classmethod
    def _calibrate(cls, crops, labels, names, variance, shrinkage, target_fp,
                   folds) -> float:
        """Squared-distance threshold that accepts ``target_fp`` of impostors: each enrolled
        person in turn is left out of a model fitted on the others, and the distances of
        their faces to the nearest remaining person are what an unknown face would give.
        With one person only: 99 % of the genuine distances of faces held out by folds."""
        labels = np.asarray(labels)
        people = np.unique(labels)
        if len(people) >= 2:
            impostor = []
            for c in people:
                out = labels == c
                rest = labels[~out]
                if len(rest) < len(np.unique(rest)) + 1:
                    continue
                m = cls._fit(crops[~out], rest, names, variance, shrinkage)
                d2 = m._d2(m.project(crops[out]), m.class_means)
                d2[:, c] = np.inf
                impostor += d2.min(axis=1).tolist()
            if impostor:
                return float(np.quantile(impostor, target_fp))
        fold = np.arange(len(labels)) % folds
        genuine = []
        for f in range(folds):
            test, train = fold == f, fold != f
            if not test.any() or train.sum() < 2:
                continue
            m = cls._fit(crops[train], labels[train], names, variance, shrinkage)
            d2 = m._d2(m.project(crops[test]), m.class_means)
            g = d2[np.arange(test.sum()), labels[test]]
            genuine += g[np.isfinite(g)].tolist()
        if genuine:
            return float(np.quantile(genuine, 0.99))
        raise VegError("faces: need at least two images of a person to calibrate")

    def _d2(self, z: np.ndarray, means: np.ndarray) -> np.ndarray:
        d = z[:, None, :] - means[None, :, :]
        return np.einsum("nck,kl,ncl->nc", d, self.precision, d)

    def project(self, crops: np.ndarray) -> np.ndarray:
        """Eigenface coordinates of (N, CROP_PX, CROP_PX) crops."""
        x = np.asarray(crops, dtype=np.float32).reshape(len(crops), -1)
        return (x - self.mean) @ self.basis.T

    def identify(self, crops: np.ndarray) -> list[tuple[str | None, float]]:
        """(name or None for unknown, squared Mahalanobis distance) per crop."""
        if len(crops) == 0:
            return []
        d2 = self._d2(self.project(crops), self.class_means)
        best = d2.argmin(axis=1)
        out = []
        for i, c in enumerate(best):
            d = float(d2[i, c])
            out.append((self.names[c] if d <= self.threshold else None, d))
        return out


def image_files(folder: Path) -> list[Path]:
    """The image files directly in ``folder``, sorted."""
    folder = Path(folder)
    if not folder.is_dir():
        raise VegError(f"faces: {folder} is not a folder")
    return sorted(p for p in folder.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)


def read_gray(path: Path) -> np.ndarray:
    """An image file as grey; a clear error when it cannot be read."""
    img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
    if img is None or img.size == 0:
        raise VegError(f"faces: cannot read an image from {path}")
    return img
