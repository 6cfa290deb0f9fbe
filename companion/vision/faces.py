"""Face recognition: Haar detection -> aligned 128 x 128 crop -> HOG features (or the pixels:
eigenfaces) -> PCA (+ Fisher's discriminant) -> Mahalanobis distance to each enrolled person,
with a calibrated unknown-rejection threshold.

* Detection: OpenCV's Haar frontal-face cascade (Viola & Jones 2001) on the grey image with a
  replicated border (a face that fills its image, as in a tight crop, leaves the cascade no
  context: 278 of the 300 ORL images were found without a border, 300 with one), its
  pyramid searched coarse to fine (scale step 1.2, then 1.1 where that finds no face:
  FaceAligner).
* Alignment: the cascade's box, scaled to the crop (its scale and position normalise the
  face), histogram-equalised (lighting). Eye-based alignment (Haar eye cascade, similarity
  transform onto fixed eye points) was tried and dropped: it found both eyes in 2/3 of the
  ORL faces only, and the mix of eye-aligned and box-aligned crops lowered the closed-set
  accuracy from 97 % to 94 %.
* Features: the crop's HOG descriptor (Dalal & Triggs 2005; signed gradient directions, see
  HOG_WINDOW_PX) by default, or the crop's pixels averaged down to 32 x 32 (``features=
  "pixels"``: classic eigenfaces, Turk & Pentland 1991). Gradient histograms pooled over
  8 px cells shrug off the Haar box's jitter and the lighting that pixels carry into every
  component; unsigned gradients (180 deg) named fewer (see the figures below).
* Model: each enrolled crop and eight warped copies of it (shifted 4 px, turned 6 deg,
  scaled 6 %: virtual samples of the Haar box's jitter), their features, then PCA and, in
  that subspace, the pooled within-person covariance shrunk toward its diagonal
  (Mahalanobis; the shrinkage keeps it invertible with a few images per person). With three
  or more people enrolled, Fisher's C - 1 discriminant directions of the whitened space are
  kept (Fisherfaces, Belhumeur et al. 1997), where the Mahalanobis distance is Euclidean;
  with fewer, the whole PCA subspace. The face is the nearest person if its rejection score
  is under the threshold, else unknown. The score is the nearest squared distance over the
  median of the others' (a stranger is about as far from every enrolled person; one person
  enrolled: the distance).
* On ORL (``veg faces eval``, 10 splits, 20 people enrolled with 5 images, 10 strangers),
  accuracy with rejection / false positives / closed-set accuracy, all with the Haar scale
  step 1.1 alone (coarse to fine, FaceAligner: HOG 97.1 % / 1.6 % / 99.6 % at seed 0):
  pixels 80.3 % / 3.9 % / 97.6 % with PCA on the 128 x 128 crop and the plain distance;
  with the 32 x 32 pixels, virtual samples, Fisher's subspace and the cohort score
  89.0 % / 2.9 % / 98.5 % (threshold at the full LOO quantile); the oracle threshold (chosen
  on the strangers) could not do better than 89 % at 2 %, so the features were the limit.
  HOG unsigned 96.7 % / 1.6 % / 99.0 % (seed 0, the full quantile; 2 % false positives:
  97.2 % at best), signed 97.3 % / 1.7 % / 99.6 % (seed 0, LOO_QUANTILE_PER_FP; the pixels
  with it 86.2 % / 2.2 % / 98.5 %), and over seeds 0-7 (80
  splits) 96.9 % / 2.5 %: seeds 4-7, not used to choose anything, gave 97.1 % / 3.0 %,
  most of it one pair of look-alike people (ORL s12 taken for s21 in 38 of 121 false
  positives). Mirror images, kept with the pixels model, raised the false positives to
  4.7 %; averaging a face's distances over its warped copies changed nothing.
* Threshold: calibrated on the enrolled faces alone (no test data), leaving one person out
  at a time: a model fitted on the others sees that person's faces as an unknown person's,
  and the threshold is their quantile at ``target_fp`` x LOO_QUANTILE_PER_FP. (Scores of
  training faces, or of faces whose person is still in the model, are far too optimistic.)
"""

