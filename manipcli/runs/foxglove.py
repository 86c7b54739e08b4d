"""Builders of Foxglove messages (JSON encoding) from manip's poses and arrays.

Foxglove names quaternion fields (x, y, z, w), so the conversion from manip's
(w, x, y, z) happens here, by name. Timestamps are ``{"sec", "nsec"}``.
"""

from __future__ import annotations

import base64
import time
from typing import Any

import numpy as np

from manipcli.transforms import pq_from_T

LOG_LEVELS = {"unknown": 0, "debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def timestamp(ns: int | None = None) -> dict[str, int]:
    ns = time.time_ns() if ns is None else int(ns)
    return {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}


def pose(T: np.ndarray) -> dict[str, Any]:
    """A foxglove.Pose from a (4, 4) transform."""
    p, q = pq_from_T(np.asarray(T, dtype=float))
    return {
        "position": {"x": float(p[0]), "y": float(p[1]), "z": float(p[2])},
        "orientation": {"x": float(q[1]), "y": float(q[2]), "z": float(q[3]), "w": float(q[0])},
    }


def frame_transform(
    T_parent_child: np.ndarray, parent: str, child: str, ns: int | None = None
) -> dict:
    """foxglove.FrameTransform: the pose of ``child`` in ``parent``."""
    p = pose(T_parent_child)
    return {
        "timestamp": timestamp(ns),
        "parent_frame_id": parent,
        "child_frame_id": child,
        "translation": p["position"],
        "rotation": p["orientation"],
    }


def pose_in_frame(T_frame_x: np.ndarray, frame: str, ns: int | None = None) -> dict:
    """foxglove.PoseInFrame."""
    return {"timestamp": timestamp(ns), "frame_id": frame, "pose": pose(T_frame_x)}


def color(rgba) -> dict[str, float]:
    r, g, b, *a = [float(c) for c in rgba]
    return {"r": r, "g": g, "b": b, "a": a[0] if a else 1.0}


def cube(T_frame_cube: np.ndarray, size, rgba) -> dict:
    """A foxglove.CubePrimitive."""
    sx, sy, sz = [float(s) for s in size]
    return {"pose": pose(T_frame_cube), "size": {"x": sx, "y": sy, "z": sz}, "color": color(rgba)}


def sphere(T_frame_sphere: np.ndarray, diameter: float, rgba) -> dict:
    d = float(diameter)
    return {"pose": pose(T_frame_sphere), "size": {"x": d, "y": d, "z": d}, "color": color(rgba)}


def triangles(T_frame_mesh: np.ndarray, vertices: np.ndarray, faces: np.ndarray, rgba) -> dict:
    """A foxglove.TriangleListPrimitive of a mesh: (n, 3) vertices, (m, 3) int faces."""
    pts = np.asarray(vertices, dtype=float)[np.asarray(faces).reshape(-1)]
    return {
        "pose": pose(T_frame_mesh),
        "points": [{"x": float(x), "y": float(y), "z": float(z)} for x, y, z in pts],
        "color": color(rgba),
        "colors": [],
        "indices": [],
    }


def scene_entity(
    entity_id: str,
    frame: str,
    *,
    cubes: list[dict] | None = None,
    spheres: list[dict] | None = None,
    triangles: list[dict] | None = None,
    ns: int | None = None,
    metadata: dict[str, str] | None = None,
) -> dict:
    """A foxglove.SceneEntity with the given primitives."""
    return {
        "timestamp": timestamp(ns),
        "frame_id": frame,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
        "arrows": [],
        "cubes": cubes or [],
        "spheres": spheres or [],
        "cylinders": [],
        "lines": [],
        "triangles": triangles or [],
        "texts": [],
        "models": [],
    }


def scene_update(entities: list[dict], deletions: list[dict] | None = None) -> dict:
    """foxglove.SceneUpdate."""
    return {"deletions": deletions or [], "entities": entities}


def point_cloud(
    points: np.ndarray, frame: str, rgba: np.ndarray | None = None, ns: int | None = None
) -> dict:
    """foxglove.PointCloud of (n, 3) float points, optional (n, 4) float RGBA in [0, 1].

    Points pack as float32 x, y, z (+ uint8 red, green, blue, alpha), base64 in JSON.
    """
    pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
    fields = [
        {"name": "x", "offset": 0, "type": 7},
        {"name": "y", "offset": 4, "type": 7},
        {"name": "z", "offset": 8, "type": 7},
    ]
    if rgba is None:
        packed = pts.tobytes()
        stride = 12
    else:
        dtype = np.dtype([("xyz", np.float32, 3), ("rgba", np.uint8, 4)])
        arr = np.empty(len(pts), dtype=dtype)
        arr["xyz"] = pts
        arr["rgba"] = np.clip(np.asarray(rgba, dtype=float) * 255.0 + 0.5, 0, 255).astype(np.uint8)
        packed = arr.tobytes()
        stride = 16
        fields += [
            {"name": "red", "offset": 12, "type": 1},
            {"name": "green", "offset": 13, "type": 1},
            {"name": "blue", "offset": 14, "type": 1},
            {"name": "alpha", "offset": 15, "type": 1},
        ]
    return {
        "timestamp": timestamp(ns),
        "frame_id": frame,
        "pose": pose(np.eye(4)),
        "point_stride": stride,
        "fields": fields,
        "data": base64.b64encode(packed).decode("ascii"),
    }


def decode_point_cloud(message: dict) -> np.ndarray:
    """(n, 3) float32 points of a foxglove.PointCloud written by ``point_cloud``."""
    raw = base64.b64decode(message["data"])
    stride = int(message["point_stride"])
    buf = np.frombuffer(raw, dtype=np.uint8).reshape(-1, stride)
    return buf[:, :12].copy().view(np.float32).reshape(-1, 3)


def log(level: str, message: str, name: str = "manip", ns: int | None = None) -> dict:
    """foxglove.Log."""
    return {
        "timestamp": timestamp(ns),
        "level": LOG_LEVELS.get(level, 0),
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    }
