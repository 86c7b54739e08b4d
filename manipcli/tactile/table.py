"""The observation table Ω(w, e) of one WRT (paper section 4.4), on disk and in memory.

For every offset e of a grid (the true object pose in the estimated object's frame) the
table holds the nominal observation of the WRT executed for the estimated pose: where the
hand first touches, how deep the swept path would penetrate, which sensors touch after
closing, where and with which object normal, and how deep each finger's closing sweep would
go. Everything is in the ESTIMATED object's frame.

File: one ``.npz`` (``numpy.load(..., allow_pickle=False)``) with the arrays and a
``metadata`` entry, a JSON string with ``schema_version``, ``wrt``, ``input_hash``, the
grid and the sensor names. ``input_hash`` covers every input (``table_input_hash``), so a
table whose object, hand, WRT, grid or parameters changed is recognised as stale.
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from manipcli import atomic
from manipcli.errors import BadInput
from manipcli.tactile.grid import GridSpec

SCHEMA_VERSION = 1
ARRAYS = (
    "path_u",
    "first_contact_u",
    "depth_profile",
    "sensor_touch",
    "sensor_points",
    "sensor_normals",
    "finger_depth",
)


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class ObservationTable:
    """Nominal observations of one WRT over an offset grid (nx, ny, nθ)."""

    wrt: str
    grid: GridSpec
    input_hash: str
    path_u: np.ndarray  # (K,) path parameters of depth_profile's samples (0..k)
    first_contact_u: np.ndarray  # (nx, ny, nθ) float32: u of the first contact, inf if none
    depth_profile: np.ndarray  # (nx, ny, nθ, K) float32: deepest penetration of the prefix
    sensor_touch: np.ndarray  # (nx, ny, nθ, S) bool: sensors touching after closing
    sensor_points: np.ndarray  # (nx, ny, nθ, S, 3) float32: contact locations (nan if none)
    sensor_normals: np.ndarray  # (nx, ny, nθ, S, 3) float32: outward object normals there
    finger_depth: np.ndarray  # (nx, ny, nθ, F) float32: depth (or travel inside) per closing sweep
    sensors: tuple[str, ...] = ()  # sensor names in the order of axis S
    info: dict[str, Any] = field(default_factory=dict)  # parameters, timings (JSON-ready)

    def __post_init__(self) -> None:
        n = tuple(self.grid.n)
        K = len(self.path_u)
        checks = {
            "first_contact_u": n,
            "depth_profile": (*n, K),
            "sensor_touch": (*n, len(self.sensors)) if self.sensors else None,
        }
        for name, shape in checks.items():
            got = getattr(self, name).shape
            if shape is not None and got != shape:
                raise ValueError(f"{name} has shape {got}, expected {shape}")

    def save(self, path: Path | str) -> Path:
        """Write the table atomically (a ``.tmp-`` sibling renamed into place); the path."""
        path = Path(path)
        meta = {
            "schema_version": SCHEMA_VERSION,
            "wrt": self.wrt,
            "input_hash": self.input_hash,
            "grid": grid_to_dict(self.grid),
            "sensors": list(self.sensors),
            "info": self.info,
        }
        arrays = {name: np.asarray(getattr(self, name)) for name in ARRAYS}
        with atomic.replacing(path, "wb") as fh:
            np.savez_compressed(fh, metadata=np.array(json.dumps(meta)), **arrays)
        return path

    @classmethod
    def load(cls, path: Path | str) -> ObservationTable:
        """Read a table written by ``save``; ``BadInput`` if missing, corrupt or too new."""
        path = Path(path)
        fix = "recompute it with `manip precompute-wrt OBJECT --hand HAND`"
        if not path.is_file():
            raise BadInput(f"observation table {path} does not exist", fix)
        try:
            with np.load(path, allow_pickle=False) as data:
                meta = json.loads(str(data["metadata"]))
                arrays = {name: np.array(data[name]) for name in ARRAYS}
        except Exception as exc:  # zipfile, numpy, JSON and key errors of a damaged file
            raise BadInput(
                f"observation table {path} is corrupt ({type(exc).__name__}: {exc})", fix
            ) from None
        if meta.get("schema_version") != SCHEMA_VERSION:
            raise BadInput(
                f"observation table {path} has schema_version {meta.get('schema_version')!r}, "
                f"this manip reads {SCHEMA_VERSION}",
                fix,
            )
        try:
            return cls(
                wrt=str(meta["wrt"]),
                grid=grid_from_dict(meta["grid"]),
                input_hash=str(meta["input_hash"]),
                sensors=tuple(meta.get("sensors", ())),
                info=dict(meta.get("info", {})),
                **arrays,
            )
        except (KeyError, ValueError, TypeError) as exc:
            raise BadInput(f"observation table {path} is invalid ({exc})", fix) from None

    @property
    def nbytes(self) -> int:
        return int(sum(np.asarray(getattr(self, n)).nbytes for n in ARRAYS))


def grid_to_dict(grid: GridSpec) -> dict[str, Any]:
    return {
        "n": [int(v) for v in grid.n],
        "step": [float(v) for v in grid.step],
        "theta_period": float(grid.theta_period),
    }


def grid_from_dict(doc: dict[str, Any]) -> GridSpec:
    return GridSpec(
        n=tuple(int(v) for v in doc["n"]),  # type: ignore[arg-type]
        step=tuple(float(v) for v in doc["step"]),  # type: ignore[arg-type]
        theta_period=float(doc["theta_period"]),
    )


def stored_hash(path: Path | str) -> str | None:
    """The input hash of the table at ``path``, or None if there is none readable."""
    try:
        with np.load(Path(path), allow_pickle=False) as data:
            meta = json.loads(str(data["metadata"]))
        if meta.get("schema_version") != SCHEMA_VERSION:
            return None
        return str(meta["input_hash"])
    except Exception:  # noqa: BLE001 - a missing or damaged table is simply not current
        return None


def is_current(path: Path | str, input_hash: str) -> bool:
    """True when the table at ``path`` exists, is readable and was made from these inputs."""
    return stored_hash(path) == input_hash


def _digest(a: Any) -> str:
    a = np.ascontiguousarray(np.asarray(a, dtype=np.float64))
    return hashlib.sha256(str(a.shape).encode() + a.tobytes()).hexdigest()


def hand_fingerprint(hand: Any, spacing: float) -> dict[str, Any]:
    """What of a hand determines its tables: name, config, joints, sensors, geometry."""
    from manipcli.tactile.wrt import open_joints

    config = getattr(hand, "config", None)
    try:
        config_doc = config.model_dump(mode="json") if config is not None else {}
    except AttributeError:
        config_doc = {}
    q = open_joints(hand)
    fk = hand.forward_kinematics(q)
    sensors = [
        {
            "name": s.name,
            "kind": s.kind,
            "link": s.link,
            "centre": _digest(s.centre),
            "normal": _digest(s.normal),
            "size": _digest(s.size),
        }
        for s in hand.sensors
    ]
    points = hand.surface_points(spacing)
    return {
        "name": hand.name,
        "config": config_doc,
        "joints": list(hand.joint_names),
        "chains": [list(c) for c in hand.finger_chains],
        "sensors": sensors,
        "fk_open": {k: _digest(v) for k, v in sorted(fk.items())},
        "points": {k: _digest(v) for k, v in sorted(points.items())},
        "closing": [_digest(hand.closing_path(f, 8)) for f in range(len(hand.finger_chains))],
    }


def table_input_hash(
    model: Any, hand: Any, wrt: Any, grid: GridSpec, params: dict[str, Any]
) -> str:
    """sha256 over the object model's input_hash, the hand, the WRT, the grid and params."""
    doc = {
        "schema_version": SCHEMA_VERSION,
        "object": model.input_hash,
        "field": "contact",  # scored against the convex parts (precompute.touch_field)
        "finger_depth": "depth or travel inside",  # precompute's measure of a closing sweep
        "symmetry": model.symmetry,
        "hand": hand_fingerprint(hand, float(params.get("point_spacing", 0.008))),
        "wrt": wrt.to_dict(),
        "grid": grid_to_dict(grid),
        "params": params,
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True, default=str).encode()).hexdigest()
