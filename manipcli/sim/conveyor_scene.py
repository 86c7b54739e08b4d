"""The conveyor cell in pybullet: belt, two Franka Panda arms with their hands, bins, objects.

Built from ``manipcli.conveyor.layout.ConveyorLayout`` so the planner's collision model
and the simulated world agree.

Belt. A static box; its surface carries objects: every physics step, an object
touching the belt (and not pinched by both fingers of a hand) gets the belt's
horizontal velocity (a belt that does not let objects slip, as a rubber belt under
light objects), its vertical velocity left to physics. A moving belt's box has no
friction: friction against the static box would brake the objects' bottoms and tip
tall ones over.

Arms. ``pybullet_data/franka_panda/panda.urdf`` (seven joints, the Franka hand with two
fingers), fixed base. The joints follow trajectory samples through position motors
(target position and velocity, the Panda's published torque limits); the fingers are
position motors limited to ``grasp_force`` each.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from manipcli.conveyor import panda
from manipcli.conveyor.layout import ArmSite, ConveyorLayout, bin_stand, bin_walls
from manipcli.sim.world import World

ARM_TORQUES = [87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0]
FINGER_OPEN = 0.04


def panda_urdf() -> str:
    """pybullet_data's Panda with its collision meshes as visuals, written once per machine.

    The camera renders with TinyRenderer on the CPU; the visual meshes (about 1 MB of
    triangles per link) make a 640×480 frame several times slower than the collision
    meshes, and the depth image sees the same shapes either way.
    """
    import hashlib
    import os
    import tempfile
    from pathlib import Path

    import pybullet_data

    root = Path(pybullet_data.getDataPath()) / "franka_panda"
    text = (root / "panda.urdf").read_text()
    text = text.replace("package://meshes/visual/", "package://meshes/collision/")
    text = text.replace("package://meshes/", f"{root}/meshes/")
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    out = Path(tempfile.gettempdir()) / f"manip-panda-{digest}.urdf"
    if not out.exists():
        tmp = out.with_name(f".tmp-{os.getpid()}-{out.name}")
        tmp.write_text(text)
        os.replace(tmp, out)
    return str(out)


@dataclass
class SimArm:
    """One simulated Panda: body id, joint indices, finger joints, its site."""

    site: ArmSite
    body: int
    joints: list[int]
    fingers: list[int]
    q_wait: np.ndarray
    grasp_force: float = 40.0
    finger_speed: float = 0.2

    def command(self, world: World, q: np.ndarray, qd: np.ndarray | None = None) -> None:
        """Drive the arm's motors towards ``q`` (7,) at velocity ``qd``."""
        c = world.client
        kwargs = {}
        if qd is not None:
            kwargs["targetVelocities"] = [float(v) for v in qd]
        c.setJointMotorControlArray(
            self.body,
            self.joints,
            world.pb.POSITION_CONTROL,
            targetPositions=[float(v) for v in q],
            forces=ARM_TORQUES,
            positionGains=[0.3] * 7,
            velocityGains=[1.0] * 7,
            **kwargs,
        )

    def reset(self, world: World, q: np.ndarray) -> None:
        world.reset_joints(self.body, self.joints, list(q))
        self.command(world, q, np.zeros(7))

    def q(self, world: World) -> np.ndarray:
        """Joint encoders (7,); clamped into the limits (the motors overshoot by ~1e-10)."""
        return np.clip(world.joint_positions(self.body, self.joints), panda.LOWER, panda.UPPER)

    def set_fingers(self, world: World, opening: float) -> None:
        """Drive both fingers to ``opening`` per finger (0 closed, 0.04 open)."""
        world.drive_joints(
            self.body,
            self.fingers,
            [float(opening)] * 2,
            max_force=self.grasp_force,
            max_velocity=self.finger_speed,
        )

    def finger_positions(self, world: World) -> np.ndarray:
        return world.joint_positions(self.body, self.fingers)

    def finger_links(self) -> list[int]:
        return list(self.fingers)


