"""Face recognition: Haar on real images, eigenfaces + Mahalanobis on the ORL faces (when the
shared evaluation data is present), the enrolled-faces store."""

from __future__ import annotations

import numpy as np
import pytest

from companion.errors import VegError
from companion.vision.data import shared_data
from companion.vision.facedb import FORMAT_VERSION, FaceDB, crops_from_folder
from companion.vision.faces import (
    CROP_PX,
    FEATURE_KINDS,
    FaceAligner,
    FaceModel,
    _pca,
    image_files,
    read_gray,
    rejection_score,
)

ORL = shared_data() / "faces" / "orl_faces"
needs_orl = pytest.mark.skipif(not ORL.is_dir(), reason=f"ORL faces absent: {ORL}")


def test_haar_finds_the_astronauts_face_and_none_in_the_cameraman_scene():
    import cv2
    import skimage.data

    aligner = FaceAligner()
    bgr = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2BGR)
    faces = aligner.faces(bgr)
    # Eileen Collins' face: around x 175-275, y 65-165 in the 512 x 512 image; the largest
    # box is hers (the background right of her head, the shuttle and the wall, is no face)
    x, y, w, h = faces[0][0]
    assert 190 < x + w / 2 < 260 and 80 < y + h / 2 < 150 and 80 < w < 120
    crop = faces[0][1]
    assert crop.shape == (CROP_PX, CROP_PX) and crop.dtype == np.uint8
    # the cameraman is seen from the side, behind his camera: no frontal face
    assert aligner.faces(skimage.data.camera()) == []


def test_haar_searches_at_the_fine_scale_step_only_where_the_coarse_one_finds_no_face():
    import cv2
    import skimage.data

    gray = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2GRAY)
    small = cv2.resize(gray, (160, 160), interpolation=cv2.INTER_AREA)  # her face ~34 px
    coarse_only = FaceAligner(fine_scale_factor=None)
    both = FaceAligner()
    assert coarse_only.detect(small) == []  # between the 1.2 steps
    (x, y, w, h), = both.detect(small)
    assert 55 < x + w / 2 < 85 and 25 < y + h / 2 < 50  # her face, 160 / 512 of its place
    # where the coarse step finds the face, its boxes are the answer (no second pass)
    assert both.detect(gray) == coarse_only.detect(gray)


def test_bad_images_get_clear_errors(tmp_path):
    aligner = FaceAligner()
    with pytest.raises(VegError, match="empty image"):
        aligner.faces(np.zeros((0, 0), dtype=np.uint8))
    with pytest.raises(VegError, match="dtype float64"):
        aligner.faces(np.zeros((64, 64)))
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(VegError, match="cannot read an image"):
        read_gray(bad)


def _orl(people, per_person):
    aligner = FaceAligner()
    crops, labels = [], []
    for i, p in enumerate(people):
        for f in image_files(ORL / p)[:per_person]:
            (_, c), *_ = aligner.faces(read_gray(f))
            crops.append(c)
            labels.append(i)
    return np.array(crops), np.array(labels)


@needs_orl
@pytest.mark.parametrize("features", FEATURE_KINDS)
def test_eigenfaces_recognise_enrolled_people_and_reject_most_strangers(features):
    known = [f"s{i}" for i in range(1, 11)]
    x, y = _orl(known, 10)
    enrol = np.arange(len(y)) % 10 < 5  # images 1-5 enrolled, 6-10 tested
    model = FaceModel.fit(x[enrol], y[enrol], known, features=features)
    assert model.features == features
    answers = model.identify(x[~enrol])
    right = sum(who == known[c] for (who, *_), c in zip(answers, y[~enrol], strict=True))
    assert right / len(answers) >= 0.5  # generous: veg faces eval measures it (open set)
    assert model.cohort  # ten people: Fisher's subspace and the cohort score
    assert np.mean(model.nearest(x[~enrol]) == y[~enrol]) >= 0.9  # nearest person
    strangers, _ = _orl([f"s{i}" for i in range(21, 26)], 10)
    accepted = sum(who is not None for who, *_ in model.identify(strangers))
    assert accepted / len(strangers) <= 0.2


def test_the_rejection_score_is_the_nearest_over_the_median_of_the_others():
    d2 = np.array([[1.0, 10.0, 12.0, 20.0],  # near one person: enrolled-looking
                   [9.0, 10.0, 11.0, 12.0],  # about as far from everyone: a stranger
                   [2.0, np.inf, np.inf, np.inf]])  # nobody else has faces: never named
    score = rejection_score(d2)
    assert score[0] == pytest.approx(1.0 / 12.0) and score[1] == pytest.approx(9.0 / 11.0)
    assert np.isnan(score[2]) and not score[2] <= 1e9
    assert rejection_score(np.array([[3.0], [4.0]])).tolist() == [3.0, 4.0]  # one person


@pytest.mark.parametrize("n", [5, 40])  # fewer samples than pixels (Gram matrix), and more
def test_pca_matches_the_covariance_eigendecomposition(n):
    x = np.random.default_rng(1).normal(size=(n, 12)).astype(np.float32) * np.arange(1, 13)
    mean, vecs, vals = _pca(x)
    c = np.cov(x.astype(np.float64), rowvar=False)
    ref = np.sort(np.linalg.eigvalsh(c))[::-1][:len(vals)]
    assert np.allclose(mean, x.mean(axis=0), atol=1e-5)
    assert np.allclose(vals, ref, rtol=1e-4)
    assert np.allclose(vecs @ vecs.T, np.eye(len(vals)), atol=1e-4)  # orthonormal rows
    assert np.allclose(c @ vecs[0], vals[0] * vecs[0], rtol=1e-3, atol=1e-3)


