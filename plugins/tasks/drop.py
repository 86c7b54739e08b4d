"""The ``drop`` task: release the held object above a hole so that it falls through.

a_p: turn the object so that the axis p says it has is vertical above the hole's centre,
its lowest possible end ``clearance`` above the plate, and open the fingers at once. Success:
after ``wait`` seconds the whole object is below the plate and under its footprint (it
went through the hole rather than off the plate's edge).
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Task


class DropConfig(BaseModel):
    """Settings of the drop task (config section ``plugins.tasks.drop``)."""

    model_config = ConfigDict(extra="forbid")

    location: tuple[float, float] = Field(
        (0.4, 0.0), description="Hole centre (x, y) in the world (m)."
    )
    plate_height: float = Field(0.15, gt=0, description="Height of the plate's top face (m).")
    plate_size: float = Field(0.2, gt=0, description="Side of the square plate (m).")
    plate_thickness: float = Field(0.01, gt=0, description="Thickness of the plate (m).")
    hole: float = Field(0.036, gt=0, description="Side of the square hole (m).")
    clearance: float = Field(
        0.02, ge=0, description="Height of the object's longest possible end above the plate (m)."
    )
    retract: float = Field(
        0.1, gt=0, description="How far the hand backs away after letting go (m)."
    )
    wait: float = Field(0.6, gt=0, description="Seconds the object gets to fall through.")
    perturb: tuple[float, float] = Field(
        (0.03, 0.6), description="Default --perturb half-ranges Δr (m), Δθ (rad)."
    )


class DropTask(Task):
    """Release the object above a hole; it must fall through."""

    name: ClassVar[str] = "drop"
    Config: ClassVar[type[BaseModel]] = DropConfig
    parameters: ClassVar[tuple[str, ...]] = ("r", "theta")

    def build_scene(self, world: Any, rng: np.random.Generator) -> dict[str, Any]:
        from manipcli.sim.tasks import plate_with_hole

        c = self.config
        parts = plate_with_hole(
            world, c.location, c.plate_size, c.hole, c.plate_thickness, c.plate_height
        )
        return {"fixtures": parts}

    def execute(
        self, world: Any, hand: Any, hand_state: Any, scene: dict[str, Any], p: np.ndarray
    ) -> None:
        from manipcli.sim import tasks
        from manipcli.sim.hand_motion import move_linear, wait_fingers
        from manipcli.sim.tasks import transfer

        c = self.config
        reach = tasks.reach(scene)
        x, y = c.location
        transfer(world, hand, hand_state, scene, p, (x, y, c.plate_height + reach + c.clearance))
        hand.open(world, hand_state)  # let go at once: it falls from where it was held
        wait_fingers(world, hand, hand_state, max_seconds=0.3, speed_tol=0.05)
        T = hand.pose(world, hand_state)
        back = T.copy()
        back[:3, 3] -= c.retract * T[:3, 2]  # out of the way, along the approach
        move_linear(world, hand, hand_state, back, speed=0.5, T_world_start=T)
        world.step(world.steps_for(c.wait))

    def succeeded(self, world: Any, scene: dict[str, Any]) -> bool:
        from manipcli.sim.tasks import axis_ends

        c = self.config
        top_end = float(np.max(axis_ends(world, scene)[:, 2]))
        below = top_end < c.plate_height - c.plate_thickness
        # below the plate and under its footprint: it fell through the hole (one that
        # missed lies on the plate, or beside it if it slid off the edge)
        centre = axis_ends(world, scene).mean(axis=0)
        x, y = c.location
        half = c.plate_size / 2
        through = abs(centre[0] - x) < half and abs(centre[1] - y) < half
        ok = bool(below and through)
        if not ok:
            scene["outcome"] = "did not go through the hole"
        return ok
