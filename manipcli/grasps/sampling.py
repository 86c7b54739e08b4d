"""Grasp candidates: explicit poses typed by the user, and antipodal sampling on a mesh.

Hand frame (``manipcli.extension_points.Hand``): +z is the approach direction, the
fingers close along ±y, the origin is at the palm; the fingertip centre is
``finger_depth`` along +z. A pregrasp is the grasp moved back along its own -z.

Antipodal sampling (after the classic parallel-jaw sampler of Dex-Net/GPD): a point p1
is drawn on the surface, a ray is cast from it into the object along its inward normal,
and the exit point p2 closes the pair when its normal lies in the friction cone of the
line p1→p2 and the pair is narrower than the hand opens. The hand is placed with its
closing axis on that line, the fingertip centre at the pair's midpoint, and its
approach perpendicular to the line at an angle drawn about it, preferring approaches
from straight above, never from below. A candidate is kept only if a box proxy of the
hand (palm and two open fingers, slightly inflated) clears the object and the table
(z = 0 of the object frame) at the grasp, along the approach, and at the pregrasp; it
is then slid forward along the approach as far as it stays clear (up to
``finger_depth``), so that the fingers hold the object with their whole pads rather
than with their tips at an edge.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import trimesh

from manipcli.errors import BadInput
from manipcli.transforms import T_from_xyz_rpy


def parse_grasp(text: str) -> np.ndarray:
    """(4, 4) ``T_obj_grasp`` of ``"x y z roll pitch yaw"`` (metres, radians; commas ok).

    ``BadInput`` for anything but six finite numbers.
    """
    fix = 'write --grasp "x y z roll pitch yaw" (metres and radians, e.g. "0 0 0.1 3.1416 0 0")'
    parts = [p for p in re.split(r"[\s,]+", str(text).strip()) if p]
    if len(parts) != 6:
        raise BadInput(f"--grasp '{text}' has {len(parts)} numbers, expected 6", fix)
    try:
        values = [float(p) for p in parts]
    except ValueError:
        bad = next(p for p in parts if not _is_float(p))
        raise BadInput(f"--grasp '{text}': '{bad}' is not a number", fix) from None
    if not all(np.isfinite(values)):
        raise BadInput(f"--grasp '{text}' contains NaN or infinite values", fix)
    return T_from_xyz_rpy(values[:3], values[3:])


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


#: where a pregrasp lies from its grasp (``pregrasp_from_grasp``)
PREGRASP_SOURCES = ("approach", "above")


def pregrasp_from_grasp(
    T_obj_grasp: np.ndarray, pregrasp_offset: float, source: str = "approach"
) -> np.ndarray:
    """(4, 4) pregrasp ``pregrasp_offset`` m from the grasp: moved back along the hand's
    own -z (``source`` "approach"), or raised straight up in the object frame ("above"),
    so that the hand comes straight down onto a tilted grasp."""
    if not np.isfinite(pregrasp_offset) or pregrasp_offset <= 0:
        raise BadInput(
            f"pregrasp offset {pregrasp_offset} must be a positive distance in metres",
            "give --pregrasp-offset D with D > 0, e.g. 0.1",
        )
    if source not in PREGRASP_SOURCES:
        raise BadInput(
            f"unknown pregrasp direction {source!r}",
            f"use one of: {', '.join(PREGRASP_SOURCES)}",
        )
    T = np.asarray(T_obj_grasp, dtype=float)
    if source == "above":
        up = T.copy()
        up[2, 3] += float(pregrasp_offset)
        return up
    back = np.eye(4)
    back[2, 3] = -float(pregrasp_offset)
    return T @ back


def explicit_grasp(
    text: str, pregrasp_offset: float, source: str = "approach"
) -> tuple[np.ndarray, np.ndarray]:
    """(``T_obj_grasp``, ``T_obj_pregrasp``), each (4, 4), of an explicit ``--grasp``."""
    T = parse_grasp(text)
    return T, pregrasp_from_grasp(T, pregrasp_offset, source)


# --------------------------------------------------------------------------------------
# Hand proxy for collision checks


@dataclass(frozen=True)
class HandProxy:
    """Boxes approximating the open hand: ``sizes`` (k, 3) full side lengths, ``poses``
    (k, 4, 4) ``T_hand_box`` of each box centre."""

    sizes: np.ndarray
    poses: np.ndarray

    @staticmethod
    def default(max_opening: float, finger_depth: float) -> HandProxy:
        """A generic parallel gripper: two 15 mm fingers reaching 1.2 × ``finger_depth``
        past the palm, and a 50 mm palm spanning both fingers."""
        length = 1.2 * finger_depth
        thick, width = 0.015, 0.022
        palm = np.array([0.06, max_opening + 2 * thick + 0.01, 0.05])
        return HandProxy.from_boxes(
            [
                (palm, [0.0, 0.0, -0.5 * palm[2]]),
                ((width, thick, length), [0.0, 0.5 * max_opening + 0.5 * thick, 0.5 * length]),
                ((width, thick, length), [0.0, -0.5 * max_opening - 0.5 * thick, 0.5 * length]),
            ]
        )

    @staticmethod
    def from_boxes(boxes: list[tuple[Any, Any]]) -> HandProxy:
        """From a list of (size (3,), centre (3,) in the hand frame) axis-aligned boxes."""
        sizes = np.array([np.asarray(s, dtype=float) for s, _ in boxes])
        poses = np.tile(np.eye(4), (len(boxes), 1, 1))
        poses[:, :3, 3] = [np.asarray(c, dtype=float) for _, c in boxes]
        return HandProxy(sizes=sizes, poses=poses)

    @staticmethod
    def for_hand(hand: Any) -> HandProxy:
        """The hand's own ``collision_boxes()`` if it has one, else ``default``."""
        boxes = getattr(hand, "collision_boxes", None)
        if callable(boxes):
            return HandProxy.from_boxes(boxes())
        return HandProxy.default(hand.max_opening, hand.finger_depth)

    def inflated(self, margin: float) -> HandProxy:
        return HandProxy(sizes=self.sizes + 2.0 * margin, poses=self.poses)

    def corners(self, T_obj_hand: np.ndarray) -> np.ndarray:
        """(8k, 3) box corners in the object frame with the hand at ``T_obj_hand``."""
        signs = np.array([[sx, sy, sz] for sx in (-1, 1) for sy in (-1, 1) for sz in (-1, 1)])
        out = []
        for size, T in zip(self.sizes, self.poses, strict=True):
            local = 0.5 * signs * size
            T_obj_box = T_obj_hand @ T
            out.append(local @ T_obj_box[:3, :3].T + T_obj_box[:3, 3])
        return np.concatenate(out)


