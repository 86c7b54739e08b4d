"""Object models in pybullet: the URDF loads, the mass is right, models rest where they should.

The core never imports pybullet; this test does, to check the files the simulator reads.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from manipcli.config import ModelObjectConfig
from manipcli.objects.build import build_model

pybullet = pytest.importorskip("pybullet")
from pybullet_utils.bullet_client import BulletClient  # noqa: E402

FAST = ModelObjectConfig(sdf_resolution=0.01, sdf_padding=0.01, max_convex_hulls=12)

CUP = """schema_version = 1
units = "m"
color = [0.2, 0.4, 0.9]
[[part]]
shape = "cylinder"
radius = 0.045
height = 0.1
xyz = [0.0, 0.0, 0.05]
[[part]]
shape = "cylinder"
radius = 0.039
height = 0.1
xyz = [0.0, 0.0, 0.058]
operation = "difference"
"""


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict:
    tmp = tmp_path_factory.mktemp("pb")
    (tmp / "cup.toml").write_text(CUP)
    brick, _ = build_model(
        "brick", primitive="box 0.1 0.06 0.04", out_root=tmp, config=FAST, mass=0.4
    )
    cup, _ = build_model("cup", composite_file=tmp / "cup.toml", out_root=tmp, config=FAST)
    return {"brick": brick, "cup": cup}


@pytest.fixture
def client():
    c = BulletClient(connection_mode=pybullet.DIRECT)
    c.setGravity(0.0, 0.0, -9.81)
    plane = c.createCollisionShape(pybullet.GEOM_PLANE)
    c.createMultiBody(0.0, plane)
    yield c
    c.disconnect()


def _settle(c, steps: int = 720) -> None:
    for _ in range(steps):
        c.stepSimulation()


def test_urdf_loads_with_the_models_mass_and_inertia(client, models):
    brick = models["brick"]
    # without the flag pybullet would recompute the inertia from the collision shapes
    body = client.loadURDF(str(brick.urdf_path), flags=pybullet.URDF_USE_INERTIA_FROM_FILE)
    info = client.getDynamicsInfo(body, -1)
    assert info[0] == pytest.approx(0.4)
    # pybullet keeps the principal moments; a box's inertia is already diagonal
    assert np.array(info[2]) == pytest.approx(np.diag(brick.inertia), rel=1e-6)
    assert np.array(info[3]) == pytest.approx(brick.center_of_mass, abs=1e-9)  # inertial origin
    shape = client.getVisualShapeData(body)[0]
    assert shape[7] == pytest.approx(brick.color)


def test_a_dropped_brick_comes_to_rest_on_the_table(client, models):
    brick = models["brick"]
    body = client.loadURDF(
        str(brick.urdf_path),
        basePosition=[0.0, 0.0, 0.05],
        flags=pybullet.URDF_USE_INERTIA_FROM_FILE,
    )
    _settle(client)
    pos, orn = client.getBasePositionAndOrientation(body)
    # the base position is the inertial frame: the centre of mass, 2 cm above the table
    assert pos[2] == pytest.approx(0.02, abs=0.003)
    assert abs(orn[3]) == pytest.approx(1.0, abs=1e-3)  # upright
    speed = np.linalg.norm(client.getBaseVelocity(body)[0])
    assert speed < 1e-2


def test_convex_parts_keep_the_cup_hollow(client, models):
    cup = models["cup"]
    body = client.loadURDF(
        str(cup.urdf_path), basePosition=[0.0, 0.0, 0.01], flags=pybullet.URDF_USE_INERTIA_FROM_FILE
    )
    _settle(client, 240)
    pos, _ = client.getBasePositionAndOrientation(body)
    assert pos[2] == pytest.approx(cup.center_of_mass[2], abs=0.004)
    # a marble dropped into the cup falls to its floor (8 mm thick), not onto a lid that a
    # single convex hull would put over the opening
    marble = client.createMultiBody(
        0.005,
        client.createCollisionShape(pybullet.GEOM_SPHERE, radius=0.008),
        basePosition=[0.0, 0.0, 0.2],
    )
    _settle(client)
    z = client.getBasePositionAndOrientation(marble)[0][2]
    assert z < 0.05, z  # well below the rim at 0.1
    assert z > 0.008  # and above the table: inside the cup
    assert len(Path(cup.convex_parts_path).read_text().split("\no ")) > 1