from __future__ import annotations

import math
import warnings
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
    """Haar face detection and the normalised, equalised crop.

    The cascade's image pyramid is searched coarse to fine: at ``scale_factor`` first and,
    only when that finds no face, again at ``fine_scale_factor`` (None: no second pass).
    Why: the coarse step (1.2) finds all 300 ORL faces, as 1.1 does, in about half the time
    (4.5 against 7.1 ms a face on two threads) and names as many (0.971 at 1.6 %, seed 0,
    against 0.973 at 1.7 %), but alone in flight (SITL, HOG) it found 91 / 47 % of the faces
    at 2.5 / 4 m against 97 / 63 %: the small faces fall between its steps. With the fine
    pass where it finds none: 97 / 63 % found, named 98 / 78 / 28 % at 1.5 / 2.5 / 4 m
    (1.1 alone 96 / 84 / 26 %). The frontalface_alt2 cascade at 1.1 (7.5 ms, 97 % found at
    4 m) named fewer on ORL (seeds 0-5: 0.967 at 3.2 % against 0.971 at 2.9 %).
    """

    def __init__(self, border_px: int = 20, min_face_px: int = 30,
                 scale_factor: float = 1.2, fine_scale_factor: float | None = 1.1) -> None:
        self.face = _cascade("haarcascade_frontalface_default.xml")
        self.border_px = border_px
        self.min_face_px = min_face_px
        self.scale_factor = scale_factor
        self.fine_scale_factor = fine_scale_factor

    def detect(self, gray: np.ndarray) -> list[tuple[int, int, int, int]]:
        """Face boxes (x, y, w, h) in ``gray``'s pixels, largest first."""
        b = self.border_px
        padded = cv2.copyMakeBorder(gray, b, b, b, b, cv2.BORDER_REPLICATE)
        found = ()
        for step in (self.scale_factor, self.fine_scale_factor):
            if step is None or len(found):
                break
            found = self.face.detectMultiScale(padded, step, 3,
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


FEATURE_KINDS = ("hog", "pixels")  # what PCA is fitted on (module docstring)
DEFAULT_FEATURES = "hog"
FEATURE_PX = 32  # "pixels": the crop averaged down to this before PCA
# "hog": Dalal & Triggs (2005) histograms of oriented gradients on the crop resized to 64 px:
# 8 px cells, 2 x 2-cell blocks L2-Hys normalised at an 8 px stride (their R-HOG defaults),
# 9 bins of signed direction over 360 deg (a face's dark eyes, brows and mouth on lighter
# skin keep the sign; unsigned, 180 deg, named fewer: module docstring): 7 x 7 x 36 = 1764.
HOG_WINDOW_PX = 64
_HOG = cv2.HOGDescriptor((HOG_WINDOW_PX, HOG_WINDOW_PX), (16, 16), (8, 8), (8, 8), 9,
                         1, -1.0, cv2.HOGDescriptor_L2Hys, 0.2, False,
                         cv2.HOGDescriptor_DEFAULT_NLEVELS, True)
# virtual samples per enrolled face: (dx_px, dy_px, rotation_deg, scale) on the 128 px crop
VIRTUAL_WARPS = ((-4, -4, 0, 1.0), (-4, 4, 0, 1.0), (4, -4, 0, 1.0), (4, 4, 0, 1.0),
                 (0, 0, -6, 1.0), (0, 0, 6, 1.0), (0, 0, 0, 0.94), (0, 0, 0, 1.06))
MIN_PEOPLE_DISCRIMINANT = 3  # Fisher's subspace and the cohort score need this many people
# Below this many people the leave-one-person-out threshold rests on too few strangers:
# ORL, people s1..sN enrolled with 5 images, s21..s30 (100 faces) as strangers, HOG: 3
# people 5 % false positives, 5: 4 %, 8: 12 %, 12: 8 %, 20: 6 % (pixels: 28, 8, 14, 8, 9 %;
# s21 looks like s12); over ``veg faces eval``'s random splits of 20 people: 1.7 %.
FEW_PEOPLE_FOR_CALIBRATION = 20
# Background people (enrolled, never named) fix that: 1-5 people on the watch list with 5-19
# ORL people as background (s1..s20) named 0-1 % of the 100 strangers s21..s30, and 96-100 %
# of the watched people's other faces (HOG; pixels: 0-1 % and 40-100 %).
ENOUGH_BACKGROUND_PEOPLE = 10


# The threshold is the leave-one-person-out scores' quantile at this fraction of target_fp.
# On ORL (signed HOG, seeds 0-3 x 10 splits, 20 people enrolled) the quantile q itself let
# 1.7 q of the strangers through (q = 2 %: 3.4 %), though pooled over the 40 splits the two
# score distributions agree (one threshold for all: 2.5 %): per split the quantile of 100
# scores from 20 people is noisy, and a stranger who looks like an enrolled person brings
# all ten of his images at once. Half the quantile: 2.0 % there.
LOO_QUANTILE_PER_FP = 0.5


def virtual_samples(crops: np.ndarray) -> np.ndarray:
    """Each crop followed by its VIRTUAL_WARPS copies (shifted, rotated, scaled): the Haar box
    jitters by a few pixels and degrees from image to image, and five enrolled images alone
    leave the within-person covariance blind to that."""
    c = CROP_PX / 2
    out = [np.asarray(crops)]
    for dx, dy, deg, scale in VIRTUAL_WARPS:
        m = cv2.getRotationMatrix2D((c, c), deg, scale)
        m[:, 2] += (dx, dy)
        out.append(np.array([cv2.warpAffine(x, m, (CROP_PX, CROP_PX), flags=cv2.INTER_LINEAR,
                                            borderMode=cv2.BORDER_REPLICATE) for x in crops]))
    return np.concatenate(out)


def _check_features(kind: str) -> None:
    """A clear error for a feature kind that is not one of FEATURE_KINDS."""
    if kind not in FEATURE_KINDS:
        raise VegError(f"faces: features {kind!r} unknown (one of {', '.join(FEATURE_KINDS)})")


def _features(crops: np.ndarray, kind: str = DEFAULT_FEATURES) -> np.ndarray:
    """(N, P) float32 feature vectors of (N, CROP_PX, CROP_PX) crops: ``kind`` "hog" (the
    crop's HOG descriptor) or "pixels" (the crop averaged to FEATURE_PX, P = FEATURE_PX**2)."""
    _check_features(kind)
    crops = np.asarray(crops)
    if kind == "pixels":
        small = [cv2.resize(x, (FEATURE_PX, FEATURE_PX), interpolation=cv2.INTER_AREA)
                 for x in crops]
        return np.asarray(small, dtype=np.float32).reshape(len(crops), -1)
    win = (HOG_WINDOW_PX, HOG_WINDOW_PX)  # "hog"
    return np.asarray([_HOG.compute(cv2.resize(x, win, interpolation=cv2.INTER_AREA))
                       for x in crops], dtype=np.float32).reshape(len(crops), -1)


def _pca(x: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Mean, eigenvectors (rows) and eigenvalues of the samples ``x`` (N, P), largest first.

    Through the N x N Gram matrix when N <= P (Turk & Pentland 1991, eq. 6: the eigenvectors
    of A A^T map to those of A^T A): 0.2 s for 900 x 1024 here, where cv2.PCACompute2's
    P x P covariance takes 8 s."""
    mean = x.mean(axis=0, dtype=np.float64)
    a = (x - mean).astype(np.float64)
    if len(a) <= a.shape[1]:
        vals, u = np.linalg.eigh(a @ a.T)
        order = np.argsort(vals)[::-1]
        vals, u = np.maximum(vals[order], 0.0), u[:, order]
        keep = vals > vals[0] * 1e-10
        vecs = (u[:, keep].T @ a) / np.sqrt(vals[keep])[:, None]
        vals = vals[keep]
    else:
        vals, vecs = np.linalg.eigh(a.T @ a)
        order = np.argsort(vals)[::-1]
        vals, vecs = np.maximum(vals[order], 0.0), vecs[:, order].T
    return mean.astype(np.float32), vecs.astype(np.float32), vals / max(len(a) - 1, 1)


def rejection_score(d2: np.ndarray) -> np.ndarray:
    """Per face (row of squared distances to each person): with 2 or more people the nearest
    distance over the median of the others' (a stranger is about as far from everyone, an
    enrolled face far nearer its own person than the rest: a cohort normalisation like Lowe's
    ratio test); with one person the nearest squared distance itself."""
    d2 = np.atleast_2d(d2)
    if d2.shape[1] < 2:
        return d2[:, 0].copy()
    s = np.sort(np.where(np.isfinite(d2), d2, np.nan), axis=1)  # a person with no faces: NaN
    with warnings.catch_warnings():  # no second person with faces: NaN, never accepted
        warnings.simplefilter("ignore", RuntimeWarning)
        rest = np.nanmedian(s[:, 1:], axis=1)
    return s[:, 0] / np.maximum(rest, 1e-12)


def _scores(d2: np.ndarray, cohort: bool) -> np.ndarray:
    """The score a model rejects by: rejection_score's ratio (cohort) or the nearest distance."""
    return rejection_score(d2) if cohort else d2.min(axis=1)


@dataclass
class FaceModel:
    """Eigenfaces (+ Fisher's subspace) and Mahalanobis classifier on enrolled crops (module
    docstring)."""

    mean: np.ndarray  # (P,) mean feature vector
    basis: np.ndarray  # (k, P) eigenfaces, or eigenfaces times the discriminant transform
    class_means: np.ndarray  # (C, k)
    precision: np.ndarray  # (k, k) inverse of the within-person covariance in that space
    threshold: float  # rejection score above which a face is unknown
    names: list[str]
    cohort: bool = False  # True: rejection_score's ratio; False: the nearest distance
    background: frozenset[str] = frozenset()  # enrolled to calibrate, never named
    features: str = DEFAULT_FEATURES  # FEATURE_KINDS: what the PCA was fitted on

    @classmethod
    def fit(cls, crops: np.ndarray, labels: np.ndarray, names: list[str],
            variance: float = 0.95, shrinkage: float = 0.1, target_fp: float = 0.02,
            folds: int = 5, background: frozenset[str] = frozenset(),
            features: str = DEFAULT_FEATURES) -> FaceModel:
        """Fit on enrolled crops; the threshold calibrated on them (module docstring).

        People in ``background`` are modelled and calibrated on like the others, but a face
        nearest to one of them is unknown: enrolling people who are not on the watch list
        gives the threshold the strangers it needs (FEW_PEOPLE_FOR_CALIBRATION)."""
        _check_features(features)  # before the calibration's many fits
        model = cls._fit(crops, labels, names, variance, shrinkage, features)
        model.threshold = cls._calibrate(crops, labels, names, variance, shrinkage,
                                         target_fp, folds, model.cohort, features)
        model.background = frozenset(background)
        return model

    @classmethod
    def _fit(cls, crops, labels, names, variance, shrinkage, features) -> FaceModel:
        """PCA keeping ``variance`` of the variance (at most N - C components, so that the
        within-person covariance has the samples it needs), the class statistics, and with
        MIN_PEOPLE_DISCRIMINANT people or more Fisher's C - 1 discriminant directions."""
        crops, labels = np.asarray(crops), np.asarray(labels)
        n, n_cls = len(crops), len(names)
        if n_cls < 1 or n < n_cls + 1:
            raise VegError(f"faces: {n} enrolled faces of {n_cls} people are too few "
                           "(at least one more face than people)")
        x = _features(virtual_samples(crops), features)
        labels = np.tile(labels, len(x) // n)
        n = len(x)
        mean, vecs, vals = _pca(x)
        cum = np.cumsum(vals) / vals.sum()
        k = int(min(np.searchsorted(cum, variance) + 1, max(n - n_cls, 1), len(vals)))
        basis = vecs[:k]
        z = (x - mean) @ basis.T
        present = np.array([np.any(labels == c) for c in range(n_cls)])
        cm = np.array([z[labels == c].mean(axis=0) if present[c] else np.full(k, np.inf)
                       for c in range(n_cls)])
        resid = z - cm[labels]
        sw = resid.T @ resid / max(n - int(present.sum()), 1)
        sw = (1 - shrinkage) * sw + shrinkage * np.diag(np.diag(sw))
        sw += 1e-6 * np.trace(sw) / k * np.eye(k)
        cohort = int(present.sum()) >= MIN_PEOPLE_DISCRIMINANT
        if not cohort:
            return cls(mean.ravel(), basis, cm, np.linalg.inv(sw), math.inf, list(names),
                       features=features)
        # Fisherfaces (Belhumeur, Hespanha & Kriegman 1997): whiten the within-person
        # covariance, keep the C - 1 directions the people's means spread along; in them the
        # Mahalanobis distance is Euclidean. The PCA noise directions that whitening would
        # blow up are dropped, which is what keeps strangers far from everyone.
        ev, evec = np.linalg.eigh(sw)
        whiten = evec / np.sqrt(ev)
        spread = (cm[present] - cm[present].mean(axis=0)) @ whiten
        _, _, vt = np.linalg.svd(spread, full_matrices=False)
        t = whiten @ vt[:int(present.sum()) - 1].T
        cm_t = np.where(present[:, None], np.nan_to_num(cm, posinf=0.0) @ t, np.inf)
        return cls(mean.ravel(), (basis.T @ t).T.astype(np.float32), cm_t, np.eye(t.shape[1]),
                   math.inf, list(names), cohort=True, features=features)

    @classmethod
    def _calibrate(cls, crops, labels, names, variance, shrinkage, target_fp, folds,
                   cohort, features) -> float:
        """Rejection-score threshold that accepts ``target_fp`` of impostors: each enrolled
        person in turn is left out of a model fitted on the others, and their faces' scores
        against the remaining people are what an unknown face would give. With one person
        only: 99 % of the genuine distances of faces held out by folds."""
        labels = np.asarray(labels)
        people = np.unique(labels)
        if len(people) >= 2:
            impostor = []
            for c in people:
                out = labels == c
                rest = labels[~out]
                if len(rest) < len(np.unique(rest)) + 1:
                    continue
                keep = np.unique(rest)  # the model fitted on the others knows only them
                remap = np.searchsorted(keep, rest)
                m = cls._fit(crops[~out], remap, [names[i] for i in keep], variance, shrinkage,
                             features)
                d2 = m._d2(m.project(crops[out]), m.class_means)
                impostor += _scores(d2, cohort).tolist()
            if impostor:
                return float(np.quantile(impostor, target_fp * LOO_QUANTILE_PER_FP))
        fold = np.arange(len(labels)) % folds
        genuine = []
        for f in range(folds):
            test, train = fold == f, fold != f
            if not test.any() or train.sum() < 2:
                continue
            m = cls._fit(crops[train], labels[train], names, variance, shrinkage, features)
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
        """Model-space coordinates of (N, CROP_PX, CROP_PX) crops."""
        return (_features(crops, self.features) - self.mean) @ self.basis.T

    def nearest(self, crops: np.ndarray) -> np.ndarray:
        """Index of the nearest enrolled person per crop (no rejection: closed set)."""
        return self._d2(self.project(crops), self.class_means).argmin(axis=1)

    def identify(self, crops: np.ndarray) -> list[tuple[str | None, float, float]]:
        """Per crop: (name, or None for unknown or a background person; rejection score: at
        most ``threshold`` to be named; squared Mahalanobis distance to the nearest person)."""
        if len(crops) == 0:
            return []
        d2 = self._d2(self.project(crops), self.class_means)
        best = d2.argmin(axis=1)
        score = _scores(d2, self.cohort)
        return [(self.names[c] if s <= self.threshold and self.names[c] not in self.background
                 else None, float(s), float(d2[i, c]))
                for i, (c, s) in enumerate(zip(best, score, strict=True))]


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
