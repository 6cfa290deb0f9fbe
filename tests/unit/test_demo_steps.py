"""The demo's own steps: what a flight that reached its end can still get wrong."""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest

from companion.demo import _face_model, _landed_on_zone, mission_file
from companion.errors import VegError
from companion.fdi.emergency import HERE, LandingZone
from companion.mission.schema import load_mission
from companion.vision import facedb
from companion.vision.faces import CROP_PX


def _fdi(zone_name: str | None):
    if zone_name is None:
        return SimpleNamespace(landing=None)
    choice = SimpleNamespace(zone=LandingZone(zone_name, 0.0, 0.0))
    return SimpleNamespace(landing=SimpleNamespace(choice=choice))


def test_landing_counts_only_on_the_zone_where_the_vehicle_truly_is():
    mission = load_mission(mission_file("field"))
    pad3 = mission.landing_zones[0]  # where the survey lands
    name, ok = _landed_on_zone(mission, _fdi(None), (pad3.n + 0.3, pad3.e, 0.0))
    assert ok and "pad3" in name and "0.30 m" in name
    # the field on VIO believed it was on pad3 and was 2.6 m off it
    name, ok = _landed_on_zone(mission, _fdi(None), (pad3.n + 2.6, pad3.e, 0.0))
    assert not ok and "2.60 m" in name
    # an emergency landing on the zone the FDI chose is scored on that zone
    pad1 = next(z for z in mission.landing_zones if z.name == "pad1")
    _, ok = _landed_on_zone(mission, _fdi("pad1"), (pad1.n, pad1.e + 0.2, 0.0))
    assert ok
    # landing where it was (no zone reachable): no zone to be on, no step
    assert _landed_on_zone(mission, _fdi(HERE), (0.0, 0.0, 0.0)) is None


def test_the_demo_matches_faces_against_the_enrolled_store(tmp_path, monkeypatch):
    with pytest.raises(VegError, match=r"no such face database.*veg faces enroll"):
        _face_model(tmp_path / "missing.npz")
    monkeypatch.setattr(facedb, "DEFAULT_DB", tmp_path / "default.npz")  # nobody enrolled
    model, text = _face_model(None)
    assert model is None and "no face stage" in text
    db = facedb.FaceDB(tmp_path / "people.npz")
    rng = np.random.default_rng(0)
    for k, name in enumerate(("ana", "ben", "cy")):  # three distinct synthetic "faces"
        base = rng.integers(0, 255, (CROP_PX, CROP_PX))
        crops = [np.clip(base + rng.normal(0, 8, base.shape), 0, 255) for _ in range(4)]
        db.add(name, np.array(crops, dtype=np.uint8), background=k == 2)
    db.save()
    model, text = _face_model(tmp_path / "people.npz")
    assert model is not None and "3 enrolled people" in text
