"""The conveyor cell's geometry: belt, two arms, two bins, camera mount (world frame, metres).

One description read by both the simulator (``manipcli.sim.conveyor_scene`` builds the
bodies from it) and the planner's collision model (``manipcli.conveyor.collision``), so
the two never disagree.

Frame: the belt runs along x, centred at the origin, its top surface at z =
``belt_height``; objects enter at the far end (x ≈ +length/2) and travel along −x. The
arms stand side by side on pedestals behind the belt (y > 0), facing it (−y); each
arm's workspace centre is the belt point straight in front of its base. Each arm's bin
stands on the floor beside it, away from the other arm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from manipcli.conveyor.camera import look_at
from manipcli.transforms import T_from_xyz_rpy


@dataclass(frozen=True)
class Box:
    """An axis-aligned box: centre (3,) and full sizes (3,), metres."""

    name: str
    centre: tuple[float, float, float]
    size: tuple[float, float, float]

    @property
    def lower(self) -> np.ndarray:
        return np.asarray(self.centre) - 0.5 * np.asarray(self.size)

    @property
    def upper(self) -> np.ndarray:
        return np.asarray(self.centre) + 0.5 * np.asarray(self.size)


@dataclass(frozen=True)
class ArmSite:
    """One arm: its base pose, its workspace centre on the belt, its bin's drop point."""

    name: str
    T_world_base: np.ndarray  # (4, 4)
    workspace_centre: np.ndarray  # (3,) on the belt surface
    bin: Box
    drop_point: np.ndarray  # (3,) bin centre, ``release_clearance`` above its floor


@dataclass(frozen=True)
class ConveyorLayout:
    """Belt, arms, bins and camera of the cell (see the module docstring)."""

    belt_length: float = 2.13
    belt_width: float = 0.5
    belt_height: float = 0.40
    belt_thickness: float = 0.08
    arm_x: tuple[float, float] = (0.2, -0.6)
    arm_y: float = 0.52
    bin_size: tuple[float, float, float] = (0.5, 0.5, 0.25)
    bin_stand: float = 0.25  # bins stand on blocks: the hand can set objects down inside
    bin_offset: tuple[float, float] = (0.46, 0.24)  # from the base: outwards along x, along +y
    release_clearance: float = 0.02  # the object's bottom above the bin's floor at release
    belt_direction: tuple[float, float] = (-1.0, 0.0)
    arms: list[ArmSite] = field(init=False)

    def __post_init__(self) -> None:
        arms = []
        for k, x in enumerate(self.arm_x):
            side = 1.0 if x >= 0 else -1.0
            T = T_from_xyz_rpy((x, self.arm_y, self.belt_height), (0.0, 0.0, -np.pi / 2))
            bx = x + side * self.bin_offset[0]
            by = self.arm_y + self.bin_offset[1]
            box = Box(f"bin{k}", (bx, by, self.bin_stand + 0.5 * self.bin_size[2]), self.bin_size)
            drop = np.array([bx, by, self.bin_stand + 0.01 + self.release_clearance])
            arms.append(
                ArmSite(
                    name="far" if side > 0 else "near",
                    T_world_base=T,
                    workspace_centre=np.array([x, 0.0, self.belt_height]),
                    bin=box,
                    drop_point=drop,
                )
            )
        object.__setattr__(self, "arms", arms)

    @property
    def direction(self) -> np.ndarray:
        """(2,) unit vector: where the belt carries objects, in the world xy-plane."""
        d = np.asarray(self.belt_direction, dtype=float)
        return d / np.linalg.norm(d)

    @property
    def entry_x(self) -> float:
        """x where objects are put on the belt (the far end, a margin in)."""
        return 0.5 * self.belt_length - 0.12

    def belt_box(self) -> Box:
        return Box(
            "belt",
            (0.0, 0.0, self.belt_height - 0.5 * self.belt_thickness),
            (self.belt_length, self.belt_width, self.belt_thickness),
        )

    def pedestal(self, arm: ArmSite) -> Box:
        p = arm.T_world_base[:3, 3]
        return Box(f"pedestal-{arm.name}", (p[0], p[1], 0.5 * p[2]), (0.2, 0.2, p[2]))

    def arm_obstacles(self, arm: ArmSite) -> list[Box]:
        """The boxes one arm can reach: the belt, its pedestal, its bin (as one solid box,
        a conservative stand-in for walls and floor: the hand never goes inside)."""
        others = [self.arm_column(a) for a in self.arms if a is not arm]
        return [self.belt_box(), self.pedestal(arm), arm.bin, bin_stand(arm.bin), *others]

    def arm_place_obstacles(self, arm: ArmSite) -> list[Box]:
        """``arm_obstacles`` with the arm's bin as walls and floor: placing lowers the
        object into the bin (set down, not dropped, so a hooked object comes free)."""
        others = [self.arm_column(a) for a in self.arms if a is not arm]
        return [
            self.belt_box(),
            self.pedestal(arm),
            *bin_walls(arm.bin),
            bin_stand(arm.bin),
            *others,
        ]

    def arm_column(self, arm: ArmSite) -> Box:
        """The space an arm fills in its waiting configuration: the other arm avoids it."""
        p = arm.T_world_base[:3, 3]
        top = p[2] + 0.95
        return Box(
            f"column-{arm.name}", (p[0], p[1] - 0.02, 0.5 * (p[2] + top)), (0.24, 0.42, top - p[2])
        )

    def obstacles(self) -> list[Box]:
        """Every fixed box an arm must not touch: belt, pedestals, bins' walls and floor."""
        out = [self.belt_box()]
        out += [self.pedestal(a) for a in self.arms]
        for a in self.arms:
            out += [*bin_walls(a.bin), bin_stand(a.bin)]
        return out

    def camera_pose(self, mode: str) -> np.ndarray:
        """(4, 4) camera pose: above the arms looking down the belt (dynamic) or at the
        workspace in front of the arms (static), as the PR2's head did."""
        mid = 0.5 * (self.arm_x[0] + self.arm_x[1])
        if mode == "static":
            return look_at((mid, 0.75, 1.45), (mid, 0.0, self.belt_height))
        return look_at((mid, 0.45, 1.35), (mid + 0.75, 0.0, self.belt_height))


def bin_stand(box: Box) -> Box:
    """The block a bin stands on, from the floor to the bin's bottom."""
    (cx, cy, cz), (sx, sy, sz) = box.centre, box.size
    bottom = cz - sz / 2
    return Box(f"{box.name}-stand", (cx, cy, bottom / 2), (sx, sy, bottom))


def bin_walls(box: Box, wall: float = 0.01) -> list[Box]:
    """Four walls and a floor of an open bin (boxes)."""
    (cx, cy, cz), (sx, sy, sz) = box.centre, box.size
    return [
        Box(f"{box.name}-floor", (cx, cy, cz - sz / 2 + wall / 2), (sx, sy, wall)),
        Box(f"{box.name}-x0", (cx - sx / 2 + wall / 2, cy, cz), (wall, sy, sz)),
        Box(f"{box.name}-x1", (cx + sx / 2 - wall / 2, cy, cz), (wall, sy, sz)),
        Box(f"{box.name}-y0", (cx, cy - sy / 2 + wall / 2, cz), (sx, wall, sz)),
        Box(f"{box.name}-y1", (cx, cy + sy / 2 - wall / 2, cz), (sx, wall, sz)),
    ]
