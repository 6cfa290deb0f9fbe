"""The demo's camera and vision: frames rendered from the flying vehicle's forward camera
(sitl.camera, 320 x 240 at ``rate_hz``: 5 Hz, so that the tracker's IoU matching holds
while the vehicle flies) through the onboard pipeline (companion.vision:
Veg's detector, tracker, ground positions, surveillance log), its reports forwarded to the
ground station; and what was found, scored against the world's true objects.

In the demo the frames are rendered in the simulation's own thread (the vehicle waits for
them); on the vehicle companion.vision.worker runs it in a process of its own.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from companion.vision.detector import DEFAULT_MODEL as MODEL


class DemoCamera:
    """A lockstep tick hook: a frame every 1/``rate_hz`` s of flight, through the pipeline."""

    def __init__(self, sim, run_dir: Path, send: Callable[[Any], None], surveillance=None,
                 rate_hz: float = 5.0, min_altitude_m: float = 0.5, faces=None) -> None:
        """``surveillance``: the mission's settings (classes, watch list, minimum
        confidence; companion.mission.schema.Surveillance); None: all classes at 0.5.
        ``faces``: the enrolled people (companion.vision.faces.FaceModel) that the faces
        on person detections are matched against, as on the vehicle; None: no face stage."""
        from companion.vision.detector import CLASSES, Detector, DetectorConfig
        from companion.vision.pipeline import VisionPipeline
        from companion.vision.survlog import SurveillanceLog
        from sitl.camera import CameraModel

        self.model = CameraModel(width=320, height=240)
        self.log_path = run_dir / "surveillance.sqlite"
        self.log = SurveillanceLog(self.log_path)
        classes = tuple(surveillance.classes) if surveillance else CLASSES
        self.pipe = VisionPipeline(
            Detector.load(MODEL, cfg=DetectorConfig(classes=classes)), self.model.K,
            faces=faces, log=self.log,
            watch_list=tuple(surveillance.watch_list) if surveillance else (),
            min_confidence=surveillance.min_confidence if surveillance else 0.5)
        self.send = send
        self.period_s = 1.0 / rate_hz
        self.min_altitude_m = min_altitude_m
        self._next_s = 0.0
        self.frame_number = 0
        self.messages: list[Any] = []

    def __call__(self, sim) -> None:
        from companion.vision.pipeline import CameraPose
        from sitl.camera import camera_pose_ned, render
        from sitl.rigid_body import quat_to_euler

        s = sim.vehicle.state
        if sim.t_s < self._next_s or -s.pos_m[2] < self.min_altitude_m:
            return
        self._next_s = sim.t_s + self.period_s
        frame = np.ascontiguousarray(render(sim.vehicle.client, self.model, s.pos_m, s.q)
                                     [:, :, ::-1])
        eye, r_wc = camera_pose_ned(s.pos_m, s.q)
        pose = CameraPose(r_wc, eye, s.pos_m.copy(), float(quat_to_euler(s.q)[2]))
        for msg in self.pipe.process(frame, self.frame_number, int(sim.t_s * 1e6), pose):
            self.messages.append(msg)
            self.send(msg)
        self.frame_number += 1

    def close(self) -> None:
        """Close the surveillance log."""
        self.log.close()

    def summary(self, world, match_m: float = 1.0) -> dict:
        """Detections and confirmed tracks per class; which true objects a track found (its
        median ground position within ``match_m``) and how far off."""
        from companion.vision.survlog import read_rows

        rows = [r for r in read_rows(self.log_path) if r["kind"] == "object"]
        tracks: dict[int, list] = {}
        for r in rows:
            if r["track_id"]:
                tracks.setdefault(int(r["track_id"]), []).append(r)
        found, errors = [], []
        for obj in world.objects:
            best = np.inf
            for t_rows in tracks.values():
                if t_rows[0]["label"] != obj.cls:
                    continue
                pts = np.array([(r["est_n"], r["est_e"]) for r in t_rows], dtype=float)
                pts = pts[np.isfinite(pts).all(axis=1)]
                if len(pts):
                    med = np.median(pts, axis=0)
                    best = min(best, float(np.hypot(med[0] - obj.center[0],
                                                    med[1] - obj.center[1])))
            if best <= match_m:
                found.append(obj.cls)
                errors.append(best)
        by_class = {}
        for r in rows:
            by_class[r["label"]] = by_class.get(r["label"], 0) + 1
        return {"frames": self.pipe.frames, "bad_frames": self.pipe.bad_frames,
                "detections": len(rows), "detections_by_class": by_class,
                "tracks": len(tracks),
                "objects_in_world": len(world.objects), "objects_found": len(found),
                "found_classes": found,
                "position_error_mean_m": round(float(np.mean(errors)), 3) if errors else None,
                "surveillance_log": str(self.log_path)}
