"""``wide-jaw``: a two-finger parallel gripper with a wide stroke, built from boxes.

Frames follow manip's hand convention: +z is the approach direction, the fingers close
along ±y, the hand frame sits at the centre of the palm face. Joint value = distance of
a finger's inner face from the plane y = 0.
"""

from __future__ import annotations

import hashlib
import os
import tempfile
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Hand, HandState

TRAVEL = 0.07  # per finger (m): 0.14 m opening
FINGER = (0.024, 0.012, 0.07)  # x width, y thickness, z length (m)
PALM = (0.05, 2 * (TRAVEL + FINGER[1]) + 0.02, 0.04)


def _box_inertia(m: float, sx: float, sy: float, sz: float) -> str:
    ixx, iyy, izz = (m / 12 * (sy**2 + sz**2), m / 12 * (sx**2 + sz**2), m / 12 * (sx**2 + sy**2))
    return f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'


def _link(name: str, mass: float, size: tuple, xyz: tuple) -> str:
    s = " ".join(f"{v:.6g}" for v in size)
    o = " ".join(f"{v:.6g}" for v in xyz)
    geom = f'<origin xyz="{o}"/><geometry><box size="{s}"/></geometry>'
    return (
        f'<link name="{name}"><inertial><origin xyz="{o}"/><mass value="{mass}"/>'
        f"{_box_inertia(mass, *size)}</inertial>"
        f"<visual>{geom}</visual><collision>{geom}</collision></link>"
    )


def _joint(name: str, child: str, axis: str) -> str:
    return (
        f'<joint name="{name}" type="prismatic"><parent link="palm"/><child link="{child}"/>'
        f'<origin xyz="0 0 0"/><axis xyz="{axis}"/>'
        f'<limit lower="0" upper="{TRAVEL}" effort="200" velocity="0.3"/></joint>'
    )


def urdf_text() -> str:
    fx, fy, fz = FINGER
    return (
        '<?xml version="1.0"?><robot name="wide_jaw">'
        + _link("palm", 0.6, PALM, (0, 0, -PALM[2] / 2))
        + _link("left", 0.05, FINGER, (0, fy / 2, fz / 2))
        + _link("right", 0.05, FINGER, (0, -fy / 2, fz / 2))
        + _joint("left_joint", "left", "0 1 0")
        + _joint("right_joint", "right", "0 -1 0")
        + "</robot>"
    )


def urdf_path() -> Path:
    """The generated URDF, written once per content into the temp folder (atomically)."""
    text = urdf_text()
    path = (
        Path(tempfile.gettempdir())
        / f"wide_jaw-{hashlib.sha256(text.encode()).hexdigest()[:12]}.urdf"
    )
    if not path.exists():
        tmp = path.with_name(f".tmp-{os.getpid()}-{path.name}")
        tmp.write_text(text)
        os.replace(tmp, path)
    return path


class WideJawConfig(BaseModel):
    """Config section ``plugins.hands.wide-jaw``."""

    model_config = ConfigDict(extra="forbid")
    grasp_force: float = Field(40.0, gt=0, description="Squeeze of each finger (N).")
    finger_speed: float = Field(0.15, gt=0, description="Finger speed (m/s).")
    drive_force: float = Field(400.0, gt=0, description="Largest force of the hand's drive (N).")


class WideJawHand(Hand):
    """Two boxes on prismatic joints, 0.14 m stroke."""

    name: ClassVar[str] = "wide-jaw"
    Config: ClassVar[type[BaseModel]] = WideJawConfig
    finger_joints: ClassVar[tuple[str, ...]] = ("left_joint", "right_joint")
    max_opening: ClassVar[float] = 2 * TRAVEL
    finger_depth: ClassVar[float] = 0.05

    def spawn(self, world: Any, T_world_hand: np.ndarray) -> HandState:
        body = world.load_urdf(urdf_path(), T_world_hand)
        joints = world.joint_indices(body, self.finger_joints)
        world.set_friction(body, world.config.lateral_friction, links=world.link_indices(body))
        world.reset_joints(body, joints, [TRAVEL, TRAVEL])
        cid = world.add_fixed_constraint(body, T_world_hand, self.config.drive_force)
        state = HandState(body=body, data={"joints": joints, "constraint": cid})
        self.open(world, state)
        return state

    def move_to(self, world: Any, state: HandState, T_world_hand: np.ndarray) -> None:
        world.move_constraint(state.data["constraint"], T_world_hand, self.config.drive_force)

    def _drive(self, world: Any, state: HandState, targets: list[float]) -> None:
        world.drive_joints(
            state.body,
            state.data["joints"],
            targets,
            max_force=self.config.grasp_force,
            max_velocity=self.config.finger_speed,
        )

    def open(self, world: Any, state: HandState, preshape: dict[str, float] | None = None) -> None:
        preshape = preshape or {}
        self._drive(
            world,
            state,
            [float(np.clip(preshape.get(j, TRAVEL), 0, TRAVEL)) for j in self.finger_joints],
        )

    def close(self, world: Any, state: HandState) -> None:
        self._drive(world, state, [0.0, 0.0])

    def encoders(self, world: Any, state: HandState) -> np.ndarray:
        return world.joint_positions(state.body, state.data["joints"])
