"""The grasp database file: round trip, validation of corrupt files, goal regions."""

from __future__ import annotations

import math
import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w

from manipcli.errors import BadInput
from manipcli.grasps.database import (
    GoalRegion,
    Grasp,
    GraspDatabase,
    add_grasps,
    load_database,
    save_database,
    unique_names,
)
from manipcli.transforms import T_from_xyz_rpy


def _grasp(name: str, x: float = 0.0, verified: bool = False) -> Grasp:
    T = T_from_xyz_rpy([x, 0.01, 0.15], [math.pi, 0.2, 0.3])
    pre = T.copy()
    pre[:3, 3] -= 0.1 * T[:3, 2]
    return Grasp(
        name=name,
        hand="parallel-jaw",
        T_obj_grasp=T,
        T_obj_pregrasp=pre,
        postgrasp_lifts=np.array([[0, 0, 0.05], [0, 0, 0.1]]),
        preshape={"finger_joint1": 0.04, "finger_joint2": 0.04},
        goal_region=GoalRegion(0.01, 0.02, 0.15, math.pi),
        source="sampled" if verified else "explicit",
        verified=verified,
        verification={"lift": 0.149, "slip_mm": 0.5} if verified else None,
    )


def _db() -> GraspDatabase:
    grasps = [_grasp("g0"), _grasp("sampled-0", 0.02, True)]
    return GraspDatabase(object="box", object_hash="abc123", grasps=grasps)


def test_round_trip_keeps_every_field(tmp_path: Path) -> None:
    path = tmp_path / "grasps" / "box.toml"
    db = _db()
    save_database(db, path)
    tree = tomllib.loads(path.read_text())
    assert tree["schema_version"] == 1
    assert tree["object_hash"] == "abc123"
    assert "verification" not in tree["grasp"][0]  # TOML has no null: omitted
    back = load_database(path)
    assert back.object == "box" and back.object_hash == "abc123"
    assert back.names() == ["g0", "sampled-0"]
    for a, b in zip(db.grasps, back.grasps, strict=True):
        np.testing.assert_array_equal(a.T_obj_grasp, b.T_obj_grasp)
        np.testing.assert_array_equal(a.T_obj_pregrasp, b.T_obj_pregrasp)
        np.testing.assert_array_equal(a.postgrasp_lifts, b.postgrasp_lifts)
        assert (a.hand, a.preshape, a.goal_region) == (b.hand, b.preshape, b.goal_region)
        assert a.source == b.source
        assert (a.verified, a.verification) == (b.verified, b.verification)
    assert [p.name for p in path.parent.iterdir()] == ["box.toml"]  # no temporary left


def test_failed_write_leaves_the_old_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    path = tmp_path / "box.toml"
    save_database(_db(), path)
    before = path.read_bytes()

    def broken_replace(src, dst):
        raise OSError("disk full")

    monkeypatch.setattr(os, "replace", broken_replace)
    db = _db()
    add_grasps(db, [_grasp("g7")])
    with pytest.raises(OSError, match="disk full"):
        save_database(db, path)
    assert path.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["box.toml"]


def _write(path: Path, tree: dict) -> Path:
    path.write_text(tomli_w.dumps(tree))
    return path


def _tree() -> dict:
    from manipcli.grasps.database import database_to_dict

    return database_to_dict(_db())