def test_an_unknown_feature_kind_is_refused_by_name():
    crops = np.random.default_rng(0).integers(0, 255, (4, CROP_PX, CROP_PX), dtype=np.uint8)
    with pytest.raises(VegError, match=r"features 'lbp' unknown.*hog, pixels"):
        FaceModel.fit(crops, np.array([0, 0, 1, 1]), ["ann", "bob"], features="lbp")


def test_too_few_faces_are_refused():
    crops = np.zeros((2, CROP_PX, CROP_PX), dtype=np.uint8)
    with pytest.raises(VegError, match="too few"):
        FaceModel.fit(crops, np.array([0, 1]), ["a", "b"])


def test_the_store_round_trips_and_refuses_other_versions(tmp_path):
    rng = np.random.default_rng(0)
    db = FaceDB(tmp_path / "faces.npz")
    db.add("ann", rng.integers(0, 255, (3, CROP_PX, CROP_PX), dtype=np.uint8))
    db.add("bob", rng.integers(0, 255, (2, CROP_PX, CROP_PX), dtype=np.uint8))
    db.save()
    assert list(tmp_path.iterdir()) == [tmp_path / "faces.npz"]  # no temporary left over
    again = FaceDB(tmp_path / "faces.npz")
    assert again.counts() == {"ann": 3, "bob": 2}
    assert again.remove("ann") == 3 and again.counts() == {"bob": 2}
    assert set(again.labels.tolist()) == {0}
    with pytest.raises(VegError, match="'zoe' is not enrolled"):
        again.remove("zoe")
    again.add("cy", rng.integers(0, 255, (2, CROP_PX, CROP_PX), dtype=np.uint8),
              background=True)
    again.save()
    assert FaceDB(tmp_path / "faces.npz").background == {"cy"}
    again.remove("cy")
    assert again.background == set()
    np.savez(tmp_path / "v1.npz", format_version=1, names='["ann"]',  # before backgrounds
             crops=np.zeros((2, CROP_PX, CROP_PX), np.uint8), labels=np.zeros(2, np.int32))
    v1 = FaceDB(tmp_path / "v1.npz")
    assert v1.counts() == {"ann": 2} and v1.background == set()
    np.savez(tmp_path / "old.npz", format_version=FORMAT_VERSION + 1, names="[]",
             crops=np.zeros((0, CROP_PX, CROP_PX), np.uint8), labels=np.zeros(0, np.int32))
    with pytest.raises(VegError, match=f"format version {FORMAT_VERSION + 1}"):
        FaceDB(tmp_path / "old.npz")
    (tmp_path / "junk.npz").write_bytes(b"junk")
    with pytest.raises(VegError, match="not a Veg face database"):
        FaceDB(tmp_path / "junk.npz")


@needs_orl
def test_enrolling_a_folder_reports_images_without_a_face(tmp_path):
    import cv2

    folder = tmp_path / "ann"
    folder.mkdir()
    for f in image_files(ORL / "s3")[:3]:
        cv2.imwrite(str(folder / (f.stem + ".png")), read_gray(f))
    cv2.imwrite(str(folder / "wall.png"), np.full((112, 92), 128, np.uint8))
    crops, missed = crops_from_folder(folder, FaceAligner())
    assert len(crops) == 3 and [p.name for p in missed] == ["wall.png"]


def test_enrolling_few_people_warns_that_strangers_get_through(tmp_path, capsys):
    import cv2
    import skimage.data

    from companion.cli.main import main

    folder = tmp_path / "eileen"
    folder.mkdir()
    face = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2GRAY)
    cv2.imwrite(str(folder / "a.png"), face)
    cv2.imwrite(str(folder / "b.png"), cv2.flip(face, 1))
    cv2.imwrite(str(folder / "c.png"), cv2.GaussianBlur(face, (0, 0), 1.5))
    assert main(["faces", "enroll", "eileen", str(folder), "--db",
                 str(tmp_path / "f.npz")]) == 0
    out = capsys.readouterr()
    assert "enrolled 3 faces of eileen" in out.out
    assert "warning: 1 people enrolled, 0 of them background" in out.err
    assert "--background" in out.err
    assert main(["faces", "enroll", "crowd", str(folder), "--background", "--db",
                 str(tmp_path / "f.npz")]) == 0
    assert "crowd (background: calibrates, never named)" in capsys.readouterr().out
    assert main(["faces", "list", "--db", str(tmp_path / "f.npz")]) == 0
    assert capsys.readouterr().out.splitlines() == ["eileen\t3 faces",
                                                    "crowd\t3 faces\tbackground"]


@needs_orl
def test_background_people_calibrate_a_small_watch_list_and_are_never_named(tmp_path):
    watch = ["s1", "s2", "s3"]
    background = [f"s{i}" for i in range(11, 21)]
    db = FaceDB(tmp_path / "faces.npz")
    tests = {}
    for name in watch + background:
        x, _ = _orl([name], 10)
        if name in watch:
            db.add(name, x[:5])
            tests[name] = x[5:]
        else:
            db.add(name, x, background=True)
    db.save()
    model = FaceDB(tmp_path / "faces.npz").model()  # the role survives the store
    assert model.background == frozenset(background)
    right = sum(who == name for name, x in tests.items() for who, *_ in model.identify(x))
    assert right >= 0.5 * 15
    strangers, _ = _orl([f"s{i}" for i in range(21, 31)], 10)
    named = [who for who, *_ in model.identify(strangers)]
    assert sum(w is not None for w in named) <= 0.1 * len(strangers)  # 31 % without them
    x, _ = _orl(["s11"], 10)
    assert all(who is None for who, *_ in model.identify(x))  # enrolled, never named
