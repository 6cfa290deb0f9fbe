"""Faces rendered in SITL: the face plate on a simulated person, the face search box of the
pipeline, and (with the shared ORL data) the in-flight face path scored by distance."""

from __future__ import annotations

import math

import numpy as np
import pytest

from companion.errors import VegError
from companion.vision.data import shared_data
from companion.vision.pipeline import face_search_box

ORL = shared_data() / "faces" / "orl_faces"


def _frame_of_a_person(face_png: str | None, distance_m: float) -> np.ndarray:
    """A 640 x 480 frame of one person 1.5 m tall facing the camera from ``distance_m``."""
    import pybullet as pb

    from sitl.camera import CameraModel, render
    from sitl.rigid_body import quat_from_euler
    from sitl.worlds import World, WorldObject
    from sitl.worlds.build import build_world

    world = World("faces", 0, (10.0, 10.0),
                  objects=[WorldObject("person", (5.0, 5.0, -0.7), math.pi)])
    client = pb.connect(pb.DIRECT)
    try:
        build_world(world, client, faces={0: face_png} if face_png else None)
        pos = np.array([5.0 - distance_m - 0.1, 5.0, -1.45])
        return render(client, CameraModel(640, 480), pos, quat_from_euler(0.0, 0.0, 0.0))
    finally:
        pb.disconnect(client)


def test_a_face_image_on_a_simulated_person_is_found_by_the_cascade(tmp_path):
    import cv2
    import skimage.data

    from companion.vision.faces import FaceAligner, to_gray

    # Eileen Collins' face from scikit-image's astronaut (x 175-275, y 65-165) with her hair
    face = cv2.cvtColor(skimage.data.astronaut(), cv2.COLOR_RGB2GRAY)[30:200, 145:305]
    png = tmp_path / "eileen.png"
    cv2.imwrite(str(png), face)
    aligner = FaceAligner(border_px=10, min_face_px=20)
    boxes = aligner.detect(to_gray(_frame_of_a_person(str(png), 1.5)))
    # upright and in front of the head: the head is in the upper middle of the frame
    assert len(boxes) == 1
    x, y, w, h = boxes[0]
    assert 260 < x + w / 2 < 380 and 120 < y + h / 2 < 260 and 40 < w < 110
    # the worlds' people carry no face: nothing for the cascade
    assert aligner.detect(to_gray(_frame_of_a_person(None, 1.5))) == []


def test_the_face_is_looked_for_above_and_beside_the_person_box():
    # a box whose top is at the brow: the search grows it 25 % of its height up, 15 % of
    # its width to each side, and keeps it inside the frame
    assert face_search_box((100.0, 100.0, 200.0, 300.0), 640, 480) == (85, 50, 215, 300)
    assert face_search_box((0.0, 10.0, 50.0, 470.0), 640, 480) == (0, 0, 58, 470)
    assert face_search_box((600.0, 0.0, 640.0, 480.0), 640, 480) == (594, 0, 640, 480)


def test_in_flight_faces_need_enough_people(tmp_path):
    from companion.vision.sitl_faces import evaluate_in_flight

    for k in range(3):
        (tmp_path / f"s{k + 1}").mkdir()
    with pytest.raises(VegError, match="has 3 people, 30 needed"):
        evaluate_in_flight(tmp_path)
    with pytest.raises(VegError, match="absent"):
        evaluate_in_flight(tmp_path / "nowhere")


@pytest.mark.slow
@pytest.mark.skipif(not ORL.is_dir(), reason=f"ORL faces absent: {ORL}")
def test_faces_in_flight_are_named_near_and_fade_with_distance():
    from companion.vision.sitl_faces import evaluate_in_flight

    m = evaluate_in_flight(ORL)
    assert m["frames_per_distance"] == 10 * 5 + 10 * 2
    assert m["d150cm_person_found"] >= 0.9 and m["d150cm_face_found"] >= 0.9
    # generous: 60 % named right at 1.5 m when written, nobody named as another
    assert m["d150cm_named_correct"] >= 0.3 and m["d150cm_named_wrong"] <= 0.1
    assert m["d150cm_strangers_named"] <= 0.3
    # at 4 m a face is ~22 px wide: found less often and hardly ever named
    assert m["d400cm_named_correct"] < m["d150cm_named_correct"]
