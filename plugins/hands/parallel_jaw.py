"""The ``parallel-jaw`` hand: a floating Franka Emika Panda hand with two prismatic fingers.

Geometry (``parallel_jaw.urdf`` beside this file, boxes with the real hand's
dimensions; the constants below repeat them and a test checks they agree):

- hand frame origin at the centre of the palm face, where the fingers are mounted;
  +z is the approach direction, the fingers close along ±y (left finger on +y);
- each finger travels 0 to 0.04 m (joint value = distance of its inner face from the
  plane y = 0), so ``max_opening`` is 0.08 m; the fingers are 0.054 m long;
- ``finger_depth`` 0.045 m: the fingertip centre (Franka's TCP) is 0.045 m along +z.

Drive. The base is a dynamic body held by a fixed constraint whose target ``move_to``
changes (at most ``Config.drive_force`` N), so the hand collides, pushes the object and
carries it; callers move it in small steps (``manipcli.sim.hand_motion.move_linear``).
The fingers are position-controlled with at most ``Config.grasp_force`` N each: closing
on an object squeezes it with that force.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Hand, HandState

URDF_PATH = Path(__file__).with_name("parallel_jaw.urdf")

#: finger travel of one finger (m); the opening is twice this
FINGER_TRAVEL = 0.04
#: finger length along +z from the palm face (m)
FINGER_LENGTH = 0.054
#: finger size across the closing axis (x) and thickness along it (y) (m)
FINGER_WIDTH = 0.021
FINGER_THICKNESS = 0.014
#: palm box: x, y, z sizes (m); it spans z in [-PALM_SIZE[2], 0]
PALM_SIZE = (0.063, 0.204, 0.0584)


class ParallelJawConfig(BaseModel):
    """Settings of the parallel-jaw hand (config section ``plugins.hands.parallel-jaw``)."""

    model_config = ConfigDict(extra="forbid")

    grasp_force: float = Field(
        50.0, gt=0, description="Force each finger squeezes with when closed on an object (N)."
    )
    finger_speed: float = Field(0.1, gt=0, description="Speed of each finger when moving (m/s).")
    drive_force: float = Field(
        400.0, gt=0, description="Largest force of the kinematic drive holding the hand's pose (N)."
    )
    encoder_noise: float = Field(
        0.0, ge=0, description="Standard deviation of the finger encoders' Gaussian noise (m)."
    )


class ParallelJawHand(Hand):
    """Franka Panda hand: two prismatic fingers, 0.08 m opening, floating base."""

    name: ClassVar[str] = "parallel-jaw"
    Config: ClassVar[type[BaseModel]] = ParallelJawConfig
    finger_joints: ClassVar[tuple[str, ...]] = ("finger_joint1", "finger_joint2")
    max_opening: ClassVar[float] = 2 * FINGER_TRAVEL
    finger_depth: ClassVar[float] = 0.045
    urdf_path: ClassVar[Path] = URDF_PATH

    def __init__(
        self, config: BaseModel | None = None, rng: np.random.Generator | None = None
    ) -> None:
        super().__init__(config)
        if self.config.encoder_noise > 0 and rng is None:
            raise ValueError(
                "parallel-jaw: encoder_noise > 0 needs a numpy Generator: "
                "ParallelJawHand(config, rng=...)"
            )
        self.rng = rng

    @classmethod
    def collision_boxes(cls) -> list[tuple[tuple[float, float, float], tuple[float, float, float]]]:
        """The open hand as (size, centre) boxes in the hand frame, for grasp sampling."""
        side = FINGER_TRAVEL + 0.5 * FINGER_THICKNESS
        finger = (FINGER_WIDTH, FINGER_THICKNESS, FINGER_LENGTH)
        return [
            (PALM_SIZE, (0.0, 0.0, -0.5 * PALM_SIZE[2])),
            (finger, (0.0, side, 0.5 * FINGER_LENGTH)),
            (finger, (0.0, -side, 0.5 * FINGER_LENGTH)),
        ]

    def open_preshape(self) -> dict[str, float]:
        """Joint → position of the fully open hand (the preshape recorded with grasps)."""
        return {j: FINGER_TRAVEL for j in self.finger_joints}

    def spawn(self, world: Any, T_world_hand: np.ndarray) -> HandState:
        body = world.load_urdf(self.urdf_path, T_world_hand)
        joints = world.joint_indices(body, self.finger_joints)
        world.set_friction(body, world.config.lateral_friction, links=world.link_indices(body))
        world.reset_joints(body, joints, [FINGER_TRAVEL] * len(joints))
        cid = world.add_fixed_constraint(body, T_world_hand, self.config.drive_force)
        state = HandState(body=body, data={"joints": joints, "constraint": cid})
        self.open(world, state)
        return state

    def move_to(self, world: Any, state: HandState, T_world_hand: np.ndarray) -> None:
        world.move_constraint(state.data["constraint"], T_world_hand, self.config.drive_force)

    def open(self, world: Any, state: HandState, preshape: dict[str, float] | None = None) -> None:
        targets = [FINGER_TRAVEL] * len(self.finger_joints)
        for k, name in enumerate(self.finger_joints):
            if preshape and name in preshape:
                targets[k] = float(np.clip(preshape[name], 0.0, FINGER_TRAVEL))
        world.drive_joints(
            state.body,
            state.data["joints"],
            targets,
            max_force=self.config.grasp_force,
            max_velocity=self.config.finger_speed,
        )

    def close(self, world: Any, state: HandState) -> None:
        world.drive_joints(
            state.body,
            state.data["joints"],
            [0.0] * len(self.finger_joints),
            max_force=self.config.grasp_force,
            max_velocity=self.config.finger_speed,
        )

    def encoders(
        self, world: Any, state: HandState, rng: np.random.Generator | None = None
    ) -> np.ndarray:
        """(2,) float finger positions (m), with ``encoder_noise`` from ``rng`` (or the hand's)."""
        q = world.joint_positions(state.body, state.data["joints"])
        return self.with_noise(q, self.config.encoder_noise, rng)

    def opening(self, world: Any, state: HandState) -> float:
        """Gap between the fingers' inner faces (m), from the true joint positions."""
        return float(np.sum(world.joint_positions(state.body, state.data["joints"])))

    def describe(self) -> dict[str, Any]:
        out = super().describe()
        out.update(self.config.model_dump(mode="json"))
        out["urdf"] = self.urdf_path.name
        return out
