"""Turn a :class:`sitl.worlds.World` into pybullet bodies, with generated textures."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pybullet as pb

from sitl import frames

COLORS = {
    "person": [(0.8, 0.2, 0.2, 1), (0.2, 0.3, 0.8, 1), (0.2, 0.6, 0.3, 1)],
    "car": [(0.9, 0.9, 0.9, 1), (0.1, 0.1, 0.1, 1), (0.7, 0.1, 0.1, 1)],
    "backpack": [(0.1, 0.3, 0.6, 1), (0.3, 0.3, 0.3, 1)],
    "cell phone": [(0.05, 0.05, 0.05, 1)],
}
SKIN = (0.87, 0.68, 0.55, 1)
WALL_TEXTURES = 4
PERSON_RADIUS_M = 0.18  # shoulders ~0.36 m wide


def make_texture(seed: int, size: int = 512, kind: str = "wall") -> np.ndarray:
    """A seeded RGB texture rich in corners: value noise at several scales, stripes, blobs."""
    rng = np.random.default_rng(seed)
    img = np.zeros((size, size), dtype=np.float32)
    for octave, weight in ((16, 0.45), (64, 0.35), (256, 0.2)):
        small = rng.random((octave, octave)).astype(np.float32)
        img += weight * cv2.resize(small, (size, size), interpolation=cv2.INTER_CUBIC)
    img = (img - img.min()) / max(float(np.ptp(img)), 1e-6)
    out = (img * 180 + 40).astype(np.uint8)
    out = cv2.cvtColor(out, cv2.COLOR_GRAY2BGR)
    tint = rng.uniform(0.6, 1.0, 3) if kind == "wall" else np.array([0.55, 0.65, 0.5])
    out = (out * tint).astype(np.uint8)
    for _ in range(120 if kind == "wall" else 60):  # high-contrast marks: corners to track
        x, y = rng.integers(0, size, 2)
        r = int(rng.integers(6, 28))
        color = tuple(int(v) for v in rng.integers(0, 255, 3))
        if rng.random() < 0.5:
            cv2.rectangle(out, (int(x), int(y)), (int(x) + r, int(y) + r), color, -1)
        else:
            cv2.circle(out, (int(x), int(y)), r // 2, color, -1)
    return out


def _texture_id(client: int, seed: int, kind: str) -> int:
    from sitl.worlds import texture_dir

    path = texture_dir() / f"{kind}_{seed}.png"
    if not path.is_file():
        cv2.imwrite(str(path), make_texture(seed, kind=kind))
    return pb.loadTexture(str(path), physicsClientId=client)


def _box(client: int, center_ned, half, rgba=(1, 1, 1, 1), texture: int | None = None,
         yaw: float = 0.0, collide: bool = True) -> int:
    col = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=half, physicsClientId=client) \
        if collide else -1
    vis = pb.createVisualShape(pb.GEOM_BOX, halfExtents=half, rgbaColor=rgba,
                               physicsClientId=client)
    pos = frames.ned_to_enu(np.asarray(center_ned, dtype=float)).tolist()
    # half extents are (along the NED heading `yaw`, across it, up); a NED heading is the ENU
    # yaw pi/2 - yaw, so with yaw = 0 the first extent lies north
    orn = pb.getQuaternionFromEuler([0, 0, math.pi / 2 - yaw])
    body = pb.createMultiBody(0, col, vis, pos, orn, physicsClientId=client)
    if texture is not None:
        pb.changeVisualShape(body, -1, textureUniqueId=texture, physicsClientId=client)
    return body


FACE_HALF_M = (0.085, 0.105)  # a face plate 0.17 m wide, 0.21 m high (the ORL images' aspect)
HEAD_RADIUS_M = 0.13
HEAD_HEIGHT_M = 1.55


def _face(client: int, obj, image_path: str) -> int:
    """A face image on a plate in front of the head, facing the person's heading ``yaw_rad``
    (an untextured head has no face for the cascade to find). A quad mesh with its own
    texture coordinates, so that the image is upright and not mirrored from the front."""
    n, e, _ = obj.center
    fwd = np.array([math.cos(obj.yaw_rad), math.sin(obj.yaw_rad), 0.0])  # NED
    right = np.array([-math.sin(obj.yaw_rad), math.cos(obj.yaw_rad), 0.0])  # the person's right
    centre = np.array([n, e, -HEAD_HEIGHT_M]) + fwd * (HEAD_RADIUS_M + 0.005)
    w, h = FACE_HALF_M
    up = np.array([0.0, 0.0, -1.0])
    # seen from the front, the image's left edge is on the person's right; the triangles
    # run counter-clockwise as the camera sees them (OpenGL's front face)
    corners = [centre + right * w + up * h, centre - right * w + up * h,
               centre - right * w - up * h, centre + right * w - up * h]
    verts = [frames.ned_to_enu(c).tolist() for c in corners]
    uvs = [[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]]  # OpenGL: v = 0 is the bottom row
    vis = pb.createVisualShape(pb.GEOM_MESH, vertices=verts, indices=[0, 2, 1, 0, 3, 2],
                               uvs=uvs, normals=[frames.ned_to_enu(fwd).tolist()] * 4,
                               physicsClientId=client)
    body = pb.createMultiBody(0, -1, vis, [0, 0, 0], physicsClientId=client)
    tex = pb.loadTexture(image_path, physicsClientId=client)
    pb.changeVisualShape(body, -1, textureUniqueId=tex, rgbaColor=(1, 1, 1, 1),
                         physicsClientId=client)
    return body


def _person(client: int, obj, rgba) -> list[int]:
    n, e, _ = obj.center
    pos = frames.ned_to_enu(np.array([n, e, -0.7])).tolist()
    body = pb.createVisualShape(pb.GEOM_CYLINDER, radius=PERSON_RADIUS_M, length=1.4,
                                rgbaColor=rgba, physicsClientId=client)
    col = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=PERSON_RADIUS_M, height=1.4,
                                  physicsClientId=client)
    ids = [pb.createMultiBody(0, col, body, pos, physicsClientId=client)]
    head = pb.createVisualShape(pb.GEOM_SPHERE, radius=HEAD_RADIUS_M, rgbaColor=SKIN,
                                physicsClientId=client)
    hpos = frames.ned_to_enu(np.array([n, e, -HEAD_HEIGHT_M])).tolist()
    ids.append(pb.createMultiBody(0, -1, head, hpos, physicsClientId=client))
    return ids


def _car(client: int, obj, rgba) -> list[int]:
    n, e, _ = obj.center
    c, s = math.cos(obj.yaw_rad), math.sin(obj.yaw_rad)
    ids = [_box(client, (n, e, -0.55), (2.0, 0.85, 0.35), rgba, yaw=obj.yaw_rad),
           _box(client, (n, e, -1.1), (1.1, 0.8, 0.25), (0.2, 0.3, 0.4, 1), yaw=obj.yaw_rad)]
    for dx in (-1.3, 1.3):
        for dy in (-0.85, 0.85):
            wn, we = n + c * dx - s * dy, e + s * dx + c * dy
            ids.append(_box(client, (wn, we, -0.3), (0.3, 0.1, 0.3), (0.05, 0.05, 0.05, 1),
                            yaw=obj.yaw_rad, collide=False))
    return ids


def build_world(world, client: int, object_bodies: dict[int, int] | None = None,
                faces: dict[int, str] | None = None) -> tuple[int, ...]:
    """Create floor, walls, pads and objects; return the ids that count as ground.
    ``object_bodies``, when given, is filled with body id -> index in ``world.objects``
    (what the vision data renderer labels boxes from). ``faces``: index of a person in
    ``world.objects`` -> the image file of the face to put on it (the worlds have none)."""
    floor_tex = _texture_id(client, world.seed * 31 + 7, "floor")
    n, e = world.size_m
    margin = 10.0
    floor = _box(client, (n / 2, e / 2, 0.05), (n / 2 + margin, e / 2 + margin, 0.05),
                 texture=floor_tex)
    ground = [floor]
    # The walls are a few compound bodies (one per texture) rather than one body each: every
    # body, even a visual-only one, costs pybullet time in each step (measured: ~0.25 us).
    groups: dict[int, list] = {}
    for i, w in enumerate(world.walls):
        groups.setdefault(i % WALL_TEXTURES, []).append(w)
    for g, walls in groups.items():
        halves = [np.abs(frames.ned_to_enu(np.array(w.half))).tolist() for w in walls]
        centers = [frames.ned_to_enu(np.array(w.center)).tolist() for w in walls]
        col = pb.createCollisionShapeArray([pb.GEOM_BOX] * len(walls), halfExtents=halves,
                                           collisionFramePositions=centers,
                                           physicsClientId=client)
        vis = pb.createVisualShapeArray([pb.GEOM_BOX] * len(walls), halfExtents=halves,
                                        visualFramePositions=centers, physicsClientId=client)
        body = pb.createMultiBody(0, col, vis, [0, 0, 0], physicsClientId=client)
        tex = _texture_id(client, world.seed * 1000 + g, "wall")
        pb.changeVisualShape(body, -1, textureUniqueId=tex, physicsClientId=client)
    for pad in world.pads:
        ground.append(_box(client, (pad.center[0], pad.center[1], -0.005),
                           (pad.half_size_m, pad.half_size_m, 0.005), (1.0, 0.5, 0.0, 1)))
        ground.append(_box(client, (pad.center[0], pad.center[1], -0.011),
                           (pad.half_size_m * 0.5, pad.half_size_m * 0.15, 0.001),
                           (1, 1, 1, 1), collide=False))
    rng = np.random.default_rng(world.seed + 5)
    for k, obj in enumerate(world.objects):
        palette = COLORS[obj.cls]
        rgba = palette[int(rng.integers(len(palette)))]
        ids: list[int] = []
        if obj.cls == "person":
            ids = _person(client, obj, rgba)
            if faces and k in faces:
                ids.append(_face(client, obj, faces[k]))
        elif obj.cls == "car":
            ids = _car(client, obj, rgba)
        elif obj.cls == "backpack":
            ids = [_box(client, obj.center, (0.15, 0.1, 0.225), rgba, yaw=obj.yaw_rad)]
        elif obj.cls == "cell phone":  # on a small table (not the object), screen up
            tn, te, _ = obj.center
            _box(client, (tn, te, -0.37), (0.3, 0.3, 0.37), (0.45, 0.3, 0.2, 1))
            ids = [_box(client, (tn, te, -0.745), (0.0375, 0.075, 0.005), rgba,
                        yaw=obj.yaw_rad)]
        if object_bodies is not None:
            object_bodies.update({i: k for i in ids})
    return tuple(ground)
