"""The grasp database: ``grasps/<object>.toml``, the grasps recorded for one object.

After the conveyor paper (section IV-A): each grasp is a pregrasp and grasp pose of the
hand in the object's frame, paired with a set of postgrasp lifts (translations above
the grasp, the same for every grasp of an object), a finger preshape, and a goal
region: how far the object's planar pose (x, y, θ) may be off while the grasp still
works, with θ wrapped by the object's rotational symmetry.

File layout (TOML, ``schema_version = 1``)::

    schema_version = 1
    object = "box"
    object_hash = "…"            # the model's input_hash when the grasps were recorded

    [[grasp]]
    name = "g0"                  # unique per object
    hand = "parallel-jaw"
    source = "explicit"          # or "sampled"
    verified = true
    T_obj_grasp = [[…4…], [], [], []]
    T_obj_pregrasp = [[…], …]
    postgrasp_lifts = [[0.0, 0.0, 0.05], …]   # world-frame translations above the grasp (m)
    [grasp.preshape]             # finger joint → position
    finger_joint1 = 0.04
    [grasp.goal_region]          # half-widths (m, m, rad); theta_period 0: yaw is free (C∞)
    x = 0.01
    y = 0.01
    theta = 0.15
    theta_period = 3.14159…
    [grasp.goal_region.tolerated]  # optional, measured: the errors tried and which held
    x = [-0.02, …]               # evenly spaced (m); y likewise; theta (rad), [0.0] for C∞
    ok = "ff3c…"                 # hex of the bits of the (nx, ny, nθ) grid, C order
    [grasp.verification]         # only when verified: lift reached (m), slip in the hand (mm)
    lift = 0.149
    slip_mm = 0.4

Files are written atomically (a ``.tmp-`` sibling renamed into place).
"""

from __future__ import annotations

import math
import tomllib
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import tomli_w
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator

from manipcli import atomic
from manipcli.errors import BadInput, unknown
from manipcli.transforms import xyz_rpy_from_T

SCHEMA_VERSION = 1


@dataclass(frozen=True, eq=False)  # an array inside: identity equality
class ErrorSet:
    """The planar errors a grasp was measured to tolerate: a grid of tried errors.

    ``x``, ``y``, ``theta``: the evenly spaced values tried along each axis (m, m, rad;
    ``theta`` is ``(0.0,)`` for a C∞ object); ``ok`` (nx, ny, nθ) bool: whether the grasp
    held at that error. An error is inside when the nearest tried error held and it lies
    within half a step of the tried span (``record-grasp --goal-region map``).
    """

    x: tuple[float, ...]
    y: tuple[float, ...]
    theta: tuple[float, ...]
    ok: np.ndarray

    def __post_init__(self) -> None:
        axes = [tuple(float(v) for v in a) for a in (self.x, self.y, self.theta)]
        ok = np.asarray(self.ok, dtype=bool)
        if ok.shape != tuple(len(a) for a in axes) or min(ok.shape) < 1:
            raise ValueError(f"ok has shape {ok.shape}, the axes {[len(a) for a in axes]}")
        for a in axes:
            if len(a) > 1 and not np.allclose(np.diff(a), (a[-1] - a[0]) / (len(a) - 1)):
                raise ValueError("the axes of an error set must be evenly spaced")
        object.__setattr__(self, "x", axes[0])
        object.__setattr__(self, "y", axes[1])
        object.__setattr__(self, "theta", axes[2])
        object.__setattr__(self, "ok", ok)

    def contains(self, dx: Any, dy: Any, dtheta: Any) -> np.ndarray:
        """(...) bool for errors (...) each; dθ already wrapped (ignored for C∞)."""
        out = np.ones(np.broadcast(dx, dy, dtheta).shape, dtype=bool)
        idx = []
        axes = (self.x, self.y, self.theta)
        for a, (axis, v) in enumerate(zip(axes, (dx, dy, dtheta), strict=True)):
            v = np.broadcast_to(np.asarray(v, dtype=float), out.shape)
            if len(axis) == 1:
                idx.append(np.zeros(out.shape, dtype=np.int64))
                if a < 2:  # a single x or y tried: only that error; θ alone: C∞, any
                    out &= np.abs(v - axis[0]) <= 1e-12
                continue
            step = (axis[-1] - axis[0]) / (len(axis) - 1)
            c = (v - axis[0]) / step
            out &= (c >= -0.5) & (c <= len(axis) - 0.5)
            idx.append(np.clip(np.rint(c), 0, len(axis) - 1).astype(np.int64))
        return out & self.ok[idx[0], idx[1], idx[2]]

    def to_dict(self) -> dict[str, Any]:
        """TOML-ready: the axes and ``ok`` as a hex string of its bits (C order)."""
        return {
            "x": list(self.x),
            "y": list(self.y),
            "theta": list(self.theta),
            "ok": np.packbits(self.ok.reshape(-1)).tobytes().hex(),
        }

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> ErrorSet:
        shape = (len(doc["x"]), len(doc["y"]), len(doc["theta"]))
        bits = np.unpackbits(np.frombuffer(bytes.fromhex(doc["ok"]), dtype=np.uint8))
        n = int(np.prod(shape))
        if len(bits) < n:
            raise ValueError(f"ok holds {len(bits)} bits, the axes need {n}")
        return cls(doc["x"], doc["y"], doc["theta"], bits[:n].astype(bool).reshape(shape))


