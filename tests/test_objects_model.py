"""build_model and load_model: meshes made on the fly, bad input, atomic writes, corrupt models."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path

import numpy as np
import pytest
import tomli_w
import trimesh

from manipcli.config import ModelObjectConfig
from manipcli.errors import BadInput
from manipcli.objects import build as build_mod
from manipcli.objects.build import build_model, model_input_hash, recompute_input_hash
from manipcli.objects.model import load_model

# A coarse field keeps these tests fast; the field's accuracy is tested in test_objects_geometry.
FAST = ModelObjectConfig(sdf_resolution=0.01, sdf_padding=0.02)


def _build(tmp_path: Path, name: str = "thing", **kwargs):
    return build_model(
        name, out_root=tmp_path / "objects", config=kwargs.pop("config", FAST), **kwargs
    )


def _nothing_written(tmp_path: Path, name: str = "thing") -> None:
    root = tmp_path / "objects"
    assert not (root / name).exists()
    if root.exists():
        assert not [p.name for p in root.iterdir() if p.name.startswith(".tmp-")]


def _sphere(radius=0.04, subdivisions=2) -> trimesh.Trimesh:
    return trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)


# ---------------------------------------------------------------------------------------
# meshes


def test_metre_mesh_gives_a_complete_model_in_the_object_frame(tmp_path):
    mesh = _sphere()
    mesh.apply_translation([0.3, -0.2, 0.5])  # anywhere: the object frame is normalised
    mesh.export(tmp_path / "ball.obj")
    model, warnings = _build(tmp_path, "ball", mesh_file=tmp_path / "ball.obj")
    root = tmp_path / "objects" / "ball"
    assert model.root == root and model.name == "ball"
    for f in ("model.toml", "model.urdf", "collision.obj", "convex.obj", "sdf.npz", "source.obj"):
        assert (root / f).stat().st_size > 0, f
    assert (root / "source.obj").read_bytes() == (tmp_path / "ball.obj").read_bytes()
    assert warnings == []
    # object frame: lowest point on z = 0, centre of mass above the origin
    assert model.bounds[0, 2] == pytest.approx(0.0, abs=1e-9)
    assert model.center_of_mass[:2] == pytest.approx([0, 0], abs=1e-9)
    assert model.center_of_mass[2] == pytest.approx(0.04, abs=1e-3)
    assert model.extents == pytest.approx([0.08] * 3, abs=2e-3)
    # uniform density: mass = density * volume; a solid sphere's inertia is 2/5 m r²
    assert model.mass == pytest.approx(FAST.density * mesh.volume, rel=1e-6)
    assert np.diag(model.inertia) == pytest.approx([0.4 * model.mass * 0.04**2] * 3, rel=0.03)
    assert model.symmetry == "Cinf" and model.symmetry_order == 0
    assert model.symmetry_source == "detected"
    assert model.mesh().is_watertight
    assert sum(p.probability for p in model.stable_poses) == pytest.approx(1.0)
    assert model.source["kind"] == "mesh" and model.source["spec"] == "ball.obj"
    assert model.planar_symmetry_period() == 0.0
    assert model.units == "m" and model.schema_version == 1


def test_millimetre_mesh_is_refused_without_scale_and_converted_with_it(tmp_path):
    trimesh.creation.box([100.0, 50.0, 200.0]).export(tmp_path / "brick.stl")
    with pytest.raises(BadInput) as err:
        _build(tmp_path, "brick", mesh_file=tmp_path / "brick.stl")
    assert "millimetres" in str(err.value) and "--scale 0.001" in str(err.value)
    assert "200 m across" in str(err.value)
    _nothing_written(tmp_path, "brick")
    model, warnings = _build(tmp_path, "brick", mesh_file=tmp_path / "brick.stl", scale=0.001)
    assert model.extents == pytest.approx([0.1, 0.05, 0.2], abs=1e-6)
    assert any("0.001" in w and "millimetres" in w for w in warnings), warnings
    assert model.symmetry == "C2"
    # --scale 1 keeps the size; a 200 m object then needs too fine a distance field
    with pytest.raises(BadInput, match="voxels"):
        _build(tmp_path, "huge", mesh_file=tmp_path / "brick.stl", scale=1.0)
    _nothing_written(tmp_path, "huge")


def test_metre_mesh_is_not_scaled(tmp_path):
    trimesh.creation.box([0.1, 0.05, 0.2]).export(tmp_path / "brick.stl")
    model, warnings = _build(tmp_path, "brick", mesh_file=tmp_path / "brick.stl")
    assert model.extents == pytest.approx([0.1, 0.05, 0.2], abs=1e-6)
    assert not any("scale" in w for w in warnings)


def test_slightly_open_mesh_is_repaired(tmp_path):
    closed = _sphere(subdivisions=2)
    open_mesh = trimesh.Trimesh(closed.vertices, np.delete(closed.faces, [0, 7], axis=0))
    assert not open_mesh.is_watertight
    open_mesh.export(tmp_path / "ball.stl")
    model, warnings = _build(tmp_path, "ball", mesh_file=tmp_path / "ball.stl")
    repaired = model.mesh()
    assert repaired.is_watertight and repaired.volume > 0
    assert repaired.volume == pytest.approx(closed.volume, rel=0.01)
    assert any("filled" in w for w in warnings), warnings


def test_scattered_missing_triangles_and_flipped_faces_are_repaired(tmp_path):
    closed = _sphere(subdivisions=2)
    faces = np.delete(closed.faces, [3, 60, 150, 300], axis=0)
    faces[[10, 20, 30]] = faces[[10, 20, 30]][:, ::-1]  # inconsistent winding
    trimesh.Trimesh(closed.vertices, faces[:, ::-1], process=False).export(tmp_path / "ball.ply")
    model, _ = _build(tmp_path, "ball", mesh_file=tmp_path / "ball.ply")
    assert model.mesh().is_watertight
    assert model.volume == pytest.approx(closed.volume, rel=0.01)  # positive: outward normals


def test_wide_open_mesh_is_refused_with_the_reason(tmp_path):
    closed = _sphere(subdivisions=2)
    bowl = trimesh.Trimesh(closed.vertices, closed.faces[closed.triangles_center[:, 2] < 0.01])
    bowl.export(tmp_path / "bowl.obj")
    with pytest.raises(BadInput) as err:
        _build(tmp_path, "bowl", mesh_file=tmp_path / "bowl.obj")
    msg = str(err.value)
    assert "not watertight" in msg and "too large to fill" in msg and "open edges" in msg
    assert "\n" not in msg
    _nothing_written(tmp_path, "bowl")


def test_edge_shared_by_four_faces_is_refused(tmp_path):
    a = trimesh.creation.box([0.05, 0.05, 0.05])
    b = trimesh.creation.box([0.05, 0.05, 0.05])
    b.apply_translation([0.05, 0.05, 0.0])  # touches a along one edge only
    trimesh.util.concatenate([a, b]).export(tmp_path / "bowtie.stl")
    with pytest.raises(BadInput, match="more than two"):
        _build(tmp_path, "bowtie", mesh_file=tmp_path / "bowtie.stl")


def test_overlapping_bodies_are_merged_into_one_solid(tmp_path):
    a = trimesh.creation.box([0.1, 0.1, 0.1])
    b = trimesh.creation.box([0.1, 0.1, 0.1])
    b.apply_translation([0.05, 0.0, 0.0])
    trimesh.util.concatenate([a, b]).export(tmp_path / "pair.stl")
    model, warnings = _build(tmp_path, "pair", mesh_file=tmp_path / "pair.stl")
    # counted once: 0.15 x 0.1 x 0.1, not 2 x 0.001 m³
    assert model.volume == pytest.approx(0.0015, rel=1e-4)
    assert model.extents == pytest.approx([0.15, 0.1, 0.1], abs=1e-6)
    assert any("merged" in w for w in warnings)


def test_glb_scene_concatenates_with_transforms_and_turns_y_up_into_z_up(tmp_path):
    scene = trimesh.Scene()
    # glTF is y-up: a box tall along y stands up in manip's z-up frame
    scene.add_geometry(
        trimesh.creation.box([0.1, 0.2, 0.05]),
        transform=trimesh.transformations.translation_matrix([1, 2, 3]),
    )
    scene.add_geometry(
        trimesh.creation.box([0.02, 0.02, 0.02]),
        transform=trimesh.transformations.translation_matrix([1.0, 2.11, 3.0]),
    )
    scene.export(tmp_path / "tower.glb")
    model, warnings = _build(tmp_path, "tower", mesh_file=tmp_path / "tower.glb")
    assert model.extents == pytest.approx([0.1, 0.05, 0.22], abs=1e-5)
    assert model.volume == pytest.approx(0.1 * 0.2 * 0.05 + 0.02**3, rel=1e-5)
    assert any("+Y" in w for w in warnings)


GARBAGE = bytes(np.random.default_rng(3).integers(0, 256, 4000, dtype=np.uint8))


@pytest.mark.parametrize(
    "filename, content, words",
    [
        ("empty.obj", b"", ("empty",)),
        ("blank.stl", b"   \n", ("empty",)),
        ("noise.stl", GARBAGE, ("noise.stl",)),
        ("noise.obj", GARBAGE, ("noise.obj",)),
        ("noise.ply", GARBAGE, ("noise.ply", "PLY")),
        ("noise.glb", GARBAGE, ("noise.glb", "GLB")),
        ("words.obj", b"this is not\na mesh\n", ("no triangles",)),
        ("points.obj", b"v 0 0 0\nv 1 0 0\nv 0 1 0\n", ("no triangles",)),
        (
            "nan.obj",
            b"v 0 0 0\nv 1 0 0\nv nan 1 0\nv 0 0 1\nf 1 2 3\nf 1 4 2\nf 1 3 4\nf 2 4 3\n",
            ("NaN",),
        ),
        (
            "flat.obj",
            b"v 0 0 0\nv 0.1 0 0\nv 0 0.1 0\nv 0.1 0.1 0\nf 1 2 3\nf 2 4 3\nf 3 2 1\nf 3 4 2\n",
            ("no volume",),
        ),
        ("model.fbx", b"whatever", ("unsupported", ".fbx")),
    ],
)
def test_bad_mesh_files_fail_with_one_line_and_write_nothing(tmp_path, filename, content, words):
    (tmp_path / filename).write_bytes(content)
    with pytest.raises(BadInput) as err:
        _build(tmp_path, mesh_file=tmp_path / filename)
    msg = str(err.value)
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg
    _nothing_written(tmp_path)
    assert not (tmp_path / "objects").exists()  # not even the parent folder


def test_missing_mesh_file(tmp_path):
    with pytest.raises(BadInput, match="does not exist"):
        _build(tmp_path, mesh_file=tmp_path / "nope.stl")


# ---------------------------------------------------------------------------------------
# options


def test_mass_option_scales_density_and_inertia(tmp_path):
    a, _ = _build(tmp_path, "a", primitive="box 0.1 0.05 0.2")
    b, _ = _build(tmp_path, "b", primitive="box 0.1 0.05 0.2", mass=2.0)
    assert b.mass == pytest.approx(2.0)
    assert b.inertia == pytest.approx(a.inertia * (2.0 / a.mass), rel=1e-9)
    assert b.center_of_mass == pytest.approx(a.center_of_mass)
    # a box about its centre: m (y² + z²) / 12 ...
    assert np.diag(b.inertia) == pytest.approx(
        [2.0 * (0.05**2 + 0.2**2) / 12, 2.0 * (0.1**2 + 0.2**2) / 12, 2.0 * (0.1**2 + 0.05**2) / 12]
    )


def test_symmetry_override_colour_and_their_validation(tmp_path):
    model, _ = _build(tmp_path, primitive="cylinder 0.03 0.1", symmetry="c3", color=(1.0, 0.0, 0.0))
    assert (model.symmetry, model.symmetry_order, model.symmetry_source) == ("C3", 3, "override")
    assert model.planar_symmetry_period() == pytest.approx(2 * np.pi / 3)
    assert model.color == (1.0, 0.0, 0.0, 1.0)
    assert 'rgba="1 0 0 1"' in model.urdf_path.read_text()
    for bad in ("C0", "C100", "D2", "inf", ""):
        with pytest.raises(BadInput, match="symmetry"):
            _build(tmp_path, "other", primitive="sphere 0.05", symmetry=bad)
    for bad in ((1.2, 0, 0), (0.5, 0.5), (float("nan"), 0, 0)):
        with pytest.raises(BadInput, match="color"):
            _build(tmp_path, "other", primitive="sphere 0.05", color=bad)
    for kwargs in ({"mass": -1.0}, {"mass": float("nan")}, {"scale": 0.0}, {"scale": float("inf")}):
        with pytest.raises(BadInput):
            _build(tmp_path, "other", primitive="sphere 0.05", **kwargs)
    _nothing_written(tmp_path, "other")


@pytest.mark.parametrize("name", ["Drill", "../evil", "", "a b", "x" * 41, ".hidden", "_x"])
def test_bad_names_are_refused(tmp_path, name):
    with pytest.raises(BadInput, match="name"):
        _build(tmp_path, name, primitive="sphere 0.05")


def test_exactly_one_source(tmp_path):
    with pytest.raises(BadInput, match="no object source"):
        _build(tmp_path)
    with pytest.raises(BadInput, match="more than one"):
        _build(tmp_path, primitive="sphere 0.05", mesh_file=tmp_path / "x.obj")


def test_composite_file_values_apply_and_options_win(tmp_path):
    (tmp_path / "c.toml").write_text(
        'schema_version = 1\nunits = "mm"\ncolor = [0.1, 0.2, 0.3]\nmass = 0.3\nsymmetry = "C2"\n'
        'description = "a puck"\n[[part]]\nshape = "cylinder"\nradius = 30\nheight = 20\n'
    )
    model, _ = _build(tmp_path, "puck", composite_file=tmp_path / "c.toml")
    assert model.extents == pytest.approx([0.06, 0.06, 0.02], abs=1e-6)
    assert model.mass == pytest.approx(0.3)
    assert model.color == (0.1, 0.2, 0.3, 1.0)
    assert (model.symmetry, model.symmetry_source) == ("C2", "override")
    assert model.description == "a puck"
    assert (model.root / "source.toml").read_bytes() == (tmp_path / "c.toml").read_bytes()
    model, _ = _build(
        tmp_path, "puck", composite_file=tmp_path / "c.toml", mass=1.0, symmetry="Cinf"
    )
    assert model.mass == pytest.approx(1.0) and model.symmetry == "Cinf"


def test_primitive_source_toml_rebuilds_the_same_object(tmp_path):
    a, _ = _build(tmp_path, "a", primitive="capsule 0.02 0.1")
    b, _ = _build(tmp_path, "b", composite_file=a.root / "source.toml")
    assert b.volume == pytest.approx(a.volume, rel=1e-9)
    assert b.extents == pytest.approx(a.extents)
    assert a.extents == pytest.approx([0.04, 0.04, 0.14], abs=1e-6)


# ---------------------------------------------------------------------------------------
# hashes and reproducibility


def test_input_hash_tracks_source_options_and_config(tmp_path):
    trimesh.creation.box([0.1, 0.05, 0.2]).export(tmp_path / "brick.stl")
    model, _ = _build(tmp_path, "brick", mesh_file=tmp_path / "brick.stl", mass=0.7)
    same = model_input_hash(mesh_file=tmp_path / "brick.stl", config=FAST, mass=0.7)
    assert model.input_hash == same
    assert recompute_input_hash(model, FAST) == model.input_hash
    different = {
        model_input_hash(mesh_file=tmp_path / "brick.stl", config=FAST),
        model_input_hash(mesh_file=tmp_path / "brick.stl", config=FAST, mass=0.7, scale=2.0),
        model_input_hash(mesh_file=tmp_path / "brick.stl", config=FAST, mass=0.7, color=(1, 0, 0)),
        model_input_hash(mesh_file=tmp_path / "brick.stl", config=FAST, mass=0.7, symmetry="C2"),
        model_input_hash(mesh_file=tmp_path / "brick.stl", config=ModelObjectConfig(), mass=0.7),
    }
    assert same not in different and len(different) == 5
    assert recompute_input_hash(model, ModelObjectConfig()) != model.input_hash  # config changed
    # the same primitive spelt differently is the same input
    assert model_input_hash(primitive="box 0.1 0.05 0.2", config=FAST) == model_input_hash(
        primitive="box  0.10, 0.050, 0.2", config=FAST
    )


def test_building_twice_gives_identical_files(tmp_path):
    a, _ = _build(tmp_path, "a", primitive="box 0.1 0.06 0.03")
    b, _ = _build(tmp_path, "b", primitive="box 0.1 0.06 0.03")
    for f in ("collision.obj", "convex.obj", "sdf.npz", "source.toml"):
        assert (a.root / f).read_bytes() == (b.root / f).read_bytes(), f
    ta = tomllib.loads((a.root / "model.toml").read_text())
    tb = tomllib.loads((b.root / "model.toml").read_text())
    ta.pop("name"), tb.pop("name")
    assert ta == tb


# ---------------------------------------------------------------------------------------
# atomic writes


def test_an_error_mid_way_leaves_no_folder_and_keeps_the_old_model(tmp_path, monkeypatch):
    def broken(*args, **kwargs):
        raise RuntimeError("disk full")

    monkeypatch.setattr(build_mod, "write_urdf", broken)
    with pytest.raises(RuntimeError):
        _build(tmp_path, primitive="sphere 0.05")
    _nothing_written(tmp_path)
    monkeypatch.undo()

    old, _ = _build(tmp_path, primitive="sphere 0.05")
    before = {p.name: p.read_bytes() for p in old.root.iterdir()}
    monkeypatch.setattr(build_mod, "write_urdf", broken)
    with pytest.raises(RuntimeError):
        _build(tmp_path, primitive="box 0.1 0.1 0.1")
    assert {p.name: p.read_bytes() for p in old.root.iterdir()} == before
    assert not [p for p in (tmp_path / "objects").iterdir() if p.name.startswith(".tmp-")]


def test_rebuilding_replaces_the_model_and_cleans_up(tmp_path):
    _build(tmp_path, primitive="sphere 0.05")
    model, _ = _build(tmp_path, primitive="box 0.1 0.1 0.1")
    assert model.extents == pytest.approx([0.1, 0.1, 0.1])
    assert load_model(model.root).source["spec"] == "box 0.1 0.1 0.1"
    assert sorted(p.name for p in (tmp_path / "objects").iterdir()) == ["thing"]


def test_a_folder_that_is_not_a_model_is_not_replaced(tmp_path):
    own = tmp_path / "objects" / "thing"
    own.mkdir(parents=True)
    (own / "thesis.tex").write_text("precious")
    with pytest.raises(BadInput, match="not an object model"):
        _build(tmp_path, primitive="sphere 0.05")
    assert (own / "thesis.tex").read_text() == "precious"


# ---------------------------------------------------------------------------------------
# load_model on damaged folders


@pytest.fixture(scope="module")
def good_model(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("good")
    model, _ = build_model("box", primitive="box 0.1 0.05 0.2", out_root=tmp, config=FAST)
    return model.root


def _copy(src: Path, dst: Path) -> Path:
    dst.mkdir(parents=True)
    for p in src.iterdir():
        (dst / p.name).write_bytes(p.read_bytes())
    return dst


def _edit_toml(root: Path, change) -> None:
    doc = tomllib.loads((root / "model.toml").read_text())
    change(doc)
    (root / "model.toml").write_text(tomli_w.dumps(doc))


def _truncate(path: Path) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])


CORRUPTIONS = {
    "toml syntax": lambda r: (r / "model.toml").write_text("schema_version = 1\nmass = [1,\n"),
    "binary junk": lambda r: (r / "model.toml").write_bytes(GARBAGE),
    "missing mass": lambda r: _edit_toml(r, lambda d: d.pop("mass")),
    "negative mass": lambda r: _edit_toml(r, lambda d: d.update(mass=-1.0)),
    "inertia shape": lambda r: _edit_toml(r, lambda d: d.update(inertia=[1.0, 2.0])),
    "com length": lambda r: _edit_toml(r, lambda d: d.update(center_of_mass=[0.0, 0.0])),
    "old schema": lambda r: _edit_toml(r, lambda d: d.update(schema_version=0)),
    "bad symmetry": lambda r: _edit_toml(r, lambda d: d.update(symmetry="D4")),
    "pose not rigid": lambda r: _edit_toml(
        r, lambda d: d["stable_poses"][0].update(transform=np.full((4, 4), 2.0).tolist())
    ),
    "file outside": lambda r: _edit_toml(r, lambda d: d["files"].update(sdf="../../etc/passwd")),
    "other name": lambda r: _edit_toml(r, lambda d: d.update(name="crate")),
    "truncated sdf": lambda r: _truncate(r / "sdf.npz"),
    "missing convex parts": lambda r: os.remove(r / "convex.obj"),
    "missing model.toml": lambda r: os.remove(r / "model.toml"),
}


@pytest.mark.parametrize("damage", sorted(CORRUPTIONS))
def test_load_model_names_the_file_and_the_fix(tmp_path, good_model, damage):
    root = _copy(good_model, tmp_path / "objects" / "box")
    load_model(root)  # intact copy loads
    CORRUPTIONS[damage](root)
    with pytest.raises(BadInput) as err:
        load_model(root)
    msg = str(err.value)
    assert "\n" not in msg
    assert str(root) in msg
    assert "re-run `manip model-object box" in msg
    # the folder holds its source, so the fix is a command that works as written
    assert f"--composite {root / 'source.toml'}" in msg


def test_newer_schema_asks_for_a_newer_manip(tmp_path, good_model):
    root = _copy(good_model, tmp_path / "objects" / "box")
    _edit_toml(root, lambda d: d.update(schema_version=7))
    with pytest.raises(BadInput, match="newer"):
        load_model(root)


def test_truncated_collision_mesh_is_reported_when_used(tmp_path, good_model):
    root = _copy(good_model, tmp_path / "objects" / "box")
    (root / "collision.obj").write_text("v 0 0 0\nf 1 2 3\n")
    model = load_model(root)
    with pytest.raises(BadInput, match="collision.obj"):
        model.mesh()