@pytest.mark.parametrize(
    ("corrupt", "expect"),
    [
        (lambda t: t.update(schema_version=2), "schema_version"),
        (lambda t: t.pop("object"), "object"),
        (lambda t: t["grasp"][0].update(T_obj_grasp=[[1, 0, 0], [0, 1, 0]]), "T_obj_grasp"),
        (lambda t: t["grasp"][0]["T_obj_grasp"][0].__setitem__(0, 2.0), "rotation"),
        (lambda t: t["grasp"][0]["T_obj_pregrasp"][3].__setitem__(3, 0.0), "last row"),
        (lambda t: t["grasp"][1].update(name="g0"), "more than one grasp named 'g0'"),
        (lambda t: t["grasp"][0].update(colour="red"), "colour"),
        (lambda t: t["grasp"][0].update(source="dreamt"), "source"),
        (lambda t: t["grasp"][0]["goal_region"].update(theta=-1.0), "theta"),
        (lambda t: t["grasp"][0].update(postgrasp_lifts=[[0.0, 0.1]]), "postgrasp_lifts"),
    ],
)
def test_corrupt_files_are_bad_input_naming_the_file(tmp_path: Path, corrupt, expect: str) -> None:
    tree = _tree()
    corrupt(tree)
    path = _write(tmp_path / "box.toml", tree)
    with pytest.raises(BadInput, match=expect) as info:
        load_database(path)
    assert str(path) in str(info.value)
    assert "record-grasp" in str(info.value)


def test_unreadable_and_missing_files_are_bad_input(tmp_path: Path) -> None:
    garbage = tmp_path / "box.toml"
    garbage.write_bytes(b"\x00\xff[[grasp\n")
    with pytest.raises(BadInput, match="not valid TOML"):
        load_database(garbage)
    with pytest.raises(BadInput, match="does not exist"):
        load_database(tmp_path / "nothing.toml")


def test_add_grasps_replaces_by_name_and_appends_new() -> None:
    db = _db()
    replacement = _grasp("g0", x=0.05)
    add_grasps(db, [replacement, _grasp("g1")])
    assert db.names() == ["g0", "sampled-0", "g1"]
    assert db.get("g0") is replacement
    with pytest.raises(ValueError, match="repeat"):
        add_grasps(db, [_grasp("g2"), _grasp("g2")])
    with pytest.raises(BadInput, match="did you mean 'g1'"):
        db.get("g11")


def test_unique_names_skip_taken_ones() -> None:
    assert unique_names(["g0", "g2"], "g", 3) == ["g1", "g3", "g4"]
    assert unique_names([], "sampled-", 2) == ["sampled-0", "sampled-1"]


def test_stale_database_is_detected() -> None:
    db = _db()
    assert not db.is_stale("abc123")
    assert db.is_stale("def456")


def test_postgrasp_poses_are_world_translations_above_the_grasp() -> None:
    g = _grasp("g0")
    T_world_obj = T_from_xyz_rpy([0.5, 0.2, 0.8], [0.0, 0.0, 1.0])
    poses = g.postgrasp_poses(T_world_obj)
    T_world_grasp = T_world_obj @ g.T_obj_grasp
    assert poses.shape == (2, 4, 4)
    for pose, lift in zip(poses, g.postgrasp_lifts, strict=True):
        np.testing.assert_allclose(pose[:3, :3], T_world_grasp[:3, :3])
        np.testing.assert_allclose(pose[:3, 3] - T_world_grasp[:3, 3], lift)


def test_goal_region_wraps_yaw_by_the_symmetry() -> None:
    c4 = GoalRegion(0.01, 0.02, 0.1, math.pi / 2)
    assert c4.contains(0.0, 0.0, math.pi / 2)  # a quarter turn of a square is no error
    assert c4.contains(0.0, 0.0, -math.pi + 0.05)
    assert not c4.contains(0.0, 0.0, math.pi / 4)
    assert not c4.contains(0.011, 0.0, 0.0)
    assert c4.contains(0.0, -0.019, 0.0)
    assert not c4.contains(0.0, 0.021, 0.0)

    c1 = GoalRegion(0.01, 0.01, 0.1, 2 * math.pi)
    assert c1.contains(0.0, 0.0, 2 * math.pi - 0.05)
    assert not c1.contains(0.0, 0.0, math.pi)

    cinf = GoalRegion(0.01, 0.01, 0.1, 0.0)  # C-infinity: any yaw
    assert cinf.contains(0.0, 0.0, 2.0)
    assert not cinf.contains(0.02, 0.0, 0.0)

    inside = c4.contains(np.array([0.0, 0.0, 0.02]), np.zeros(3), np.array([0.0, math.pi, 0.0]))
    np.testing.assert_array_equal(inside, [True, True, False])