@dataclass(frozen=True)
class GoalRegion:
    """Tolerances on the object's planar pose error (dx, dy, dθ) for a grasp to work.

    ``x``, ``y`` (m) and ``theta`` (rad) are half-widths. ``theta_period`` is the object's
    rotational symmetry about the vertical, 2π/order (2π for C1, π for C2); 0 means C∞,
    so any yaw error is inside. ``tolerated``: when measured (``ErrorSet``), the region
    is that set of errors instead of the box (whose half-widths then bound it, for
    display): a grasp's tolerated errors are seldom a box (a sideways error and a yaw
    error add up at the fingers).
    """

    x: float
    y: float
    theta: float
    theta_period: float
    tolerated: ErrorSet | None = None

    def contains(self, dx: Any, dy: Any, dtheta: Any) -> Any:
        """Whether an error (dx, dy, dθ) is inside: a bool, or a bool array for arrays.

        dθ is first wrapped into [-period/2, period/2), so a C2 object turned by π is
        exactly on target.
        """
        dx, dy, dtheta = np.asarray(dx, float), np.asarray(dy, float), np.asarray(dtheta, float)
        wrapped = dtheta
        if self.theta_period > 0:
            p = self.theta_period
            wrapped = (dtheta + 0.5 * p) % p - 0.5 * p
        if self.tolerated is not None:
            t = wrapped if self.theta_period > 0 else np.zeros_like(dtheta)
            inside = self.tolerated.contains(dx, dy, t) & np.isfinite(dtheta)
        else:
            inside = (np.abs(dx) <= self.x) & (np.abs(dy) <= self.y)
            if self.theta_period > 0:
                inside &= np.abs(wrapped) <= self.theta
            else:
                inside &= np.isfinite(dtheta)
        return bool(inside) if inside.ndim == 0 else inside

    def to_dict(self) -> dict[str, Any]:
        """JSON/TOML-ready; ``tolerated`` only when measured."""
        out: dict[str, Any] = {
            "x": float(self.x),
            "y": float(self.y),
            "theta": float(self.theta),
            "theta_period": float(self.theta_period),
        }
        if self.tolerated is not None:
            out["tolerated"] = self.tolerated.to_dict()
        return out

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> GoalRegion:
        t = doc.get("tolerated")
        return cls(
            x=float(doc["x"]),
            y=float(doc["y"]),
            theta=float(doc["theta"]),
            theta_period=float(doc["theta_period"]),
            tolerated=None if t is None else ErrorSet.from_dict(t),
        )


@dataclass
class Grasp:
    """One recorded grasp (see the module docstring for the meaning of each field).

    ``T_obj_grasp``, ``T_obj_pregrasp``: (4, 4) float poses of the hand frame in the
    object frame; ``postgrasp_lifts``: (n, 3) float world-frame translations.
    """

    name: str
    hand: str
    T_obj_grasp: np.ndarray
    T_obj_pregrasp: np.ndarray
    postgrasp_lifts: np.ndarray
    preshape: dict[str, float]
    goal_region: GoalRegion
    source: Literal["explicit", "sampled"]
    verified: bool = False
    verification: dict[str, float] | None = None

    def postgrasp_poses(self, T_world_obj: np.ndarray) -> np.ndarray:
        """(n, 4, 4) world poses of the hand after each postgrasp lift of this grasp."""
        T_world_grasp = np.asarray(T_world_obj) @ self.T_obj_grasp
        out = np.repeat(T_world_grasp[None], len(self.postgrasp_lifts), axis=0)
        out[:, :3, 3] += self.postgrasp_lifts
        return out

    def summary(self) -> dict[str, Any]:
        """JSON-ready facts for listings: name, hand, source, grasp x y z roll pitch yaw…"""
        out: dict[str, Any] = {
            "name": self.name,
            "hand": self.hand,
            "source": self.source,
            "verified": self.verified,
            "grasp_xyz_rpy": [round(float(v), 6) for v in xyz_rpy_from_T(self.T_obj_grasp)],
            "pregrasp_offset": round(
                float(np.linalg.norm(self.T_obj_grasp[:3, 3] - self.T_obj_pregrasp[:3, 3])), 6
            ),
        }
        if self.verification:
            out.update({k: float(v) for k, v in self.verification.items()})
        return out


