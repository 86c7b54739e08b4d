"""``simulate-conveyor`` with an object that is not in the library: a mesh file made here,
modelled with ``model-object``, its grasps recorded with ``record-grasp``, then picked."""

import pytest

SMALL = ("--set", "conveyor.image_width=320", "--set", "conveyor.image_height=240")


@pytest.fixture
def oval_bottle(manip, tmp_path):
    """An elliptic prism (7 × 4.9 × 14 cm, C2) from an STL file in a temp dir."""
    import trimesh

    mesh = trimesh.creation.cylinder(radius=0.035, height=0.14, sections=48)
    mesh.apply_scale([1.0, 0.7, 1.0])
    path = tmp_path / "mesh" / "oval.stl"
    path.parent.mkdir()
    mesh.export(path)
    r = manip(
        "model-object", "ovalbottle", "--mesh", str(path), "--color", "0.2,0.5,0.85", "--json"
    )
    assert r.returncode == 0, r
    assert r.json()["symmetry"] == "C2"
    r = manip(
        "record-grasp",
        "ovalbottle",
        "--hand",
        "parallel-jaw",
        "--sample",
        "10",
        "--verify",
        "--seed",
        "1",
        "--workers",
        "1",
        "--json",
    )
    assert r.returncode == 0, r
    assert (tmp_path / "grasps" / "ovalbottle.toml").exists()
    return "ovalbottle"


def test_a_mesh_object_recorded_here_is_picked_off_the_belt(manip, oval_bottle):
    r = manip(
        "simulate-conveyor",
        "--mode",
        "dynamic",
        "--picks",
        "1",
        "--objects",
        oval_bottle,
        "--workers",
        "1",
        *SMALL,
        "--json",
    )
    assert r.returncode == 0, r
    out = r.json()
    assert out["objects"] == [oval_bottle] and out["picks"] == 1
    # recognised as itself among the library's conveyor objects, localized and planned for
    assert out["failures"]["not_detected"] == 0
    assert out["localization_error_mm"]["mean"] is not None
    assert out["localization_error_mm"]["mean"] < 5.0
    assert out["planning_ms"]["median"] is not None
    assert out["successes"] + sum(out["failures"].values()) == 1
