"""The ``place`` task: stand the held object upright on a small platform (paper, Fig. 4).

a_p: turn the object so that the axis p says it has is vertical above the platform's
centre, lower it with a force-guarded move until it touches, open the fingers, back the
hand away. Success: after ``wait`` seconds the object stands on the platform, its axis
within ``max_tilt`` of vertical and its lower end on the platform's top.
"""

from __future__ import annotations

from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Task


class PlaceConfig(BaseModel):
    """Settings of the place task (config section ``plugins.tasks.place``)."""

    model_config = ConfigDict(extra="forbid")

    location: tuple[float, float] = Field(
        (0.4, 0.0), description="Platform centre (x, y) in the world (m)."
    )
    platform_size: float = Field(0.05, gt=0, description="Side of the square platform top (m).")
    platform_height: float = Field(0.06, gt=0, description="Height of the platform top (m).")
    clearance: float = Field(
        0.03, ge=0, description="Start height of the object's longest possible end above it (m)."
    )
    speed: float = Field(0.25, gt=0, description="Speed of the guarded descent (m/s).")
    guard_force: float = Field(0.5, gt=0, description="Contact force that stops the descent (N).")
    retract: float = Field(
        0.14, gt=0, description="How far the hand slides up after loosening its grip (m)."
    )
    wait: float = Field(0.8, gt=0, description="Seconds the object must keep standing.")
    max_tilt: float = Field(0.2, gt=0, description="Largest tilt from vertical that stands (rad).")
    perturb: tuple[float, float] = Field(
        (0.015, 0.35), description="Default --perturb half-ranges Δr (m), Δθ (rad)."
    )


class PlaceTask(Task):
    """Set the object upright on a platform; it must stay standing."""

    name: ClassVar[str] = "place"
    Config: ClassVar[type[BaseModel]] = PlaceConfig
    parameters: ClassVar[tuple[str, ...]] = ("r", "theta")

    def build_scene(self, world: Any, rng: np.random.Generator) -> dict[str, Any]:
        from manipcli.sim.tasks import add_box

        c = self.config
        x, y = c.location
        h = c.platform_height
        platform = add_box(world, (c.platform_size, c.platform_size, h), (x, y, h / 2))
        return {"platform": platform, "fixtures": [platform]}

    def execute(
        self, world: Any, hand: Any, hand_state: Any, scene: dict[str, Any], p: np.ndarray
    ) -> None:
        from manipcli.sim.tasks import lower_onto, release

        c = self.config
        scene["touched"] = lower_onto(
            world,
            hand,
            hand_state,
            scene,
            p,
            c.location,
            c.platform_height,
            c.clearance,
            0.02,
            speed=c.speed,
            force=c.guard_force,
        )
        release(world, hand, hand_state, scene, retract=c.retract, wait=c.wait)

    def succeeded(self, world: Any, scene: dict[str, Any]) -> bool:
        from manipcli.sim.tasks import axis_ends, tilt_from_vertical

        c = self.config
        ends = axis_ends(world, scene)
        low = ends[int(np.argmin(ends[:, 2]))]
        half = c.platform_size / 2
        on_top = (
            abs(low[2] - c.platform_height) < 0.015
            and abs(low[0] - c.location[0]) < half
            and abs(low[1] - c.location[1]) < half
        )
        upright = tilt_from_vertical(world, scene) < c.max_tilt
        if not on_top:
            scene["outcome"] = "fell off the platform"
        elif not upright:
            scene["outcome"] = "toppled"
        return bool(on_top and upright)
