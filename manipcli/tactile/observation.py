"""What a tactile hand reports: sensor specs, contact readings and one WRT's observation.

An ``Observation`` is the paper's tuple (φ, c, ψ) for one executed WRT (section 4.3):
φ the final hand pose from proprioception (``T_world_hand``), c the contact readings,
ψ the swept path (``stop_u`` along the WRT's path, and optionally the commanded poses).
Ground truth (the object's true pose) never enters an observation.

Frames: readings are in the world frame; ``Observation.relative()`` re-expresses
everything in the ESTIMATED object's frame (the frame the observation tables use).

Sensor conventions (``manipcli.sim.tactile`` produces readings):

- ``position``: fingertip sensors, the contact location (mean of the contact points);
  pads, the pad's centre (pads sense contact, not where).
- ``normal``: fingertip sensors, the object's outward surface normal at the contact,
  i.e. pointing from the object into the hand; pads, the pad's surface normal (pointing
  out of the pad, towards whatever it touches).
- ``half_axes`` (pads only, else None): the pad rectangle's two half side vectors (2, 3),
  from the hand's kinematics like φ: where on its surface the pad may have been touched.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from manipcli.transforms import inv

SCHEMA_VERSION = 1


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class SensorSpec:
    """One tactile sensor of a hand, in the frame of the link that carries it.

    ``kind``: "fingertip" (6-axis F/T: contact location and normal, anywhere on its link)
    or "pad" (binary contact, a rectangle on the link's surface). ``centre`` (3,) and
    ``normal`` (3,) unit, link frame; ``size`` (2,) side lengths (m) of the pad
    rectangle (for fingertips, the sensed face, informative only).
    """

    name: str
    kind: str
    link: str
    centre: np.ndarray
    normal: np.ndarray
    size: np.ndarray

    def half_axes(self) -> np.ndarray:
        """(2, 3) the rectangle's half side vectors in the link frame: ``size`` / 2 along
        the two link axes most nearly orthogonal to ``normal``, in x, y, z order."""
        n = np.asarray(self.normal, dtype=float)
        axes = np.sort(np.argsort(np.abs(n))[:2])
        out = np.zeros((2, 3))
        out[0, axes[0]], out[1, axes[1]] = 0.5 * self.size[0], 0.5 * self.size[1]
        return out


@dataclass(frozen=True, eq=False)
class ContactReading:
    """One touched sensor: noisy (3,) world ``position`` and (3,) unit world ``normal``;
    for a pad, its rectangle's (2, 3) world ``half_axes`` (None: the centre alone)."""

    sensor: str
    kind: str  # "fingertip" | "pad"
    position: np.ndarray
    normal: np.ndarray
    half_axes: np.ndarray | None = None

    def transformed(self, T_new_world: np.ndarray) -> ContactReading:
        """The same reading expressed in another frame (``T_new_world`` (4, 4))."""
        R = T_new_world[:3, :3]
        return replace(
            self,
            position=R @ self.position + T_new_world[:3, 3],
            normal=R @ self.normal,
            half_axes=None if self.half_axes is None else self.half_axes @ R.T,
        )

    def to_dict(self) -> dict[str, Any]:
        out = {
            "sensor": self.sensor,
            "kind": self.kind,
            "position": [float(v) for v in self.position],
            "normal": [float(v) for v in self.normal],
        }
        if self.half_axes is not None:
            out["half_axes"] = [[float(v) for v in row] for row in self.half_axes]
        return out

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> ContactReading:
        axes = doc.get("half_axes")
        return cls(
            sensor=str(doc["sensor"]),
            kind=str(doc["kind"]),
            position=np.asarray(doc["position"], dtype=float).reshape(3),
            normal=np.asarray(doc["normal"], dtype=float).reshape(3),
            half_axes=None if axes is None else np.asarray(axes, dtype=float).reshape(2, 3),
        )


@dataclass(frozen=True, eq=False)
class Observation:
    """The observation of one executed WRT (see the module docstring).

    ``T_world_obj_est`` (4, 4): the estimated object pose the WRT was run for;
    ``stop_u``: path parameter where the guarded move stopped (k if it completed);
    ``arm_contact``: the guarded move stopped on a sensed contact; ``T_world_hand``
    (4, 4): φ, the hand pose from proprioception after the guarded move (before
    closing); ``joints`` (n,): encoders after closing; ``contacts``: one reading per
    touched sensor after closing. ``swept_path`` (m, 4, 4) or None: the commanded hand
    poses of the guarded move, kept only when asked for (``record_path``).
    """

    wrt: str
    T_world_obj_est: np.ndarray
    stop_u: float
    arm_contact: bool
    T_world_hand: np.ndarray
    joints: np.ndarray
    contacts: tuple[ContactReading, ...]
    swept_path: np.ndarray | None = field(default=None)

    def relative(self) -> Observation:
        """The same observation in the estimated object's frame (world := est. object).

        ``T_world_obj_est`` becomes the identity; poses and readings are premultiplied
        by ``inv(T_world_obj_est)``.
        """
        T_est_world = inv(self.T_world_obj_est)
        path = None if self.swept_path is None else T_est_world @ self.swept_path
        return replace(
            self,
            T_world_obj_est=np.eye(4),
            T_world_hand=T_est_world @ self.T_world_hand,
            contacts=tuple(c.transformed(T_est_world) for c in self.contacts),
            swept_path=path,
        )

    def touched(self) -> set[str]:
        """Names of the sensors that report contact."""
        return {c.sensor for c in self.contacts}

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready dict (arrays as nested lists) with a ``schema_version``."""
        doc: dict[str, Any] = {
            "schema_version": SCHEMA_VERSION,
            "wrt": self.wrt,
            "T_world_obj_est": np.asarray(self.T_world_obj_est, dtype=float).tolist(),
            "stop_u": float(self.stop_u),
            "arm_contact": bool(self.arm_contact),
            "T_world_hand": np.asarray(self.T_world_hand, dtype=float).tolist(),
            "joints": [float(v) for v in self.joints],
            "contacts": [c.to_dict() for c in self.contacts],
        }
        if self.swept_path is not None:
            doc["swept_path"] = np.asarray(self.swept_path, dtype=float).tolist()
        return doc

    @classmethod
    def from_dict(cls, doc: dict[str, Any]) -> Observation:
        """Inverse of ``to_dict``; ValueError on an unknown schema version."""
        version = doc.get("schema_version")
        if version != SCHEMA_VERSION:
            raise ValueError(
                f"observation schema_version {version!r} is not {SCHEMA_VERSION}: "
                "the run file was written by another version of manip"
            )
        path = doc.get("swept_path")
        return cls(
            wrt=str(doc["wrt"]),
            T_world_obj_est=np.asarray(doc["T_world_obj_est"], dtype=float).reshape(4, 4),
            stop_u=float(doc["stop_u"]),
            arm_contact=bool(doc["arm_contact"]),
            T_world_hand=np.asarray(doc["T_world_hand"], dtype=float).reshape(4, 4),
            joints=np.asarray(doc["joints"], dtype=float).reshape(-1),
            contacts=tuple(ContactReading.from_dict(c) for c in doc["contacts"]),
            swept_path=None if path is None else np.asarray(path, dtype=float).reshape(-1, 4, 4),
        )