class CollisionChecker:
    """Hand proxy against an object mesh (python-fcl) and the table plane z = ``table_z``."""

    def __init__(
        self,
        mesh: trimesh.Trimesh,
        proxy: HandProxy,
        table_z: float = 0.0,
        table_margin: float = 0.003,
    ) -> None:
        import fcl

        self._fcl = fcl
        bvh = fcl.BVHModel()
        bvh.beginModel(len(mesh.vertices), len(mesh.faces))
        bvh.addSubModel(np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int32))
        bvh.endModel()
        self._object = fcl.CollisionObject(bvh, fcl.Transform())
        self._boxes = [fcl.CollisionObject(fcl.Box(*s), fcl.Transform()) for s in proxy.sizes]
        self.proxy = proxy
        self.table_z = table_z
        self.table_margin = table_margin

    def hits_object(self, T_obj_hand: np.ndarray) -> bool:
        fcl = self._fcl
        request = fcl.CollisionRequest()
        for box, T in zip(self._boxes, self.proxy.poses, strict=True):
            T_obj_box = T_obj_hand @ T
            box.setTransform(fcl.Transform(T_obj_box[:3, :3], T_obj_box[:3, 3]))
            if fcl.collide(box, self._object, request, fcl.CollisionResult()):
                return True
        return False

    def hits_table(self, T_obj_hand: np.ndarray) -> bool:
        return bool(np.min(self.proxy.corners(T_obj_hand)[:, 2]) < self.table_z + self.table_margin)


# --------------------------------------------------------------------------------------
# Antipodal sampling


@dataclass
class AntipodalSamples:
    """Result of ``sample_antipodal``.

    ``T_obj_grasp``: (m, 4, 4) hand poses; ``contacts``: (m, 2, 3) the sampled contact
    pairs; ``widths``: (m,) their distances; ``slides``: (m,) how far each hand was slid
    forward along its approach past the pair (fingertip centre = pair midpoint + slide
    × approach); ``rejected``: reason → count of the candidates thrown away on the way
    (pairs and hand placements).
    """

    T_obj_grasp: np.ndarray
    contacts: np.ndarray
    widths: np.ndarray
    slides: np.ndarray
    rejected: dict[str, int] = field(default_factory=dict)
    tried_points: int = 0