@dataclass
class ConveyorScene:
    """The built cell: world bodies, arms, belt speed and the objects on it."""

    world: World
    layout: ConveyorLayout
    belt: int
    arms: list[SimArm]
    bins: list[int]
    belt_velocity: np.ndarray  # (2,) m/s
    objects: dict[int, str] = field(default_factory=dict)  # body → model name

    def step(self, n: int = 1) -> None:
        """Advance the physics ``n`` steps, the belt carrying what lies on it."""
        c = self.world.client
        moving = np.linalg.norm(self.belt_velocity) > 0
        for _ in range(int(n)):
            if moving:
                for body in self.objects:
                    # the belt carries what lies on it, unless a hand holds it (both
                    # fingers on it): a belt's friction would not tear it out of a grip
                    if c.getContactPoints(bodyA=body, bodyB=self.belt) and not any(
                        self._pinched(body, arm) for arm in self.arms
                    ):
                        v, w = c.getBaseVelocity(body)
                        c.resetBaseVelocity(
                            body,
                            [float(self.belt_velocity[0]), float(self.belt_velocity[1]), v[2]],
                            w,
                        )
            self.world.step(1)

    def _pinched(self, body: int, arm: SimArm) -> bool:
        links = {p[4] for p in self.world.client.getContactPoints(bodyA=arm.body, bodyB=body)}
        return all(f in links for f in arm.fingers)

    def spawn(self, model, x: float, y: float, yaw: float) -> int:
        """Put object ``model`` upright on the belt at (x, y, yaw); body id."""
        from manipcli.transforms import T_planar

        z = self.layout.belt_height + 0.002
        body = self.world.load_object(model, T_planar(x, y, yaw, z))
        self.objects[body] = model.name
        if np.linalg.norm(self.belt_velocity) > 0:
            v = self.belt_velocity
            self.world.client.resetBaseVelocity(body, [float(v[0]), float(v[1]), 0.0], [0, 0, 0])
        return body

    def remove(self, body: int) -> None:
        self.objects.pop(body, None)
        self.world.remove_body(body)


def build_scene(world: World, layout: ConveyorLayout, belt_speed: float) -> ConveyorScene:
    """Belt, pedestals, bins (walls and floor), floor plane and two Pandas at their sites."""
    world.add_plane(0.0)
    bb = layout.belt_box()
    belt = world.add_box(bb.size, _T(bb.centre), mass=0.0, color=(0.15, 0.15, 0.17, 1.0))
    for arm in layout.arms:
        p = layout.pedestal(arm)
        world.add_box(p.size, _T(p.centre), mass=0.0, color=(0.5, 0.5, 0.55, 1.0))
    bins = []
    for arm in layout.arms:
        for wall in [*bin_walls(arm.bin), bin_stand(arm.bin)]:
            bins.append(
                world.add_box(wall.size, _T(wall.centre), mass=0.0, color=(0.2, 0.45, 0.8, 1.0))
            )
    arms = []
    for site in layout.arms:
        body = world.load_urdf(panda_urdf(), site.T_world_base, fixed=True)
        joints = world.joint_indices(body, [f"panda_joint{i}" for i in range(1, 8)])
        fingers = world.joint_indices(body, ["panda_finger_joint1", "panda_finger_joint2"])
        world.set_friction(body, 1.0, links=fingers)
        arm = SimArm(site, body, joints, fingers, panda.WAIT.copy())
        arm.reset(world, arm.q_wait)
        world.reset_joints(body, fingers, [FINGER_OPEN, FINGER_OPEN])
        arm.set_fingers(world, FINGER_OPEN)
        arms.append(arm)
    if belt_speed > 0:
        # the belt's motion is imposed on what lies on it (``ConveyorScene.step``); friction
        # against the static box would only brake the objects' bottoms and tip them over
        world.set_friction(belt, 0.0)
    direction = layout.direction
    return ConveyorScene(world, layout, belt, arms, bins, direction * float(belt_speed))


def _T(centre) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = centre
    return T
