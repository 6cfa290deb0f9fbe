"""The surveillance log: every detection and face match, in SQLite.

One row per object or face: time (FC microseconds), frame number, kind (``object`` or
``face``), class or identity, confidence, box (pixels), track id, the vehicle's pose (NED
position, yaw), the estimated NED position of the object, the path of its crop image.
WAL journal, one transaction per frame: a process killed at any moment (kill -9) leaves
every committed frame readable and no half frame (SQLite's atomic commit). A crop is
written (temporary file + rename) before the row that names it, so no row points at a
missing file. ``veg log export`` writes CSV and GeoJSON (positions as local NED metres,
or WGS-84 when a mission origin is given).
"""

from __future__ import annotations

import csv
import json
import math
import os
import sqlite3
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from companion.errors import VegError

SCHEMA_VERSION = 1
COLUMNS = ("time_us", "frame", "kind", "label", "confidence", "x1", "y1", "x2", "y2",
           "track_id", "veh_n", "veh_e", "veh_d", "veh_yaw", "est_n", "est_e", "est_d",
           "crop")


@dataclass(frozen=True)
class LogRow:
    """One logged detection or face match (see the module docstring)."""

    time_us: int
    frame: int
    kind: str
    label: str
    confidence: float
    box: tuple[float, float, float, float]
    track_id: int
    vehicle: tuple[float, float, float, float]  # n, e, d, yaw
    estimate: tuple[float, float, float]
    crop: str = ""


class SurveillanceLog:
    """Append-only surveillance log (see the module docstring)."""

    def __init__(self, path: Path, crops: bool = True) -> None:
        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self.crop_dir = self.path.parent / (self.path.stem + "_crops")
        self.keep_crops = crops
        self.db = sqlite3.connect(self.path)
        self.db.execute("PRAGMA journal_mode=WAL")
        self.db.execute("PRAGMA synchronous=NORMAL")
        self.db.execute("CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT)")
        row = self.db.execute("SELECT value FROM meta WHERE key='schema'").fetchone()
        if row is None:
            self.db.execute("INSERT INTO meta VALUES ('schema', ?)", (str(SCHEMA_VERSION),))
        elif int(row[0]) != SCHEMA_VERSION:
            raise VegError(f"surveillance log {self.path}: schema {row[0]}, this Veg writes "
                           f"{SCHEMA_VERSION}; log to a new file")
        cols = ", ".join(f"{c} {'TEXT' if c in ('kind', 'label', 'crop') else 'REAL'}"
                         for c in COLUMNS)
        self.db.execute(f"CREATE TABLE IF NOT EXISTS detections ({cols})")
        self.db.commit()

    def write_frame(self, rows: list[LogRow], crops: list[np.ndarray | None] | None = None
                    ) -> None:
        """Log one frame's rows atomically (their crops first)."""
        values = []
        for k, r in enumerate(rows):
            crop_path = r.crop
            img = crops[k] if crops is not None and k < len(crops) else None
            if self.keep_crops and img is not None and img.size:
                self.crop_dir.mkdir(parents=True, exist_ok=True)
                crop_path = str(self.crop_dir / f"f{r.frame:07d}_{k:02d}_{r.kind}.png")
                tmp = crop_path + ".tmp.png"
                cv2.imwrite(tmp, img)
                os.replace(tmp, crop_path)
            values.append((r.time_us, r.frame, r.kind, r.label, r.confidence, *r.box,
                           r.track_id, *r.vehicle, *r.estimate, crop_path))
        marks = ", ".join("?" * len(COLUMNS))
        with self.db:
            self.db.executemany(f"INSERT INTO detections VALUES ({marks})", values)

    def close(self) -> None:
        """Close the database (committed frames are already on disk)."""
        self.db.close()


def read_rows(path: Path) -> list[dict]:
    """Every logged row as a dict (read-only)."""
    path = Path(path)
    if not path.is_file():
        raise VegError(f"surveillance log {path} not found")
    try:
        db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
        rows = db.execute(f"SELECT {', '.join(COLUMNS)} FROM detections ORDER BY rowid")
        out = [dict(zip(COLUMNS, r, strict=True)) for r in rows]
        db.close()
    except sqlite3.DatabaseError as err:
        raise VegError(f"surveillance log {path} cannot be read ({err})") from None
    return out


def export(path: Path, csv_path: Path | None = None, geojson_path: Path | None = None,
           origin=None) -> int:
    """Write the log as CSV and/or GeoJSON; ``origin`` (companion.mission.schema.Origin)
    turns the NED estimates into WGS-84 longitude/latitude. Returns the rows exported."""
    rows = read_rows(path)
    if csv_path is not None:
        with open(csv_path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=list(COLUMNS))
            w.writeheader()
            w.writerows(rows)
    if geojson_path is not None:
        feats = []
        for r in rows:
            n, e = r["est_n"], r["est_e"]
            if n is None or e is None or not (math.isfinite(n) and math.isfinite(e)):
                continue
            if origin is not None:
                from companion.mission.convert import ned_to_global

                lat, lon = ned_to_global(origin, n, e)
                coords = [lon, lat]
            else:
                coords = [e, n]  # local metres: x east, y north
            feats.append({"type": "Feature", "geometry": {"type": "Point",
                                                          "coordinates": coords},
                          "properties": {k: r[k] for k in COLUMNS
                                         if k not in ("est_n", "est_e")}})
        doc = {"type": "FeatureCollection", "features": feats}
        if origin is None:
            doc["veg_crs"] = "local NED metres: coordinates are [east, north]"
        Path(geojson_path).write_text(json.dumps(doc, indent=1) + "\n")
    return len(rows)