def sample_surface(
    mesh: trimesh.Trimesh, n: int, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) points uniformly on the surface (area-weighted) and (n,) their face indices."""
    areas = np.asarray(mesh.area_faces, dtype=float)
    faces = rng.choice(len(areas), size=n, p=areas / areas.sum())
    r = rng.random((n, 2))
    flip = r.sum(axis=1) > 1.0  # fold the unit square onto the triangle
    r[flip] = 1.0 - r[flip]
    tri = np.asarray(mesh.triangles)[faces]
    points = tri[:, 0] + r[:, :1] * (tri[:, 1] - tri[:, 0]) + r[:, 1:] * (tri[:, 2] - tri[:, 0])
    return points, faces


def _perpendicular_basis(axis: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Two unit vectors (u, v) with (u, v, axis) right-handed; u as horizontal as can be."""
    up = np.array([0.0, 0.0, 1.0])
    u = np.cross(up, axis)
    if np.linalg.norm(u) < 1e-6:  # vertical axis: any horizontal u
        u = np.cross(np.array([1.0, 0.0, 0.0]), axis)
    u /= np.linalg.norm(u)
    v = np.cross(axis, u)
    return u, v


def hand_pose(
    center: np.ndarray, closing_axis: np.ndarray, approach: np.ndarray, finger_depth: float
) -> np.ndarray:
    """(4, 4) ``T_obj_hand`` with y along ``closing_axis``, z along ``approach`` and the
    fingertip centre (``finger_depth`` along z) at ``center``."""
    y = closing_axis / np.linalg.norm(closing_axis)
    z = approach - y * float(approach @ y)
    z /= np.linalg.norm(z)
    x = np.cross(y, z)
    T = np.eye(4)
    T[:3, 0], T[:3, 1], T[:3, 2] = x, y, z
    T[:3, 3] = center - finger_depth * z
    return T


def sample_antipodal(
    mesh: trimesh.Trimesh,
    hand_max_opening: float,
    finger_depth: float,
    n: int,
    rng: np.random.Generator,
    friction_cone: float,
    *,
    proxy: HandProxy | None = None,
    pregrasp_offset: float = 0.10,
    clearance: float = 0.003,
    collision_margin: float = 0.002,
    table_z: float = 0.0,
    approaches_per_pair: int = 12,
    max_points: int | None = None,
    min_separation: float = 0.005,
) -> AntipodalSamples:
    """Up to ``n`` collision-free antipodal grasps on ``mesh`` (object frame, table z = 0).

    ``friction_cone`` is the friction coefficient μ of the cones (half-angle atan μ);
    a pair is kept if it is wider than 2 mm and narrower than ``hand_max_opening`` −
    2 × ``clearance``. For each pair the straight-down approach is tried first, then
    ``approaches_per_pair`` − 1 angles about the contact line drawn from ``rng`` within
    ±90° of it; approaches pointing upwards (from under the object) are never used.
    Hand poses closer than ``min_separation`` m and 0.1 rad to an accepted one are
    skipped, for variety. Deterministic given ``rng``; fewer than ``n`` only if ``max_points``
    (default 200 n) surface points do not yield more.
    """
    if n <= 0:
        return AntipodalSamples(np.zeros((0, 4, 4)), np.zeros((0, 2, 3)), np.zeros(0), np.zeros(0))
    proxy = proxy if proxy is not None else HandProxy.default(hand_max_opening, finger_depth)
    checker = CollisionChecker(mesh, proxy.inflated(collision_margin), table_z=table_z)
    cos_cone = np.cos(np.arctan(friction_cone))
    max_width = hand_max_opening - 2.0 * clearance
    max_points = max_points if max_points is not None else 200 * n
    rejected: dict[str, int] = {}

    def reject(reason: str) -> None:
        rejected[reason] = rejected.get(reason, 0) + 1

    poses: list[np.ndarray] = []
    contacts: list[np.ndarray] = []
    widths: list[float] = []
    slides: list[float] = []
    tried = 0
    batch = max(4 * n, 64)
    while len(poses) < n and tried < max_points:
        m = min(batch, max_points - tried)
        points, faces = sample_surface(mesh, m, rng)
        normals = np.asarray(mesh.face_normals)[faces]
        # start just inside the surface so the ray does not re-hit its own face
        origins = points - 1e-5 * normals
        hit_loc, hit_ray, hit_tri = mesh.ray.intersects_location(
            origins, -normals, multiple_hits=False
        )
        exit_point = np.full((m, 3), np.nan)
        exit_face = np.full(m, -1)
        exit_point[hit_ray] = hit_loc
        exit_face[hit_ray] = hit_tri
        # offsets from the straight-down approach; beyond ±π/2 it would point upwards
        phis = rng.uniform(-0.5 * np.pi, 0.5 * np.pi, size=(m, approaches_per_pair - 1))
        for i in range(m):
            if len(poses) >= n:
                break
            tried += 1
            if exit_face[i] < 0:
                reject("no opposite surface")
                continue
            p1, p2 = points[i], exit_point[i]
            width = float(np.linalg.norm(p2 - p1))
            if width < 0.002:
                reject("too thin")
                continue
            if width > max_width:
                reject("wider than the hand opens")
                continue
            axis = (p2 - p1) / width
            if float(np.asarray(mesh.face_normals)[exit_face[i]] @ axis) < cos_cone:
                reject("outside the friction cone")
                continue
            pose = _place_hand(
                p1, p2, axis, phis[i], finger_depth, pregrasp_offset, checker, reject
            )
            if pose is None:
                continue
            if any(_close(pose, q, min_separation) for q in poses):
                reject("too close to another grasp")
                continue
            poses.append(pose)
            contacts.append(np.stack([p1, p2]))
            widths.append(width)
            tip = pose[:3, 3] + finger_depth * pose[:3, 2]
            slides.append(float((tip - 0.5 * (p1 + p2)) @ pose[:3, 2]))
    return AntipodalSamples(
        T_obj_grasp=np.array(poses).reshape(-1, 4, 4),
        contacts=np.array(contacts).reshape(-1, 2, 3),
        widths=np.array(widths),
        slides=np.array(slides),
        rejected=rejected,
        tried_points=tried,
    )