@dataclass
class GraspDatabase:
    """The grasps of one object; ``object_hash`` is the model's input_hash at recording."""

    object: str
    object_hash: str
    grasps: list[Grasp] = field(default_factory=list)
    schema_version: int = SCHEMA_VERSION

    def names(self) -> list[str]:
        return [g.name for g in self.grasps]

    def get(self, name: str) -> Grasp:
        """The grasp called ``name``; ``BadInput`` suggesting the closest name otherwise."""
        for g in self.grasps:
            if g.name == name:
                return g
        raise unknown(f"grasp of '{self.object}'", name, self.names())

    def for_hand(self, hand: str) -> list[Grasp]:
        return [g for g in self.grasps if g.hand == hand]

    def is_stale(self, input_hash: str) -> bool:
        """True when the object model changed since these grasps were recorded."""
        return self.object_hash != input_hash


# --------------------------------------------------------------------------------------
# File schema (validation of what is read)


def _check_pose(rows: list[list[float]]) -> list[list[float]]:
    T = np.asarray(rows, dtype=float)
    if T.shape != (4, 4) or not np.all(np.isfinite(T)):
        raise ValueError("must be 4 rows of 4 finite numbers")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=1e-9):
        raise ValueError("last row must be [0, 0, 0, 1]")
    R = T[:3, :3]
    if not np.allclose(R @ R.T, np.eye(3), atol=1e-5) or np.linalg.det(R) < 0:
        raise ValueError("rotation part is not a rotation matrix")
    return rows


class _ErrorSetRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")
    x: list[float] = Field(min_length=1)
    y: list[float] = Field(min_length=1)
    theta: list[float] = Field(min_length=1)
    ok: str = Field(pattern=r"^[0-9a-f]*$")


class _GoalRegionRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")
    x: float = Field(gt=0, allow_inf_nan=False)
    y: float = Field(gt=0, allow_inf_nan=False)
    theta: float = Field(gt=0, allow_inf_nan=False)
    theta_period: float = Field(ge=0, le=2 * math.pi + 1e-9, allow_inf_nan=False)
    tolerated: _ErrorSetRecord | None = None


class _VerificationRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")
    lift: float = Field(allow_inf_nan=False)
    slip_mm: float = Field(ge=0, allow_inf_nan=False)


class _GraspRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str = Field(min_length=1)
    hand: str = Field(min_length=1)
    source: Literal["explicit", "sampled"]
    verified: bool
    T_obj_grasp: list[list[float]]
    T_obj_pregrasp: list[list[float]]
    postgrasp_lifts: list[list[float]]
    preshape: dict[str, float] = {}
    goal_region: _GoalRegionRecord
    verification: _VerificationRecord | None = None

    @field_validator("T_obj_grasp", "T_obj_pregrasp")
    @classmethod
    def _pose(cls, rows: list[list[float]]) -> list[list[float]]:
        return _check_pose(rows)

    @field_validator("postgrasp_lifts")
    @classmethod
    def _lifts(cls, rows: list[list[float]]) -> list[list[float]]:
        a = np.asarray(rows, dtype=float).reshape(-1, 3) if rows else np.zeros((0, 3))
        if a.shape[0] != len(rows) or not np.all(np.isfinite(a)):
            raise ValueError("must be a list of [dx, dy, dz] finite translations")
        return rows


class _DatabaseRecord(BaseModel):
    model_config = ConfigDict(extra="forbid")
    schema_version: Literal[1]
    object: str = Field(min_length=1)
    object_hash: str
    grasp: list[_GraspRecord] = []


def _to_record(g: Grasp) -> dict[str, Any]:
    out: dict[str, Any] = {
        "name": g.name,
        "hand": g.hand,
        "source": g.source,
        "verified": bool(g.verified),
        "T_obj_grasp": np.asarray(g.T_obj_grasp, float).tolist(),
        "T_obj_pregrasp": np.asarray(g.T_obj_pregrasp, float).tolist(),
        "postgrasp_lifts": np.asarray(g.postgrasp_lifts, float).reshape(-1, 3).tolist(),
        "preshape": {str(k): float(v) for k, v in g.preshape.items()},
        "goal_region": g.goal_region.to_dict(),
    }
    if g.verification is not None:  # TOML has no null: an unverified grasp omits the table
        out["verification"] = {k: float(v) for k, v in g.verification.items()}
    return out


