"""World-relative trajectories (WRTs, paper section 3.3 and 4.1) and their set file.

A WRT is a fixed home pose of the hand in the world plus waypoints of the hand in the
(estimated) object's frame: executed for an estimated pose it is ``world_path``. Guarded
execution moves in straight lines (position lerp + slerp) between consecutive poses; the
path parameter u runs from 0 (home) to k (the last waypoint), u = i + t on segment i.

Kinds (section 4.1):

- ``goal``: the object's goal grasp for the hand from its grasp database (pregrasp →
  grasp, then close and lift);
- ``info``: generated automatically, fingers on pairs of nearly parallel faces (normals
  within ``parallel_tolerance_deg`` of antiparallel, separated by less than the hand's
  opening), approached from above or from the side, non-goal surfaces first;
- ``sweep``: one horizontal pass across the workspace at a low height, for a first
  contact under high uncertainty;
- ``reorient``: a grasp from above about the object's centre, then a turn by ``rotate``.

The set file (TOML, ``schema_version = 1``) holds every WRT of one object and hand, with
the object's ``input_hash`` so a remodelled object's WRTs are recognised as stale.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import tomli_w

from manipcli import atomic
from manipcli.config import WRTConfig
from manipcli.errors import BadInput
from manipcli.transforms import quat_wxyz_from_R, rot_x

SCHEMA_VERSION = 1
KINDS = ("goal", "info", "sweep", "reorient")


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class WRT:
    """One world-relative trajectory (see the module docstring)."""

    name: str  # "goal", "info-0", "sweep", "reorient+1.57"
    kind: str  # "goal" | "info" | "sweep" | "reorient"
    T_world_home: np.ndarray  # (4, 4) fixed home pose of the hand in the world frame
    waypoints: np.ndarray  # (k, 4, 4) T_obj_hand waypoints in the (estimated) object frame
    preshape: dict[str, float]  # finger joint positions at the start (spread included)
    close: bool = True  # close the fingers at the end (one by one, guarded)
    rotate: float = 0.0  # reorientation: yaw (rad) applied to the grasped object, then release
    lift: float = 0.0  # goal WRTs: lift height after closing (success test)
    cost: float = 1.0  # per-action cost for RRG-Info

    def __post_init__(self) -> None:
        if self.kind not in KINDS:
            raise ValueError(f"WRT kind must be one of {KINDS}, got {self.kind!r}")
        w = np.asarray(self.waypoints, dtype=float)
        if w.ndim != 3 or w.shape[1:] != (4, 4) or len(w) == 0:
            raise ValueError(f"waypoints must be (k, 4, 4) with k >= 1, got {w.shape}")
        object.__setattr__(self, "waypoints", w)
        object.__setattr__(self, "T_world_home", np.asarray(self.T_world_home, dtype=float))
        object.__setattr__(self, "preshape", {str(k): float(v) for k, v in self.preshape.items()})

    @property
    def k(self) -> int:
        """Number of waypoints: the path parameter runs over [0, k]."""
        return len(self.waypoints)

    def world_path(self, T_world_obj_est: np.ndarray) -> np.ndarray:
        """(k+1, 4, 4): the home pose, then ``T_world_obj_est @ waypoints``."""
        T = np.asarray(T_world_obj_est, dtype=float)
        return np.concatenate([self.T_world_home[None], T @ self.waypoints], axis=0)

    def to_dict(self) -> dict[str, Any]:
        """TOML/JSON-ready content (also what the table's input hash covers)."""
        return {
            "name": self.name,
            "kind": self.kind,
            "T_world_home": self.T_world_home.tolist(),
            "waypoints": self.waypoints.tolist(),
            "preshape": dict(sorted(self.preshape.items())),
            "close": bool(self.close),
            "rotate": float(self.rotate),
            "lift": float(self.lift),
            "cost": float(self.cost),
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> WRT:
        return cls(
            name=str(doc["name"]),
            kind=str(doc["kind"]),
            T_world_home=np.asarray(doc["T_world_home"], dtype=float),
            waypoints=np.asarray(doc["waypoints"], dtype=float),
            preshape={str(k): float(v) for k, v in doc.get("preshape", {}).items()},
            close=bool(doc.get("close", True)),
            rotate=float(doc.get("rotate", 0.0)),
            lift=float(doc.get("lift", 0.0)),
            cost=float(doc.get("cost", 1.0)),
        )


def interpolate_path(poses: np.ndarray, u: np.ndarray) -> np.ndarray:
    """Poses at path parameters ``u`` (n,) along ``poses`` (k+1, 4, 4): (n, 4, 4).

    Straight lines between consecutive poses: position lerp, rotation slerp (what guarded
    execution does). u is clipped to [0, k].
    """
    poses = np.asarray(poses, dtype=float)
    u = np.clip(np.asarray(u, dtype=float).ravel(), 0.0, len(poses) - 1)
    i = np.minimum(np.floor(u).astype(np.int64), max(len(poses) - 2, 0))
    t = (u - i)[:, None]
    out = np.tile(np.eye(4), (len(u), 1, 1))
    if len(poses) == 1:
        out[:] = poses[0]
        return out
    p0, p1 = poses[i, :3, 3], poses[i + 1, :3, 3]
    out[:, :3, 3] = (1.0 - t) * p0 + t * p1
    quats = np.array([quat_wxyz_from_R(T[:3, :3]) for T in poses])
    q0, q1 = quats[i], quats[i + 1]
    dot = np.sum(q0 * q1, axis=1)
    q1 = np.where(dot[:, None] < 0, -q1, q1)
    dot = np.abs(dot)
    angle = np.arccos(np.clip(dot, -1.0, 1.0))
    small = angle < 1e-6
    sin = np.where(small, 1.0, np.sin(angle))
    w0 = np.where(small, 1.0 - t[:, 0], np.sin((1.0 - t[:, 0]) * angle) / sin)
    w1 = np.where(small, t[:, 0], np.sin(t[:, 0] * angle) / sin)
    q = w0[:, None] * q0 + w1[:, None] * q1
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    out[:, :3, :3] = _R_from_quats(q)
    return out


def _R_from_quats(q: np.ndarray) -> np.ndarray:
    """(n, 4) (w, x, y, z) unit quaternions -> (n, 3, 3) rotations."""
    w, x, y, z = q.T
    return np.stack(
        [
            np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
            np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
            np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1),
        ],
        axis=1,
    )


# --------------------------------------------------------------------------------------
# configuration


# WRTConfig (home pose, costs per kind, counts and distances) lives in manipcli.config as
# the section tactile.wrt; re-exported here.


# --------------------------------------------------------------------------------------
# hand helpers (the contract of plugins/hands/barrett.py)


def open_joints(hand: Any, preshape: dict[str, float] | None = None) -> np.ndarray:
    """(len(joint_names),) joint vector: every finger open, then ``preshape`` applied."""
    names = list(hand.joint_names)
    q = np.zeros(len(names))
    for f in range(len(hand.finger_chains)):
        first = np.asarray(hand.closing_path(f, 2), dtype=float)[0]
        for j in hand.finger_chains[f]:
            q[names.index(j)] = first[names.index(j)]
    for key, value in (preshape or {}).items():
        if key in names:
            q[names.index(key)] = float(value)
    return q


def hand_points(hand: Any, q: np.ndarray, spacing: float) -> dict[str, np.ndarray]:
    """Surface points of every link in the hand frame at joints ``q``: link -> (m, 3)."""
    fk = hand.forward_kinematics(np.asarray(q, dtype=float))
    out = {}
    for link, pts in hand.surface_points(spacing).items():
        T = fk[link]
        out[link] = np.asarray(pts, dtype=float) @ T[:3, :3].T + T[:3, 3]
    return out


def _hand_reach(hand: Any, preshape: dict[str, float] | None) -> tuple[float, float]:
    """(fingertip reach along +z, palm front z) of the open hand, from its surface points."""
    pts = hand_points(hand, open_joints(hand, preshape), 0.01)
    finger_links = _finger_links(hand)
    fingers = np.concatenate([p for k, p in pts.items() if k in finger_links] or [np.zeros((1, 3))])
    palm = np.concatenate(
        [p for k, p in pts.items() if k not in finger_links] or [np.zeros((1, 3))]
    )
    return float(fingers[:, 2].max()), float(palm[:, 2].max())


def _finger_links(hand: Any) -> set[str]:
    """Links that move with some finger's joints (found by moving them)."""
    names = list(hand.joint_names)
    q0 = open_joints(hand)
    fk0 = hand.forward_kinematics(q0)
    out: set[str] = set()
    for f in range(len(hand.finger_chains)):
        q1 = q0.copy()
        last = np.asarray(hand.closing_path(f, 2), dtype=float)[-1]
        for j in hand.finger_chains[f]:
            q1[names.index(j)] = last[names.index(j)]
        fk1 = hand.forward_kinematics(q1)
        out |= {k for k in fk0 if not np.allclose(fk0[k], fk1[k], atol=1e-9)}
    return out


def _hand_opening(hand: Any) -> float:
    return float(getattr(hand, "max_opening", 0.1))


# --------------------------------------------------------------------------------------
# generation


def _home(config: WRTConfig) -> np.ndarray:
    T = np.eye(4)
    T[:3, :3] = rot_x(math.pi)  # pointing down
    T[:3, 3] = config.home_xyz
    return T


def _frame(z: np.ndarray, y: np.ndarray, origin: np.ndarray) -> np.ndarray:
    """(4, 4) hand pose with approach axis ``z`` and closing axis ``y`` (orthogonalised)."""
    z = np.asarray(z, float) / np.linalg.norm(z)
    y = np.asarray(y, float) - np.dot(y, z) * z
    y /= np.linalg.norm(y)
    T = np.eye(4)
    T[:3, :3] = np.column_stack([np.cross(y, z), y, z])
    T[:3, 3] = origin
    return T


def _approach(T_obj_hand: np.ndarray, distance: float) -> np.ndarray:
    """(2, 4, 4): the pose moved back along its own -z by ``distance``, then the pose."""
    pre = T_obj_hand.copy()
    pre[:3, 3] -= distance * T_obj_hand[:3, 2]
    return np.stack([pre, T_obj_hand])


def from_above(waypoints: np.ndarray, model: Any, hand: Any) -> np.ndarray:
    """The waypoints, preceded by the first one raised clear of the object when it is low.

    Every WRT starts from the fixed home pose, and a straight move from there to a
    pregrasp beside the object (a side grasp's) can sweep the fingers through it. Coming
    down onto the first waypoint from above, with the whole open hand higher than the
    object's top (fingertip reach plus 3 cm), keeps that first segment free of the object
    whatever the estimate. (n, 4, 4) → (n or n + 1, 4, 4).
    """
    reach, _ = _hand_reach(hand, None)
    safe = float(np.asarray(model.mesh().bounds)[1, 2]) + reach + 0.03
    w = np.asarray(waypoints, dtype=float)
    if w[0, 2, 3] >= safe - 1e-9:
        return w
    via = w[0].copy()
    via[2, 3] = safe
    return np.concatenate([via[None], w])


def goal_grasp(database: Any, hand_name: str, object_name: str):
    """The goal grasp of ``hand_name`` in a ``GraspDatabase`` (verified ones first).

    Raises ``BadInput`` naming the command that records one when there is none.
    """
    grasps = [] if database is None else database.for_hand(hand_name)
    if not grasps:
        raise BadInput(
            f"object '{object_name}' has no goal grasp for the hand '{hand_name}'",
            f"record one with `manip record-grasp {object_name} --hand {hand_name} "
            f'--grasp "x y z roll pitch yaw" --verify`',
        )
    verified = [g for g in grasps if g.verified]
    return (verified or grasps)[0]


def goal_wrt(model: Any, hand: Any, database: Any, config: WRTConfig | None = None) -> WRT:
    """The goal WRT: home → (above the pregrasp →) the goal grasp's pregrasp → its grasp,
    close, lift (``from_above``)."""
    config = config or WRTConfig()
    g = goal_grasp(database, hand.name, model.name)
    lifts = np.asarray(g.postgrasp_lifts, dtype=float).reshape(-1, 3)
    lift = float(lifts[:, 2].max()) if len(lifts) else config.lift
    return WRT(
        name="goal",
        kind="goal",
        T_world_home=_home(config),
        waypoints=from_above(np.stack([g.T_obj_pregrasp, g.T_obj_grasp]), model, hand),
        preshape=dict(g.preshape),
        close=True,
        lift=lift,
        cost=config.costs.get("goal", 1.0),
    )


@dataclass
class _Patch:
    normal: np.ndarray  # (3,) unit, outward, horizontal
    offset: float  # n · x of the plane
    area: float
    tangent_range: tuple[float, float]  # along t = z × n
    z_range: tuple[float, float]


def _patches(mesh: Any, tolerance_deg: float) -> list[_Patch]:
    """Planar-ish patches of the mesh with horizontal outward normals.

    Faces are binned by the azimuth of their normal (bins of ``tolerance_deg``/2) and,
    within a bin, by the plane offset (1 cm), so that the inside and the outside of a mug
    are different patches.
    """
    normals = np.asarray(mesh.face_normals, dtype=float)
    areas = np.asarray(mesh.area_faces, dtype=float)
    centres = np.asarray(mesh.triangles_center, dtype=float)
    tri = np.asarray(mesh.triangles, dtype=float)
    horizontal = np.abs(normals[:, 2]) < math.sin(math.radians(tolerance_deg))
    width = math.radians(tolerance_deg) / 2.0
    nbins = max(int(round(2 * math.pi / width)), 4)
    az = np.arctan2(normals[:, 1], normals[:, 0])
    abin = np.floor((az + math.pi) / (2 * math.pi) * nbins).astype(int) % nbins
    out: list[_Patch] = []
    for b in np.unique(abin[horizontal]):
        sel = np.nonzero(horizontal & (abin == b))[0]
        n = (normals[sel] * areas[sel, None]).sum(0)
        n[2] = 0.0
        if np.linalg.norm(n) < 1e-12:
            continue
        n /= np.linalg.norm(n)
        offsets = centres[sel] @ n
        keys = np.round(offsets / 0.01).astype(int)
        t = np.cross([0.0, 0.0, 1.0], n)
        for key in np.unique(keys):
            s = sel[keys == key]
            verts = tri[s].reshape(-1, 3)
            along = verts @ t
            out.append(
                _Patch(
                    normal=n,
                    offset=float((offsets[keys == key] * areas[s]).sum() / areas[s].sum()),
                    area=float(areas[s].sum()),
                    tangent_range=(float(along.min()), float(along.max())),
                    z_range=(float(verts[:, 2].min()), float(verts[:, 2].max())),
                )
            )
    return out


def parallel_face_pairs(
    mesh: Any, max_separation: float, tolerance_deg: float = 15.0, min_area: float = 1e-4
) -> list[tuple[_Patch, _Patch, float]]:
    """Pairs of nearly antiparallel horizontal-normal patches closer than ``max_separation``.

    Returns (a, b, separation) with a's normal within ``tolerance_deg`` of -b's, the
    planes' separation ``n_a · (c_a - c_b)`` in (0, max_separation], and overlapping extents
    along the face tangent and in height. Largest common area first.
    """
    patches = [p for p in _patches(mesh, tolerance_deg) if p.area >= min_area]
    cos_tol = math.cos(math.radians(tolerance_deg))
    pairs = []
    for i, a in enumerate(patches):
        for b in patches[i + 1 :]:
            if float(a.normal @ b.normal) > -cos_tol:
                continue
            sep = a.offset + b.offset  # n_a·c_a - n_a·c_b with n_b ≈ -n_a
            if not 0.0 < sep <= max_separation:
                continue
            # tangent of b is -t_a (t = z × n), so b's range flips sign
            lo = max(a.tangent_range[0], -b.tangent_range[1])
            hi = min(a.tangent_range[1], -b.tangent_range[0])
            zlo, zhi = max(a.z_range[0], b.z_range[0]), min(a.z_range[1], b.z_range[1])
            # (3 mm: a facet strip of a cylinder is narrow, the pair still holds a finger)
            if hi - lo < 0.003 or zhi - zlo < 0.005:
                continue
            pairs.append((a, b, sep))
    pairs.sort(key=lambda p: -min(p[0].area, p[1].area))
    return pairs


def info_wrts(
    model: Any, hand: Any, config: WRTConfig | None = None, goal: WRT | None = None
) -> list[WRT]:
    """Information WRTs on nearly parallel face pairs (section 4.1), at most ``info_count``.

    For each pair: contact points across the common extent (a quarter in from each end,
    and the middle), fingers closing along the pair's normal, approached from above
    (fingertips at the contact height) or from the side (fingertips a little inside the
    near end). Candidates far from the goal grasp come first; then a greedy farthest-point
    choice keeps them diverse.
    """
    config = config or WRTConfig()
    mesh = model.mesh()
    opening = _hand_opening(hand) - 2 * config.finger_clearance
    reach, palm_front = _hand_reach(hand, None)
    # fingertip pads sit a little before the tip
    pad = min(0.015, 0.3 * max(reach - palm_front, 0.0))
    top = float(model.bounds[1, 2])
    candidates: list[np.ndarray] = []
    for a, b, _ in parallel_face_pairs(mesh, opening, config.parallel_tolerance_deg):
        n = a.normal
        t = np.cross([0.0, 0.0, 1.0], n)
        lo = max(a.tangent_range[0], -b.tangent_range[1])
        hi = min(a.tangent_range[1], -b.tangent_range[0])
        zlo, zhi = max(a.z_range[0], b.z_range[0]), min(a.z_range[1], b.z_range[1])
        mid_n = 0.5 * (a.offset - b.offset)  # plane midway between the faces, along n
        for frac in (0.25, 0.5, 0.75):
            s = lo + frac * (hi - lo)
            z_c = max(zlo + 0.6 * (zhi - zlo), zlo + 0.01)
            # from above: fingertips (minus the pad) at z_c, palm clear of the top
            z_hand = max(z_c + reach - pad, top + 0.01 + palm_front)
            origin = mid_n * n + s * t
            origin[2] = z_hand
            candidates.append(_frame([0, 0, -1], n, origin))
        # from the side (along -t, from the +t end), fingertips 2 cm inside the end
        for sign in (1.0, -1.0):
            end = hi if sign > 0 else lo
            z_c = max(0.5 * (zlo + zhi), 0.03)
            tip = mid_n * n + (end - sign * 0.02) * t
            tip[2] = z_c
            z_axis = -sign * t
            origin = tip - (reach - pad) * z_axis
            candidates.append(_frame(z_axis, n, origin))
    if not candidates or config.info_count == 0:
        return []
    pos = np.array([c[:3, 3] for c in candidates])
    app = np.array([c[:3, 2] for c in candidates])
    if goal is not None:
        g = goal.waypoints[-1]
        score = np.linalg.norm(pos - g[:3, 3], axis=1) + 0.05 * (1.0 - app @ g[:3, 2])
    else:
        score = np.zeros(len(candidates))
    chosen = [int(np.argmax(score))]
    while len(chosen) < min(config.info_count, len(candidates)):
        d = np.min(
            np.linalg.norm(pos[:, None] - pos[chosen][None], axis=2)
            + 0.05 * (1.0 - app @ app[chosen].T),
            axis=1,
        )
        d[chosen] = -np.inf
        chosen.append(int(np.argmax(d + 0.1 * score)))
    return [
        WRT(
            name=f"info-{i}",
            kind="info",
            T_world_home=_home(config),
            waypoints=from_above(_approach(candidates[c], config.approach_distance), model, hand),
            preshape={},
            close=True,
            cost=config.costs.get("info", 1.0),
        )
        for i, c in enumerate(chosen)
    ]


def sweep_wrt(model: Any, hand: Any, config: WRTConfig | None = None) -> WRT:
    """A horizontal sweep along the object's x axis at a low height, hand pointing down.

    The fingers close along the world y axis and are open, so the swept band is as wide
    as the open hand; fingertips ``sweep_height`` above the table. No closing at the end.
    """
    config = config or WRTConfig()
    reach, _ = _hand_reach(hand, None)
    L = config.sweep_half_length + 0.5 * float(np.max(model.extents[:2]))
    z = config.sweep_height + reach
    start = _frame([0, 0, -1], [0, 1, 0], [-L, 0.0, z])
    end = _frame([0, 0, -1], [0, 1, 0], [L, 0.0, z])
    high = start.copy()
    high[2, 3] = max(z, float(model.bounds[1, 2]) + reach + 0.05)
    return WRT(
        name="sweep",
        kind="sweep",
        T_world_home=_home(config),
        waypoints=np.stack([high, start, end]),
        preshape={},
        close=False,
        cost=config.costs.get("sweep", 1.0),
    )


def reorient_wrt(
    model: Any, hand: Any, config: WRTConfig | None = None, angle: float | None = None
) -> WRT:
    """Grasp from above about the object's centre (closing across its narrower side), turn.

    The fingertips reach to mid-height; ``rotate`` is the yaw applied to the grasped object.
    """
    config = config or WRTConfig()
    angle = config.reorient_angle if angle is None else float(angle)
    reach, palm_front = _hand_reach(hand, None)
    top = float(model.bounds[1, 2])
    z_c = 0.5 * (model.bounds[0, 2] + top)
    z_hand = max(z_c + reach - 0.01, top + palm_front + 0.01)
    across = [0.0, 1.0, 0.0] if model.extents[0] >= model.extents[1] else [1.0, 0.0, 0.0]
    centre = np.array([model.center_of_mass[0], model.center_of_mass[1], z_hand])
    grasp = _frame([0, 0, -1], across, centre)
    return WRT(
        name=f"reorient{angle:+.2f}",
        kind="reorient",
        T_world_home=_home(config),
        waypoints=from_above(_approach(grasp, config.approach_distance), model, hand),
        preshape={},
        close=True,
        rotate=angle,
        cost=config.costs.get("reorient", 1.0),
    )


def generate_wrts(
    model: Any, hand: Any, database: Any, config: WRTConfig | None = None
) -> list[WRT]:
    """Every WRT of an object for a hand: goal, info-*, sweep, reorient (in that order).

    ``database``: the object's ``GraspDatabase`` (or None); ``BadInput`` without a goal
    grasp for the hand.
    """
    config = config or WRTConfig()
    goal = goal_wrt(model, hand, database, config)
    return [
        goal,
        *info_wrts(model, hand, config, goal),
        sweep_wrt(model, hand, config),
        reorient_wrt(model, hand, config),
    ]


# --------------------------------------------------------------------------------------
# the set file


@dataclass
class WRTSet:
    """The WRTs of one object and hand, as stored in their set file."""

    object: str
    object_hash: str
    hand: str
    wrts: list[WRT] = field(default_factory=list)
    schema_version: int = SCHEMA_VERSION

    def get(self, name: str) -> WRT:
        from manipcli.errors import unknown

        for w in self.wrts:
            if w.name == name:
                return w
        raise unknown(f"WRT of '{self.object}'", name, [w.name for w in self.wrts])

    def is_stale(self, input_hash: str) -> bool:
        """True when the object model changed since these WRTs were generated."""
        return self.object_hash != input_hash


def save_wrts(wrt_set: WRTSet, path: Path | str) -> Path:
    """Write the set file atomically; the path."""
    names = [w.name for w in wrt_set.wrts]
    if len(set(names)) != len(names):
        raise ValueError(f"WRT names must be unique, got {names}")
    doc = {
        "schema_version": SCHEMA_VERSION,
        "object": wrt_set.object,
        "object_hash": wrt_set.object_hash,
        "hand": wrt_set.hand,
        "wrt": [w.to_dict() for w in wrt_set.wrts],
    }
    return atomic.write_text(Path(path), tomli_w.dumps(doc))


def load_wrts(path: Path | str) -> WRTSet:
    """Read a set file; ``BadInput`` when it is missing, corrupt or of another version."""
    path = Path(path)
    fix = "regenerate it with `manip precompute-wrt OBJECT --hand HAND`"
    if not path.is_file():
        raise BadInput(f"WRT file {path} does not exist", fix)
    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise BadInput(f"WRT file {path} is not valid TOML ({exc})", fix) from None
    version = doc.get("schema_version")
    if version != SCHEMA_VERSION:
        raise BadInput(
            f"WRT file {path} has schema_version {version!r}, this manip reads {SCHEMA_VERSION}",
            fix,
        )
    try:
        wrts = [WRT.from_dict(w) for w in doc.get("wrt", [])]
        return WRTSet(
            object=str(doc["object"]),
            object_hash=str(doc["object_hash"]),
            hand=str(doc["hand"]),
            wrts=wrts,
        )
    except (KeyError, ValueError, TypeError) as exc:
        raise BadInput(f"WRT file {path} is invalid ({type(exc).__name__}: {exc})", fix) from None


__all__ = [
    "WRT",
    "WRTConfig",
    "WRTSet",
    "generate_wrts",
    "goal_grasp",
    "goal_wrt",
    "info_wrts",
    "interpolate_path",
    "load_wrts",
    "open_joints",
    "parallel_face_pairs",
    "reorient_wrt",
    "save_wrts",
    "sweep_wrt",
    "hand_points",
]