def _place_hand(
    p1: np.ndarray,
    p2: np.ndarray,
    axis: np.ndarray,
    phis: np.ndarray,
    finger_depth: float,
    pregrasp_offset: float,
    checker: CollisionChecker,
    reject: Any,
) -> np.ndarray | None:
    """The first collision-free hand pose on the pair (p1, p2), or None."""
    u, v = _perpendicular_basis(axis)
    down = np.array([0.0, 0.0, -1.0])
    # angle of the most downward approach perpendicular to the axis, tried first
    phi_down = np.arctan2(down @ v, down @ u)
    center = 0.5 * (p1 + p2)
    for phi in [phi_down, *(phi_down + phis)]:
        approach = np.cos(phi) * u + np.sin(phi) * v
        if approach[2] > 1e-6:
            reject("approach from below")
            continue
        T = hand_pose(center, axis, approach, finger_depth)
        # the approach segment: grasp, three points on the way, pregrasp
        path = [pregrasp_from_grasp(T, s * pregrasp_offset) for s in (0.25, 0.5, 0.75, 1.0)]
        if any(checker.hits_table(P) for P in [T, *path]):
            reject("hand hits the table")
            continue
        if checker.hits_object(T) or any(checker.hits_object(P) for P in path):
            reject("hand collides with the object")
            continue
        return _deepen(T, finger_depth, checker)
    return None


def _deepen(
    T: np.ndarray, max_slide: float, checker: CollisionChecker, step: float = 0.005
) -> np.ndarray:
    """Slide a collision-free hand pose forward along its approach while it stays free.

    A pair sampled near an edge would otherwise be pinched by the fingertips only; the
    deeper the fingers reach, the larger the contact patches. The fingers' closing line
    stays parallel to the pair's, so on flat faces the contacts stay on the same faces.
    """
    best = T
    for k in range(1, int(max_slide / step) + 1):
        forward = T @ _translation_z(k * step)
        if checker.hits_object(forward) or checker.hits_table(forward):
            break
        best = forward
    return best


def _translation_z(d: float) -> np.ndarray:
    out = np.eye(4)
    out[2, 3] = d
    return out


def _close(T_a: np.ndarray, T_b: np.ndarray, distance: float) -> bool:
    if np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]) > distance:
        return False
    cos = np.clip((np.trace(T_a[:3, :3].T @ T_b[:3, :3]) - 1.0) / 2.0, -1.0, 1.0)
    return bool(np.arccos(cos) < 0.1)
