"""Grasp verification in pybullet, and record_grasps end to end on a box model.

The object model here is a stand-in with the ObjectModel contract's fields that these
functions use (root, urdf_file, mesh(), planar_symmetry_period(), …), written from a
trimesh box, so the tests do not depend on model-object.
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from manip_plugins.hands.parallel_jaw import ParallelJawHand
from manipcli import plugins
from manipcli.config import RecordGraspConfig, SimConfig
from manipcli.errors import BadInput
from manipcli.executors.trials import Trial
from manipcli.grasps.record import record_grasps, run_inline
from manipcli.grasps.sampling import explicit_grasp
from manipcli.sim.verify import verify_grasp, verify_payload

URDF = """<?xml version="1.0"?>
<robot name="{name}">
  <link name="base">
    <inertial><origin xyz="0 0 {cz}" rpy="0 0 0"/><mass value="{mass}"/>
      <inertia ixx="{ixx}" ixy="0" ixz="0" iyy="{iyy}" iyz="0" izz="{izz}"/></inertial>
    <visual><geometry><mesh filename="collision.obj"/></geometry></visual>
    <collision><geometry><mesh filename="convex.obj"/></geometry></collision>
  </link>
</robot>
"""


@dataclasses.dataclass(frozen=True)
class BoxModel:
    name: str
    root: Path
    mass: float
    symmetry_order: int
    input_hash: str = "0" * 64
    urdf_file: str = "model.urdf"
    collision_mesh_file: str = "collision.obj"

    @property
    def urdf_path(self) -> Path:
        return self.root / self.urdf_file

    def mesh(self) -> trimesh.Trimesh:
        return trimesh.load(self.root / self.collision_mesh_file, force="mesh")

    def planar_symmetry_period(self) -> float:
        return 0.0 if self.symmetry_order == 0 else 2 * math.pi / self.symmetry_order


def make_box_model(root: Path, size=(0.06, 0.06, 0.12), density: float = 500.0) -> BoxModel:
    root.mkdir(parents=True, exist_ok=True)
    mesh = trimesh.creation.box(size)
    mesh.apply_translation([0, 0, size[2] / 2])
    mesh.export(root / "collision.obj")
    mesh.export(root / "convex.obj")
    mass = density * float(np.prod(size))
    x, y, z = size
    (root / "model.urdf").write_text(
        URDF.format(
            name="box",
            cz=z / 2,
            mass=mass,
            ixx=mass * (y * y + z * z) / 12,
            iyy=mass * (x * x + z * z) / 12,
            izz=mass * (x * x + y * y) / 12,
        )
    )
    return BoxModel(name="box", root=root, mass=mass, symmetry_order=4 if x == y else 2)


@pytest.fixture
def box(tmp_path: Path) -> BoxModel:
    return make_box_model(tmp_path / "objects" / "box")


@pytest.fixture(autouse=True)
def _hand_registered():
    plugins.register("hands", "parallel-jaw", ParallelJawHand)
    yield
    plugins.unregister("hands", "parallel-jaw")


def _verify(
    model: BoxModel,
    grasp: str,
    offset: float = 0.1,
    hand_config: dict | None = None,
    record: RecordGraspConfig | None = None,
) -> dict:
    T, pre = explicit_grasp(grasp, offset)
    payload = verify_payload(
        object_name=model.name,
        object_root=model.root,
        urdf_file=model.urdf_file,
        hand_cls=ParallelJawHand,
        hand_config=hand_config or {},
        grasp_name="g",
        T_obj_grasp=T,
        T_obj_pregrasp=pre,
        preshape={},
        sim_config=SimConfig(),
        record_config=record or RecordGraspConfig(),
    )
    json.dumps(payload)  # plain data: any executor can ship it
    return verify_grasp(Trial(index=0, seed=0, payload=payload))


# a top-down grasp on the box's top 3 cm: palm 1.5 cm above the top face
TOP_DOWN = f"0 0 {0.12 + 0.015} {math.pi} 0 0"


def test_top_down_grasp_holds(box: BoxModel) -> None:
    record = RecordGraspConfig(lift_height=0.12, hold_seconds=0.5)
    result = _verify(box, TOP_DOWN, record=record)
    assert result["kept"] is True, result
    assert result["reason"] is None
    assert result["lift"] == pytest.approx(0.12, abs=0.005)
    assert result["slip_mm"] < 5.0
    assert result["fingers_touching"] == 2
    # the fingers stopped on the 6 cm box: about 3 cm each (pybullet keeps a ~1 mm margin)
    np.testing.assert_allclose(result["encoders"], [0.03, 0.03], atol=0.002)


def test_grasp_beside_the_object_has_no_contact(box: BoxModel) -> None:
    result = _verify(box, f"0.15 0 0.135 {math.pi} 0 0")
    assert (result["kept"], result["reason"]) == (False, "no contact")


def test_grasp_inside_the_object_collides_at_pregrasp(box: BoxModel) -> None:
    # the hand frame at the box centre, approaching sideways, pregrasp still inside
    result = _verify(box, f"0 0 0.06 0 {math.pi / 2} 0", offset=0.01)
    assert (result["kept"], result["reason"]) == (False, "collision at pregrasp")


def test_palm_driven_into_the_object_is_a_collision_on_approach(box: BoxModel) -> None:
    # side approach along +x whose palm ends 1 cm inside the box's -x face
    result = _verify(box, f"-0.02 0 0.06 0 {math.pi / 2} 0")
    assert (result["kept"], result["reason"]) == (False, "collision on approach")


def test_fingers_driven_into_the_table_are_a_collision_on_approach(box: BoxModel) -> None:
    result = _verify(box, f"0.15 0 0.03 {math.pi} 0 0")
    assert (result["kept"], result["reason"]) == (False, "collision on approach")


def test_weak_grip_slips(box: BoxModel) -> None:
    # 0.5 N per finger: friction carries < 1 N of the box's ~2 N weight
    result = _verify(
        box,
        TOP_DOWN,
        hand_config={"grasp_force": 0.5},
        record=RecordGraspConfig(lift_height=0.1, hold_seconds=0.5),
    )
    assert (result["kept"], result["reason"]) == (False, "slipped")
    assert result["lift"] < 0.05


def test_verification_is_deterministic(box: BoxModel) -> None:
    assert _verify(box, TOP_DOWN) == _verify(box, TOP_DOWN)


def test_hand_found_by_target_when_not_registered(box: BoxModel) -> None:
    plugins.unregister("hands", "parallel-jaw")
    T, pre = explicit_grasp(TOP_DOWN, 0.1)
    payload = verify_payload(
        object_name=box.name,
        object_root=box.root,
        urdf_file=box.urdf_file,
        hand_cls=ParallelJawHand,
        hand_config={},
        grasp_name="g",
        T_obj_grasp=T,
        T_obj_pregrasp=pre,
        preshape={},
        sim_config=SimConfig(),
        record_config=RecordGraspConfig(hold_seconds=0.2),
    )
    payload["hand"] = "not-installed-anywhere"
    assert verify_grasp(Trial(0, 0, payload))["kept"] is True
    payload["hand_target"] = ""
    with pytest.raises(BadInput, match="not-installed-anywhere"):
        verify_grasp(Trial(0, 0, payload))


def test_sampled_box_grasps_mostly_verify(box: BoxModel) -> None:
    calls = []

    def run_trials(fn, payloads):
        calls.append(len(payloads))
        return run_inline(fn, payloads, seed=5)

    result = record_grasps(
        box,
        ParallelJawHand,
        sample=12,
        verify=True,
        rng=np.random.default_rng(4),
        config=RecordGraspConfig(hold_seconds=0.5),
        run_trials=run_trials,
    )
    assert calls == [12]
    assert len(result.candidates) == 12
    assert len(result.kept) >= 10, result.summary()
    assert len(result.kept) + len(result.rejected) == 12
    for g in result.kept:
        assert g.verified and g.source == "sampled"
        assert g.verification["lift"] == pytest.approx(0.15, abs=0.01)
    json.dumps(result.summary())


def test_record_without_verify_returns_named_candidates(box: BoxModel) -> None:
    config = RecordGraspConfig(postgrasp_lifts=[0.04, 0.08])
    hand = ParallelJawHand()
    result = record_grasps(
        box,
        hand,
        explicit=[TOP_DOWN, "0 0 0.2 3.1416 0 1.0"],
        pregrasp_offset=0.05,
        sample=3,
        rng=np.random.default_rng(0),
        config=config,
        taken_names=["g0", "sampled-1"],
    )
    names = [g.name for g in result.candidates]
    assert names == ["g1", "g2", "sampled-0", "sampled-2", "sampled-3"]
    assert result.kept == result.candidates and result.rejected == []
    g = result.candidates[0]
    assert g.source == "explicit" and not g.verified and g.verification is None
    np.testing.assert_allclose(
        g.T_obj_pregrasp[:3, 3], g.T_obj_grasp[:3, 3] - 0.05 * g.T_obj_grasp[:3, 2]
    )
    np.testing.assert_allclose(g.postgrasp_lifts, [[0, 0, 0.04], [0, 0, 0.08]])
    assert g.preshape == {"finger_joint1": 0.04, "finger_joint2": 0.04}
    assert g.goal_region.theta_period == pytest.approx(math.pi / 2)  # the square box is C4
    assert g.goal_region.x == config.goal_tolerance.x
    assert all(c.hand == "parallel-jaw" for c in result.candidates)


def test_record_rejects_bad_explicit_grasp_before_any_work(box: BoxModel) -> None:
    def run_trials(fn, payloads):
        raise AssertionError("no trial may run")

    with pytest.raises(BadInput, match="expected 6"):
        record_grasps(
            box,
            ParallelJawHand,
            explicit=[TOP_DOWN, "1 2 3"],
            sample=5,
            verify=True,
            rng=np.random.default_rng(0),
            run_trials=run_trials,
        )
    with pytest.raises(BadInput, match="pregrasp"):
        record_grasps(
            box,
            ParallelJawHand,
            explicit=[TOP_DOWN],
            pregrasp_offset=-0.1,
            rng=np.random.default_rng(0),
            run_trials=run_trials,
        )


def test_record_reports_rejected_explicit_grasps_with_reasons(box: BoxModel) -> None:
    result = record_grasps(
        box,
        ParallelJawHand,
        explicit=[TOP_DOWN, f"0.15 0 0.135 {math.pi} 0 0"],
        verify=True,
        rng=np.random.default_rng(0),
        config=RecordGraspConfig(hold_seconds=0.3),
    )
    assert [g.name for g in result.kept] == ["g0"]
    assert [(r.grasp.name, r.reason) for r in result.rejected] == [("g1", "no contact")]
    assert result.summary()["rejected"] == [
        {"name": "g1", "source": "explicit", "reason": "no contact"}
    ]
