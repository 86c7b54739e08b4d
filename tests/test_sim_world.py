"""The simulation layer's World: silence, frames, quaternion order, contacts, joints."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from manipcli.config import SimConfig
from manipcli.sim.world import World
from manipcli.transforms import T_from_xyz_rpy, rot_z

REPO = Path(__file__).resolve().parents[1]

# A body whose inertial frame is offset and turned from its link frame: pybullet reports
# the inertial frame, World must report the link frame.
OFFSET_URDF = """<?xml version="1.0"?>
<robot name="offset">
  <link name="base">
    <inertial><origin xyz="0.05 -0.02 0.03" rpy="0.3 0.1 0.7"/><mass value="0.5"/>
      <inertia ixx="1e-3" ixy="0" ixz="0" iyy="2e-3" iyz="0" izz="3e-3"/></inertial>
    <collision><geometry><box size="0.1 0.08 0.06"/></geometry></collision>
  </link>
</robot>
"""


def _env() -> dict[str, str]:
    env = dict(os.environ)
    extra = [str(REPO), str(REPO / "_alias")]
    env["PYTHONPATH"] = os.pathsep.join(extra + [p for p in sys.path if p])
    return env


def test_creating_a_world_prints_nothing(tmp_path: Path) -> None:
    (tmp_path / "offset.urdf").write_text(OFFSET_URDF)
    code = (
        "import numpy as np\n"
        "from manipcli.sim.world import World\n"
        "with World() as w:\n"
        "    w.add_plane()\n"
        f"    w.load_urdf({str(tmp_path / 'offset.urdf')!r}, np.eye(4))\n"
        "    w.step(5)\n"
        "print('done')\n"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        env=_env(),
        timeout=60,
        check=False,
    )
    assert proc.returncode == 0, proc.stderr
    # only the script's own line: no "argv[0]=" or build banner from pybullet's C code
    assert proc.stdout == "done\n"
    assert "pybullet build time" not in proc.stderr


def test_body_pose_is_the_link_frame_not_the_inertial_frame(tmp_path: Path) -> None:
    path = tmp_path / "offset.urdf"
    path.write_text(OFFSET_URDF)
    T = T_from_xyz_rpy([0.3, -0.1, 0.4], [0.2, -0.4, 1.1])
    with World() as world:
        body = world.load_urdf(path, T)
        np.testing.assert_allclose(world.body_pose(body), T, atol=1e-9)
        T2 = T_from_xyz_rpy([-0.2, 0.5, 0.1], [-1.0, 0.3, 2.5])
        world.set_body_pose(body, T2)
        np.testing.assert_allclose(world.body_pose(body), T2, atol=1e-9)
        # pybullet's own report is the centre of mass, 0.05 m along the link's x etc.
        com = np.asarray(world.client.getBasePositionAndOrientation(body)[0])
        np.testing.assert_allclose(com, T2[:3, :3] @ [0.05, -0.02, 0.03] + T2[:3, 3], atol=1e-9)


def test_quaternions_reach_pybullet_as_xyzw() -> None:
    with World() as world:
        body = world.add_box([0.1, 0.1, 0.1], np.eye(4), mass=0.0)
        T = np.eye(4)
        T[:3, :3] = rot_z(np.pi / 2)
        world.set_body_pose(body, T)
        _, quat = world.client.getBasePositionAndOrientation(body)
        np.testing.assert_allclose(quat, [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)], atol=1e-9)
        np.testing.assert_allclose(world.body_pose(body), T, atol=1e-9)


def test_box_resting_on_the_plane_has_upward_contacts_carrying_its_weight() -> None:
    config = SimConfig()
    with World(config) as world:
        plane = world.add_plane()
        box = world.add_box([0.1, 0.1, 0.1], T_from_xyz_rpy([0, 0, 0.06]), mass=2.0)
        world.step(world.steps_for(1.0))
        assert world.body_pose(box)[2, 3] == pytest.approx(0.05, abs=1e-3)
        contacts = world.contacts(box, plane)
        assert contacts, "a resting box must touch the plane"
        for c in contacts:
            np.testing.assert_allclose(c.normal_on_b, [0, 0, 1], atol=1e-6)
            assert abs(c.distance) < 1e-3
            assert c.position_on_a[2] == pytest.approx(0.0, abs=2e-3)
        total = sum(c.normal_force for c in contacts)
        assert total == pytest.approx(2.0 * abs(config.gravity), rel=0.05)
        assert world.contacts(box, box + 100) == []


def test_two_worlds_do_not_share_bodies() -> None:
    with World() as a, World() as b:
        a.add_plane()
        a.add_box([0.1, 0.1, 0.1], np.eye(4))
        assert a.client.getNumBodies() == 2
        assert b.client.getNumBodies() == 0


def test_config_reaches_the_engine() -> None:
    config = SimConfig(timestep=0.002, gravity=-3.0, solver_iterations=7)
    with World(config) as world:
        params = world.client.getPhysicsEngineParameters()
        assert params["fixedTimeStep"] == pytest.approx(0.002)
        assert params["numSolverIterations"] == 7
        assert params["gravityAccelerationZ"] == pytest.approx(-3.0)
        box = world.add_box([0.1, 0.1, 0.1], T_from_xyz_rpy([0, 0, 1.0]))
        world.step(world.steps_for(0.5))
        assert world.time == pytest.approx(0.5)
        # free fall under the configured gravity: z = 1 - g t^2 / 2
        assert world.body_pose(box)[2, 3] == pytest.approx(1.0 - 0.5 * 3.0 * 0.25, abs=0.01)
        assert world.client.getDynamicsInfo(box, -1)[1] == pytest.approx(config.lateral_friction)


def test_fixed_constraint_drives_a_body_and_joint_helpers() -> None:
    from manip_plugins.hands.parallel_jaw import URDF_PATH

    T = T_from_xyz_rpy([0, 0, 0.5], [0.4, 0, 0])
    with World() as world:
        body = world.load_urdf(URDF_PATH, T)
        cid = world.add_fixed_constraint(body, T, max_force=500.0)
        world.step(world.steps_for(0.3))  # gravity must not make it sag
        np.testing.assert_allclose(world.body_pose(body), T, atol=1e-3)
        T2 = T_from_xyz_rpy([0.05, 0.02, 0.55], [0.2, 0.1, 0.3])
        world.move_constraint(cid, T2, max_force=500.0)
        world.step(world.steps_for(1.0))
        np.testing.assert_allclose(world.body_pose(body), T2, atol=2e-3)

        names = [j.name for j in world.joints(body)]
        assert names == ["finger_joint1", "finger_joint2"]
        joints = world.joint_indices(body, ["finger_joint2", "finger_joint1"])
        assert joints == [1, 0]
        with pytest.raises(KeyError, match="nope"):
            world.joint_indices(body, ["nope"])
        world.reset_joints(body, joints, [0.01, 0.03])
        np.testing.assert_allclose(world.joint_positions(body, joints), [0.01, 0.03])
        world.drive_joints(body, joints, [0.02, 0.02], max_force=50.0, max_velocity=0.1)
        world.step(world.steps_for(0.5))
        np.testing.assert_allclose(world.joint_positions(body, joints), [0.02, 0.02], atol=1e-4)


def test_closest_points_see_overlap_without_stepping() -> None:
    with World() as world:
        a = world.add_box([0.1, 0.1, 0.1], np.eye(4), mass=0.0)
        b = world.add_box([0.1, 0.1, 0.1], T_from_xyz_rpy([0.09, 0, 0]), mass=0.0)
        assert world.penetration(a, b) == pytest.approx(0.01, abs=2e-3)
        world.set_body_pose(b, T_from_xyz_rpy([0.2, 0, 0]))
        assert world.penetration(a, b) == 0.0
        assert world.closest_points(a, b, 0.2)[0].distance == pytest.approx(0.1, abs=2e-3)


def _tumble(world: World) -> np.ndarray:
    """A tilted box dropped onto the plane and left to bounce: its pose after 0.5 s."""
    world.add_plane(0.0)
    box = world.add_box((0.05, 0.03, 0.02), T_from_xyz_rpy([0, 0, 0.2], [0.4, 0.3, 0.2]), 0.2)
    world.step(world.steps_for(0.5))
    return world.body_pose(box)


def test_a_reset_world_is_empty_and_replays_a_fresh_one_exactly() -> None:
    config = SimConfig(timestep=1 / 240, solver_iterations=30)
    with World(config) as fresh:
        expected = _tumble(fresh)
    with World(SimConfig(timestep=1 / 100, solver_iterations=5)) as world:
        _tumble(world)
        world.reset(config)
        assert world.steps == 0 and world.client.getNumBodies() == 0
        assert world.config == config
        np.testing.assert_array_equal(_tumble(world), expected)
    with pytest.raises(RuntimeError, match="closed"):
        world.reset()
