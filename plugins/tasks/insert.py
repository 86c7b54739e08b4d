"""The ``insert`` task: push the held object into a hole to a set depth.

a_p: turn the object so that the axis p says it has is vertical above the hole, then
lower it with a force-guarded move (the guard trips when the object jams, lands on the
block's top, or bottoms out in the hole). The object stays in the hand, as in the paper.
Success: its lower end is at least ``depth`` below the block's top, inside the hole.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Task


class InsertConfig(BaseModel):
    """Settings of the insert task (config section ``plugins.tasks.insert``)."""

    model_config = ConfigDict(extra="forbid")

    location: tuple[float, float] = Field(
        (0.4, 0.0), description="Hole centre (x, y) in the world (m)."
    )
    block_height: float = Field(0.08, gt=0, description="Height of the block's top face (m).")
    block_size: float = Field(0.1, gt=0, description="Side of the square block (m).")
    hole: float = Field(0.034, gt=0, description="Side of the square hole (m).")
    hole_depth: float = Field(0.02, gt=0, description="Depth of the hole (m).")
    depth: float = Field(0.01, gt=0, description="Insertion depth that counts as success (m).")
    clearance: float = Field(
        0.03, ge=0, description="Start height of the object's longest possible end above it (m)."
    )
    speed: float = Field(0.25, gt=0, description="Speed of the guarded descent (m/s).")
    guard_force: float = Field(3.0, gt=0, description="Contact force that stops the push (N).")
    perturb: tuple[float, float] = Field(
        (0.015, 0.35), description="Default --perturb half-ranges Δr (m), Δθ (rad)."
    )


class InsertTask(Task):
    """Push the object into a hole to a set depth, holding it."""

    name: ClassVar[str] = "insert"
    Config: ClassVar[type[BaseModel]] = InsertConfig
    parameters: ClassVar[tuple[str, ...]] = ("r", "theta")

    def build_scene(self, world: Any, rng: np.random.Generator) -> dict[str, Any]:
        from manipcli.sim.tasks import add_box, plate_with_hole

        c = self.config
        x, y = c.location
        parts = plate_with_hole(
            world, c.location, c.block_size, c.hole, c.block_height, c.block_height
        )
        bottom = c.block_height - c.hole_depth
        parts.append(add_box(world, (c.hole, c.hole, bottom), (x, y, bottom / 2)))
        return {"fixtures": parts}

    def execute(
        self, world: Any, hand: Any, hand_state: Any, scene: dict[str, Any], p: np.ndarray
    ) -> None:
        from manipcli.sim.tasks import lower_onto

        c = self.config
        scene["touched"] = lower_onto(
            world,
            hand,
            hand_state,
            scene,
            p,
            c.location,
            c.block_height,
            c.clearance,
            c.hole_depth,
            speed=c.speed,
            force=c.guard_force,
        )
        world.step(world.steps_for(0.05))

    def succeeded(self, world: Any, scene: dict[str, Any]) -> bool:
        from manipcli.sim.tasks import axis_ends

        c = self.config
        ends = axis_ends(world, scene)
        low = ends[int(np.argmin(ends[:, 2]))]
        half = c.hole / 2
        inside = abs(low[0] - c.location[0]) < half and abs(low[1] - c.location[1]) < half
        deep = low[2] <= c.block_height - c.depth
        if not inside:
            scene["outcome"] = "missed the hole"
        elif not deep:
            scene["outcome"] = "jammed"
        return bool(inside and deep)
