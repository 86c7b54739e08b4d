"""A bin of objects for blind grasping (post-grasp paper, section 6: "a large bin of objects").

``build_bin(world, spec, rng)`` makes a static open box on the floor and drops
``spec.count`` copies of one object into it from seeded random poses (lying roughly
flat, random yaw and position, stacked in height so they do not start overlapping),
then steps until they rest. Everything random comes from ``rng``.

Frames: the world's z = 0 is the floor and the bin's inner floor; the bin is centred on
the world origin, its inner size ``spec.inner_size`` (x, y) and walls ``spec.wall_height``
high.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from manipcli.sim.world import World
from manipcli.transforms import T_from_xyz_rpy

WALL_THICKNESS = 0.01


@dataclass(frozen=True)
class BinSpec:
    """What goes into the bin: the object (its URDF and frame geometry) and the bin's size.

    ``urdf``: path of the object's ``model.urdf``; ``rest_height``: height of the object
    frame above the floor when it lies flat as authored (0 for library models, whose
    frame sits on the table); ``half_length``: half the object's longest extent (m),
    used to keep drop poses inside the walls.
    """

    urdf: str
    count: int = 4
    inner_size: tuple[float, float] = (0.22, 0.18)
    wall_height: float = 0.06
    half_length: float = 0.06
    rest_height: float = 0.0
    drop_gap: float = 0.025
    tilt: float = 0.3
    settle_seconds: float = 1.0
    friction: float | None = None
    colors: tuple[float, ...] = field(default=(0.5, 0.4, 0.3, 1.0))


@dataclass
class BinScene:
    """Handles of a built bin: wall and floor bodies, object bodies."""

    floor: int
    walls: list[int]
    objects: list[int]
    spec: BinSpec
    settled: bool


def _walls(world: World, spec: BinSpec) -> list[int]:
    sx, sy = spec.inner_size
    h, t = spec.wall_height, WALL_THICKNESS
    boxes = [
        ((sx + 2 * t, t, h), (0.0, sy / 2 + t / 2, h / 2)),
        ((sx + 2 * t, t, h), (0.0, -sy / 2 - t / 2, h / 2)),
        ((t, sy, h), (sx / 2 + t / 2, 0.0, h / 2)),
        ((t, sy, h), (-sx / 2 - t / 2, 0.0, h / 2)),
    ]
    return [
        world.add_box(size, T_from_xyz_rpy(centre), mass=0.0, color=spec.colors)
        for size, centre in boxes
    ]


def drop_poses(spec: BinSpec, rng: np.random.Generator) -> list[np.ndarray]:
    """(4, 4) start poses of the ``spec.count`` objects: random yaw, small roll and pitch,
    positions inside the walls, each ``drop_gap`` higher than the last."""
    sx, sy = spec.inner_size
    out = []
    for k in range(spec.count):
        yaw = rng.uniform(-np.pi, np.pi)
        # keep the whole object inside the walls whatever its yaw
        reach_x = abs(np.cos(yaw)) * spec.half_length + 0.012
        reach_y = abs(np.sin(yaw)) * spec.half_length + 0.012
        x = rng.uniform(-1, 1) * max(0.0, sx / 2 - reach_x)
        y = rng.uniform(-1, 1) * max(0.0, sy / 2 - reach_y)
        roll, pitch = rng.uniform(-spec.tilt, spec.tilt, size=2)
        z = spec.rest_height + 0.01 + k * spec.drop_gap
        out.append(T_from_xyz_rpy([x, y, z], [roll, 0.2 * pitch, yaw]))
    return out


def settle(world: World, bodies: list[int], max_seconds: float, speed_tol: float = 0.02) -> bool:
    """Step until every body moves slower than ``speed_tol`` (m/s and rad/s); True if so."""
    check = world.steps_for(0.05)
    for i in range(world.steps_for(max_seconds)):
        world.step()
        if (i + 1) % check == 0:
            still = True
            for b in bodies:
                lin, ang = world.body_velocity(b)
                if np.linalg.norm(lin) > speed_tol or np.linalg.norm(ang) > 10 * speed_tol:
                    still = False
                    break
            if still:
                return True
    return False


def _drop(world: World, spec: BinSpec, rng: np.random.Generator) -> tuple[list[int], bool]:
    friction = world.config.lateral_friction if spec.friction is None else spec.friction
    objects = []
    for T in drop_poses(spec, rng):
        body = world.load_urdf(spec.urdf, T)
        world.set_friction(body, friction, links=world.link_indices(body))
        objects.append(body)
    return objects, settle(world, objects, spec.settle_seconds)


def build_bin(world: World, spec: BinSpec, rng: np.random.Generator) -> BinScene:
    """Floor, walls and ``spec.count`` objects dropped in and left to rest."""
    friction = world.config.lateral_friction if spec.friction is None else spec.friction
    floor = world.add_plane(0.0, friction=friction)
    walls = _walls(world, spec)
    objects, settled = _drop(world, spec, rng)
    return BinScene(floor=floor, walls=walls, objects=objects, spec=spec, settled=settled)


def refill(world: World, scene: BinScene, rng: np.random.Generator) -> None:
    """Drop the bin's objects in again from fresh random poses (``drop_poses``: the draws
    of a new bin) and let them rest. The same bodies are teleported to the drop poses and
    stopped, which gives a pile from the same distribution as removing them and loading
    the URDF again (about 1.3 ms of CPU per object)."""
    for body, T in zip(scene.objects, drop_poses(scene.spec, rng), strict=True):
        world.set_body_pose(body, T)
    scene.settled = settle(world, scene.objects, scene.spec.settle_seconds)