def _from_record(r: _GraspRecord) -> Grasp:
    return Grasp(
        name=r.name,
        hand=r.hand,
        T_obj_grasp=np.asarray(r.T_obj_grasp, dtype=float),
        T_obj_pregrasp=np.asarray(r.T_obj_pregrasp, dtype=float),
        postgrasp_lifts=np.asarray(r.postgrasp_lifts, dtype=float).reshape(-1, 3),
        preshape=dict(r.preshape),
        goal_region=GoalRegion.from_dict(r.goal_region.model_dump(exclude_none=True)),
        source=r.source,
        verified=r.verified,
        verification=r.verification.model_dump() if r.verification is not None else None,
    )


def database_to_dict(db: GraspDatabase) -> dict[str, Any]:
    """The TOML tree of a database (also JSON-serialisable)."""
    return {
        "schema_version": SCHEMA_VERSION,
        "object": db.object,
        "object_hash": db.object_hash,
        "grasp": [_to_record(g) for g in db.grasps],
    }


def database_from_dict(tree: dict[str, Any], origin: str = "grasp database") -> GraspDatabase:
    """Validate a TOML tree; ``BadInput`` naming ``origin`` and the first problem."""
    fix = "fix or delete the file, then re-run `manip record-grasp`"
    if not isinstance(tree, dict):
        raise BadInput(f"{origin} is not a TOML table", fix)
    version = tree.get("schema_version")
    if version != SCHEMA_VERSION:
        raise BadInput(
            f"{origin} has schema_version {version!r}, this manip reads {SCHEMA_VERSION}", fix
        )
    try:
        record = _DatabaseRecord.model_validate(tree)
    except ValidationError as exc:
        err = exc.errors()[0]
        loc = ".".join(str(p) for p in err["loc"])
        raise BadInput(f"{origin} is invalid at '{loc}': {err['msg']}", fix) from None
    names = [g.name for g in record.grasp]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise BadInput(f"{origin} has more than one grasp named '{dupes[0]}'", fix)
    try:
        grasps = [_from_record(g) for g in record.grasp]
    except ValueError as exc:  # an error set whose bits do not fit its axes
        raise BadInput(f"{origin} has a malformed goal region ({exc})", fix) from None
    return GraspDatabase(object=record.object, object_hash=record.object_hash, grasps=grasps)


def load_database(path: Path | str) -> GraspDatabase:
    """Read and validate ``grasps/<object>.toml``; a missing/corrupt file is ``BadInput``."""
    path = Path(path)
    if not path.is_file():
        raise BadInput(
            f"grasp database {path} does not exist",
            "record grasps with `manip record-grasp OBJECT --hand HAND`",
        )
    try:
        tree = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise BadInput(
            f"grasp database {path} is not valid TOML ({exc})",
            "fix or delete the file, then re-run `manip record-grasp`",
        ) from None
    return database_from_dict(tree, origin=f"grasp database {path}")


def save_database(db: GraspDatabase, path: Path | str) -> Path:
    """Write ``db`` to ``path`` atomically (temporary sibling, then rename); the path."""
    path = Path(path)
    names = db.names()
    if len(set(names)) != len(names):
        raise ValueError(f"grasp names must be unique, got {names}")
    text = tomli_w.dumps(database_to_dict(db))
    atomic.write_text(path, text)
    return path


def add_grasps(db: GraspDatabase, grasps: Iterable[Grasp]) -> GraspDatabase:
    """Add ``grasps`` to ``db`` in place (a grasp with a taken name replaces it); ``db``.

    ``ValueError`` if ``grasps`` itself repeats a name.
    """
    new = list(grasps)
    names = [g.name for g in new]
    if len(set(names)) != len(names):
        raise ValueError(f"grasps to add repeat a name: {names}")
    index = {g.name: i for i, g in enumerate(db.grasps)}
    for g in new:
        if g.name in index:
            db.grasps[index[g.name]] = g
        else:
            index[g.name] = len(db.grasps)
            db.grasps.append(g)
    return db


def unique_names(taken: Iterable[str], prefix: str, n: int) -> list[str]:
    """``n`` names ``<prefix><i>`` with the smallest indices not in ``taken``."""
    used = set(taken)
    out: list[str] = []
    i = 0
    while len(out) < n:
        if f"{prefix}{i}" not in used:
            out.append(f"{prefix}{i}")
        i += 1
    return out
