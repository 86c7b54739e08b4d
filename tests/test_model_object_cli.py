"""`manip model-object` end to end on meshes that are not in the repository."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh
from cli_helpers import assert_bad_input

from manipcli.objects.model import load_model
from manipcli.runs.reader import read_run


def test_mesh_in_metres_gives_a_complete_model(manip, tmp_path):
    mesh = trimesh.creation.icosphere(subdivisions=3, radius=0.04)
    mesh.apply_translation([0.3, -0.2, 0.5])  # anywhere: the model frame is normalised
    mesh.export(tmp_path / "ball.obj")
    r = manip("model-object", "ball", "--mesh", "ball.obj", "--json")
    assert r.returncode == 0, r
    out = r.json()
    root = tmp_path / "objects" / "ball"
    for name in ("model.toml", "model.urdf", "collision.obj", "convex.obj", "sdf.npz"):
        assert (root / name).exists(), name
        assert any(a.endswith(name) for a in out["artifacts"])
    # the field of the convex parts the simulator collides with: for a convex ball it is
    # the mesh's own, to within the hull's facets
    model = load_model(root, name="ball")
    assert (root / "contact_sdf.npz").exists()
    assert np.abs(model.contact_sdf().values - model.sdf().values).max() < 0.002
    assert out["symmetry"] == "Cinf"
    assert out["extents"] == pytest.approx([0.08] * 3, abs=0.003)
    run = read_run(tmp_path / out["run"])
    assert run.complete and run.inputs[0]["role"] == "mesh"
    assert "/object/scene" in run.topics()


def test_millimetre_mesh_needs_scale(manip, tmp_path):
    trimesh.creation.box([100.0, 50.0, 200.0]).export(tmp_path / "brick.stl")
    r = manip("model-object", "brick", "--mesh", "brick.stl")
    assert_bad_input(r, "millimetres", "--scale")
    assert not (tmp_path / "objects" / "brick").exists()
    r = manip("model-object", "brick", "--mesh", "brick.stl", "--scale", "0.001", "--json")
    assert r.returncode == 0, r
    assert r.json()["extents"] == pytest.approx([0.1, 0.05, 0.2], abs=1e-6)
    assert "warning" in r.stderr and "0.001" in r.stderr
    assert r.json()["symmetry"] == "C2"


def test_slightly_open_mesh_is_repaired(manip, tmp_path):
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.1, sections=48)
    keep = np.ones(len(mesh.faces), bool)
    keep[[5]] = False  # a missing triangle: a small hole
    open_mesh = trimesh.Trimesh(mesh.vertices, mesh.faces[keep], process=False)
    assert not open_mesh.is_watertight
    open_mesh.export(tmp_path / "tin.ply")
    r = manip("model-object", "tin", "--mesh", "tin.ply", "--json")
    assert r.returncode == 0, r
    repaired = trimesh.load(tmp_path / "objects" / "tin" / "collision.obj", force="mesh")
    assert repaired.is_watertight
    assert repaired.volume == pytest.approx(np.pi * 0.03**2 * 0.1, rel=0.03)


def test_glb_scene_is_accepted(manip, tmp_path):
    scene = trimesh.Scene([trimesh.creation.box([0.05, 0.05, 0.05])])
    scene.export(tmp_path / "cube.glb")
    r = manip("model-object", "cube", "--mesh", "cube.glb", "--json")
    assert r.returncode == 0, r
    assert r.json()["symmetry"] == "C4"


@pytest.mark.parametrize(
    "content, words",
    [
        (b"", ("empty",)),
        (bytes(range(256)) * 20, ("cube.obj",)),
    ],
)
def test_garbage_mesh_files_fail_cleanly(manip, tmp_path, content, words):
    (tmp_path / "cube.obj").write_bytes(content)
    r = manip("model-object", "cube", "--mesh", "cube.obj")
    assert_bad_input(r, *words)
    assert not (tmp_path / "objects").exists() or not any((tmp_path / "objects").iterdir())


def test_wide_open_mesh_is_refused_with_the_reason(manip, tmp_path):
    mesh = trimesh.creation.box([0.1, 0.1, 0.1])
    half = trimesh.Trimesh(mesh.vertices, mesh.faces[:6], process=False)  # half the faces
    half.export(tmp_path / "shell.stl")
    r = manip("model-object", "shell", "--mesh", "shell.stl")
    assert_bad_input(r, "watertight")
    assert not (tmp_path / "objects" / "shell").exists()


@pytest.mark.parametrize(
    "spec", ["box 0.1 nan 0.2", "box 0.1 -0.05 0.2", "cylinder 0.02", "pyramid 1 2 3", "sphere 0"]
)
def test_bad_primitives_fail_cleanly(manip, tmp_path, spec):
    r = manip("model-object", "thing", "--primitive", spec)
    assert_bad_input(r)
    assert not (tmp_path / "objects" / "thing").exists()


def test_contradictory_sources_and_bad_names(manip, tmp_path):
    trimesh.creation.box([0.1, 0.1, 0.1]).export(tmp_path / "b.stl")
    assert_bad_input(manip("model-object", "b", "--mesh", "b.stl", "--primitive", "sphere 0.1"))
    assert_bad_input(manip("model-object", "b"))
    assert_bad_input(manip("model-object", "Bad Name", "--primitive", "sphere 0.1"))
    assert_bad_input(manip("model-object", "b", "--mesh", "missing.stl"), "missing.stl")
    assert_bad_input(
        manip("model-object", "b", "--primitive", "sphere 0.1", "--color", "red"), "--color"
    )


def test_composite_with_unknown_key_names_part_and_key(manip, tmp_path):
    (tmp_path / "c.toml").write_text(
        'schema_version = 1\nunits = "m"\n[[part]]\nshape = "box"\nsize = [0.1, 0.1, 0.1]\n'
        '[[part]]\nshape = "sphere"\nradus = 0.05\n'
    )
    r = manip("model-object", "c", "--composite", "c.toml")
    assert_bad_input(r, "radus")


def test_corrupt_model_toml_is_bad_input_for_later_commands(manip, tmp_path):
    assert manip("model-object", "peg", "--primitive", "cylinder 0.01 0.08").returncode == 0
    (tmp_path / "objects" / "peg" / "model.toml").write_text("schema_version = [")
    r = manip("record-grasp", "peg", "--list")
    assert_bad_input(r, "model.toml", "model-object")
