"""The geometry behind object models: primitives, composites, symmetry, distance fields, poses."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from manipcli.errors import BadInput
from manipcli.objects.composite import build_solid, parse_composite
from manipcli.objects.decompose import convex_parts
from manipcli.objects.primitives import parse_primitive, part_mesh
from manipcli.objects.properties import (
    mass_properties,
    object_frame_offset,
    stable_poses,
    topple_probabilities,
)
from manipcli.objects.repair import repair_mesh
from manipcli.objects.sdf import (
    SignedDistanceField,
    SurfaceDistance,
    compute_parts_sdf,
    compute_sdf,
)
from manipcli.objects.symmetry import detect_symmetry, parse_symmetry

TOL = 0.003  # the default symmetry tolerance (m)


def _composite(body: str) -> str:
    return 'schema_version = 1\nunits = "m"\n' + body


def _in_object_frame(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    mesh = mesh.copy()
    props = mass_properties(mesh, 1000.0)
    mesh.apply_translation(object_frame_offset(mesh, props.center_of_mass))
    return mesh


def _symmetry(mesh: trimesh.Trimesh, seed: int = 0) -> str:
    mesh = _in_object_frame(mesh)
    label, _ = detect_symmetry(mesh, SurfaceDistance(mesh, 0.001), TOL, np.random.default_rng(seed))
    return label


# ---------------------------------------------------------------------------------------
# primitives


@pytest.mark.parametrize(
    "spec, volume",
    [
        ("box 0.1 0.05 0.2", 0.1 * 0.05 * 0.2),
        ("cylinder 0.03 0.1", np.pi * 0.03**2 * 0.1),
        ("sphere 0.05", 4 / 3 * np.pi * 0.05**3),
        ("capsule 0.02 0.1", np.pi * 0.02**2 * 0.1 + 4 / 3 * np.pi * 0.02**3),
        ("BOX 0.1, 0.05, 0.2", 0.1 * 0.05 * 0.2),
    ],
)
def test_primitives_have_their_analytic_volume(spec, volume):
    mesh = part_mesh(parse_primitive(spec))
    assert mesh.is_watertight
    assert mesh.volume == pytest.approx(volume, rel=0.01)  # polygons lose < 1 % to circles
    assert mesh.center_mass == pytest.approx([0, 0, 0], abs=1e-9)  # centred on the part frame


@pytest.mark.parametrize(
    "spec, words",
    [
        ("box 0.1 0.05", ("takes 3", "box X Y Z")),
        ("box 0.1 0.05 0.2 0.3", ("takes 3",)),
        ("box 0.1 nan 0.2", ("finite positive",)),
        ("sphere inf", ("finite positive",)),
        ("cylinder 0 0.1", ("finite positive",)),
        ("capsule -0.02 0.1", ("finite positive",)),
        ("box a b c", ("not a number",)),
        ("pyramid 0.1 0.1", ("unknown primitive shape", "pyramid")),
        ("sphre 0.1", ("did you mean 'sphere'",)),
        ("torus 0.1 0.01", ("unknown primitive shape",)),  # composites only
        ("", ("empty",)),
    ],
)
def test_bad_primitives_are_refused(spec, words):
    with pytest.raises(BadInput) as err:
        parse_primitive(spec)
    for w in words:
        assert w in str(err.value), str(err.value)


# ---------------------------------------------------------------------------------------
# composites

CUP = _composite(
    """
[[part]]
shape = "cylinder"
radius = 0.04
height = 0.1
xyz = [0.0, 0.0, 0.05]

[[part]]
shape = "cylinder"       # the cavity, open at the top
radius = 0.036
height = 0.1
xyz = [0.0, 0.0, 0.056]
operation = "difference"
"""
)


def test_cup_by_difference_is_watertight_and_hollow():
    solid = build_solid(parse_composite(CUP).parts)
    assert solid.is_watertight and solid.is_volume
    full = np.pi * 0.04**2 * 0.1
    cavity = np.pi * 0.036**2 * 0.094
    assert solid.volume < full
    assert solid.volume == pytest.approx(full - cavity, rel=0.02)
    assert not solid.contains([[0.0, 0.0, 0.05]])[0]  # inside the cavity: empty
    assert solid.contains([[0.038, 0.0, 0.05]])[0]  # the wall


def test_composite_in_millimetres_and_every_shape():
    doc = """schema_version = 1
units = "mm"
[[part]]
shape = "box"
size = [100, 60, 20]
[[part]]
shape = "torus"
major_radius = 30
minor_radius = 5
xyz = [0, 0, 20]
[[part]]
shape = "cone"
radius = 10
height = 40
xyz = [0, 0, 30]
[[part]]
shape = "capsule"
radius = 5
height = 20
xyz = [40, 0, 15]
rpy = [1.5707963267948966, 0, 0]
[[part]]
shape = "sphere"
radius = 8
xyz = [-40, 0, 10]
"""
    spec = parse_composite(doc)
    assert spec.units == "mm"
    solid = build_solid(spec.parts)
    assert solid.is_watertight
    lo, hi = solid.bounds
    # x: the box (±50 mm); y: the torus ring (±(30 + 5) mm); z: 0 to the cone's tip
    assert hi - lo == pytest.approx([0.1, 0.07, 0.06], abs=1e-5)
    # the cone's base is at -height/2: its tip is 20 mm above its centre
    assert hi[2] == pytest.approx(0.05, abs=1e-5)
    # the capsule rolled onto its side spans y = ±(10 + 5) mm
    capsule = part_mesh(spec.parts[3])
    assert capsule.bounds[:, 1] == pytest.approx([-0.015, 0.015], abs=1e-6)


@pytest.mark.parametrize(
    "body, words",
    [
        (
            '[[part]]\nshape = "box"\nsise = [0.1, 0.1, 0.1]\n',
            ("part 1", "unknown key 'sise'", "size"),
        ),
        (
            '[[part]]\nshape = "box"\nsize = [0.1, 0.1, 0.1]\n[[part]]\nshape = "pyramid"\n',
            ("part 2", "pyramid"),
        ),
        (
            '[[part]]\nshape = "cylinder"\nradius = -0.1\nheight = 0.1\n',
            ("part 1", "'radius'", "positive"),
        ),
        (
            '[[part]]\nshape = "cylinder"\nradius = nan\nheight = 0.1\n',
            ("part 1", "'radius'", "finite"),
        ),
        ('[[part]]\nshape = "cylinder"\nradius = inf\nheight = 0.1\n', ("'radius'", "finite")),
        ('[[part]]\nshape = "sphere"\nradius = "big"\n', ("'radius'", "number")),
        ('[[part]]\nshape = "sphere"\nradius = true\n', ("'radius'", "number")),
        ('[[part]]\nshape = "box"\n', ("part 1", "missing 'size'")),
        ('[[part]]\nshape = "box"\nsize = [0.1, 0.1]\n', ("'size'", "3 numbers")),
        ('[[part]]\nshape = "box"\nsize = [0.1, 0.0, 0.1]\n', ("'size'", "positive")),
        ("[[part]]\nradius = 0.1\n", ("part 1", "no 'shape'")),
        ('[[part]]\nshape = "sphere"\nradius = 0.1\nxyz = [0, 0]\n', ("'xyz'", "3 numbers")),
        ('[[part]]\nshape = "sphere"\nradius = 0.1\nrpy = [0, nan, 0]\n', ("'rpy'", "finite")),
        (
            '[[part]]\nshape = "sphere"\nradius = 0.1\noperation = "subtract"\n',
            ("'operation'", "difference"),
        ),
        (
            '[[part]]\nshape = "sphere"\nradius = 0.1\noperation = "difference"\n',
            ("part 1", "nothing to carve"),
        ),
        (
            '[[part]]\nshape = "torus"\nmajor_radius = 0.01\nminor_radius = 0.02\n',
            ("minor_radius",),
        ),
        (
            'colour = [1, 0, 0]\n[[part]]\nshape = "sphere"\nradius = 0.1\n',
            ("unknown key 'colour'", "color"),
        ),
        ('color = [1, 0]\n[[part]]\nshape = "sphere"\nradius = 0.1\n', ("color", "RGB")),
        (
            'color = [1, 0, 2]\n[[part]]\nshape = "sphere"\nradius = 0.1\n',
            ("color", "between 0 and 1"),
        ),
        ('mass = 0\n[[part]]\nshape = "sphere"\nradius = 0.1\n', ("mass", "positive")),
        ('symmetry = "C0"\n[[part]]\nshape = "sphere"\nradius = 0.1\n', ("symmetry",)),
        ("", ("no parts",)),
        ('[[part]]\nshape = "box"\nsize = [0.1, 0.1,\n', ("not valid TOML",)),
    ],
)
def test_bad_composites_name_the_part_and_key(body, words):
    with pytest.raises(BadInput) as err:
        parse_composite(_composite(body), where="cup.toml")
    msg = str(err.value)
    assert msg.startswith("cup.toml"), msg
    assert "\n" not in msg
    for w in words:
        assert w in msg, msg


@pytest.mark.parametrize(
    "doc, words",
    [
        ('units = "m"\n[[part]]\nshape = "sphere"\nradius = 0.1\n', ("no schema_version",)),
        ('schema_version = 2\n[[part]]\nshape = "sphere"\nradius = 0.1\n', ("schema_version 2",)),
        (
            'schema_version = 1\nunits = "cm"\n[[part]]\nshape = "sphere"\nradius = 0.1\n',
            ("units",),
        ),
    ],
)
def test_composite_header_is_checked(doc, words):
    with pytest.raises(BadInput) as err:
        parse_composite(doc, where="x.toml")
    for w in words:
        assert w in str(err.value)


def test_carving_everything_is_refused():
    doc = _composite(
        '[[part]]\nshape = "sphere"\nradius = 0.05\n'
        '[[part]]\nshape = "box"\nsize = [1, 1, 1]\noperation = "difference"\n'
    )
    with pytest.raises(BadInput, match="nothing is left"):
        build_solid(parse_composite(doc).parts, where="x.toml")


# ---------------------------------------------------------------------------------------
# symmetry


def test_symmetry_of_boxes_cylinders_and_prisms():
    assert _symmetry(trimesh.creation.box([0.1, 0.1, 0.2])) == "C4"
    assert _symmetry(trimesh.creation.box([0.1, 0.05, 0.2])) == "C2"
    assert _symmetry(trimesh.creation.cylinder(0.04, 0.1, sections=64)) == "Cinf"
    assert _symmetry(trimesh.creation.cylinder(0.05, 0.05, sections=6)) == "C6"
    assert _symmetry(trimesh.creation.cylinder(0.05, 0.05, sections=3)) == "C3"
    # slender prisms: turned by 2π/7 or 2π/8 a hexagon lands within the tolerance of its own
    # surface (it used to be called C7 or C8); Cn needs every multiple of 2π/n to hold
    assert _symmetry(trimesh.creation.cylinder(0.03, 0.14, sections=6)) == "C6"
    assert _symmetry(trimesh.creation.cylinder(0.035, 0.1, sections=6)) == "C6"
    assert _symmetry(trimesh.creation.cylinder(0.05, 0.05, sections=8)) == "C8"
    assert _symmetry(trimesh.creation.cylinder(0.03, 0.1, sections=5)) == "C5"
    # a box turned 30° about z is still C2: the axis is vertical, not the box's own
    box = trimesh.creation.box([0.1, 0.05, 0.2])
    box.apply_transform(trimesh.transformations.rotation_matrix(0.5, [0, 0, 1]))
    assert _symmetry(box) == "C2"
    # lying on its side, a cylinder is C2 about the vertical
    lying = trimesh.creation.cylinder(0.03, 0.15, sections=64)
    lying.apply_transform(trimesh.transformations.rotation_matrix(np.pi / 2, [0, 1, 0]))
    assert _symmetry(lying) == "C2"


MUG = (
    CUP
    + """
[[part]]
shape = "torus"          # the handle, a ring in the xz plane
major_radius = 0.028
minor_radius = 0.005
xyz = [0.04, 0.0, 0.055]
rpy = [1.5707963267948966, 0.0, 0.0]
"""
)
THIN_HANDLE = (
    CUP
    + """
[[part]]
shape = "torus"          # a thin handle: a few % of the surface
major_radius = 0.02
minor_radius = 0.002
xyz = [0.05, 0.0, 0.05]
rpy = [1.5707963267948966, 0.0, 0.0]
"""
)


def test_a_handle_breaks_the_symmetry():
    assert _symmetry(build_solid(parse_composite(CUP).parts)) == "Cinf"
    assert _symmetry(build_solid(parse_composite(MUG).parts)) == "C1"
    assert _symmetry(build_solid(parse_composite(THIN_HANDLE).parts)) == "C1"


def test_a_small_bump_within_tolerance_keeps_the_symmetry():
    body = trimesh.creation.box([0.1, 0.1, 0.1])
    bump = trimesh.creation.box([0.01, 0.01, 0.001])  # 1 mm high, below the 3 mm tolerance
    bump.apply_translation([0.02, 0.02, 0.0505])
    mesh = trimesh.boolean.union([body, bump], engine="manifold")
    assert _symmetry(mesh) == "C4"


@pytest.mark.parametrize(
    "text, expected",
    [
        ("C1", ("C1", 1)),
        ("c4", ("C4", 4)),
        ("C99", ("C99", 99)),
        ("Cinf", ("Cinf", 0)),
        ("C∞", ("Cinf", 0)),
    ],
)
def test_parse_symmetry(text, expected):
    assert parse_symmetry(text) == expected


@pytest.mark.parametrize("text", ["C0", "C100", "D2", "4", "Cinfinity", ""])
def test_parse_symmetry_refuses(text):
    with pytest.raises(BadInput):
        parse_symmetry(text)


# ---------------------------------------------------------------------------------------
# distances


def test_surface_distance_matches_brute_force():
    # concave and convex edges, curved and flat faces, some slivers from the booleans
    handle = (
        '[[part]]\nshape = "box"\nsize = [0.03, 0.01, 0.06]\n'
        "xyz = [0.05, 0.0, 0.05]\nrpy = [0.0, 0.3, 0.0]\n"
    )
    mesh = build_solid(parse_composite(CUP + handle).parts)
    rng = np.random.default_rng(1)
    lo, hi = mesh.bounds
    points = rng.uniform(lo - 0.03, hi + 0.03, (1000, 3))
    fast = SurfaceDistance(mesh, 0.00125)(points)
    tri = mesh.triangles
    brute = np.empty(len(points))
    for i in range(0, len(points), 25):  # every point against every triangle
        chunk = points[i : i + 25]
        pairs = np.repeat(chunk, len(tri), axis=0)
        closest = trimesh.triangles.closest_point(np.tile(tri, (len(chunk), 1, 1)), pairs)
        d = np.linalg.norm(closest - pairs, axis=1).reshape(len(chunk), len(tri))
        brute[i : i + 25] = d.min(axis=1)
    assert np.all(fast >= brute - 1e-9)  # never below the true distance
    near = brute < 0.01
    assert np.abs(fast - brute)[near].max() < 2e-4
    assert np.abs(fast - brute).max() < 1e-3


def test_sdf_of_a_sphere_is_accurate_near_the_surface():
    r, res = 0.05, 0.005
    mesh = trimesh.creation.icosphere(subdivisions=4, radius=r)
    field = compute_sdf(mesh, res, 0.03)
    assert field.values.dtype == np.float32
    points = field.grid_points().reshape(-1, 3)
    exact = np.linalg.norm(points, axis=1) - r
    error = np.abs(field.values.reshape(-1) - exact)
    near = np.abs(exact) < 2 * res
    assert error[near].max() < 0.05 * res  # the tessellation itself deviates ~0.1 mm
    assert error.max() < 0.1 * res
    assert field.values.min() == pytest.approx(-r, abs=1e-3)  # the centre is inside
    # the grid covers the sphere plus the padding
    assert np.all(field.bounds[0] <= -r - 0.03 + 1e-9) and np.all(
        field.bounds[1] >= r + 0.03 - 1e-9
    )


def _box_sdf(points: np.ndarray, half: np.ndarray) -> np.ndarray:
    q = np.abs(points) - half
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def test_sdf_of_a_box_is_exact_and_interpolates():
    half = np.array([0.05, 0.025, 0.1])
    field = compute_sdf(trimesh.creation.box(2 * half), 0.005, 0.03)
    points = field.grid_points().reshape(-1, 3)
    assert np.abs(field.values.reshape(-1) - _box_sdf(points, half)).max() < 1e-6
    # interpolation between grid points, away from edges where the field has kinks
    rng = np.random.default_rng(2)
    inside_faces = rng.uniform([-0.04, -0.1, -0.08], [0.04, 0.1, 0.08], (500, 3))
    inside_faces[:, 1] = rng.uniform(0.03, 0.05, 500)  # beside the +y face
    assert field(inside_faces) == pytest.approx(_box_sdf(inside_faces, half), abs=1e-6)
    # outside the grid: the boundary value plus the distance to the grid box
    far = np.array([[0.0, 0.5, 0.0]])
    assert field(far)[0] == pytest.approx(_box_sdf(far, half)[0], abs=1e-6)
    assert np.all(field(points[:50]) == pytest.approx(field.values.reshape(-1)[:50], abs=1e-7))


def test_the_field_of_convex_parts_is_their_union():
    # two boxes overlapping along x (an L-free "long box"), and a third apart: outside,
    # the distance to the nearest part; inside, minus the depth in the deepest part
    a = trimesh.creation.box((0.06, 0.04, 0.04))
    b = trimesh.creation.box((0.06, 0.04, 0.04))
    b.apply_translation((0.04, 0.0, 0.0))
    c = trimesh.creation.box((0.02, 0.02, 0.02))
    c.apply_translation((0.0, 0.07, 0.0))
    whole = trimesh.creation.box((0.10, 0.04, 0.04))
    whole.apply_translation((0.02, 0.0, 0.0))
    like = compute_sdf(trimesh.util.concatenate([whole, c]), 0.004, 0.02)
    field = compute_parts_sdf([a, b, c], like)
    assert field.values.shape == like.values.shape
    points = field.grid_points().reshape(-1, 3)
    truth = np.minimum(
        _box_sdf(points - (0.02, 0.0, 0.0), np.array([0.05, 0.02, 0.02])),
        _box_sdf(points - (0.0, 0.07, 0.0), np.array([0.01, 0.01, 0.01])),
    )
    values = field.values.reshape(-1)
    outside = truth > 0
    # (exact near the surface; far from it SurfaceDistance reads coarser samples)
    np.testing.assert_allclose(values[outside], truth[outside], rtol=0.02, atol=1e-4)
    # inside, never deeper than the union and of the right sign; exact where one part
    # alone holds the point deepest (near the outer faces)
    assert np.all(values[~outside] <= 1e-9)
    assert np.all(values[~outside] >= truth[~outside] - 1e-9)
    shallow = ~outside & (truth > -0.004)
    np.testing.assert_allclose(values[shallow], truth[shallow], atol=1e-4)


def test_sdf_round_trips_through_npz(tmp_path):
    field = compute_sdf(trimesh.creation.box([0.05, 0.05, 0.05]), 0.01, 0.01)
    field.save(tmp_path / "f.npz")
    back = SignedDistanceField.load(tmp_path / "f.npz")
    assert np.array_equal(back.values, field.values) and back.resolution == field.resolution
    assert np.array_equal(back.origin, field.origin)
    with np.load(tmp_path / "f.npz", allow_pickle=False) as data:
        assert sorted(data.files) == ["origin", "resolution", "values"]


# ---------------------------------------------------------------------------------------
# stable poses


def test_a_box_rests_on_its_three_pairs_of_faces():
    box = _in_object_frame(trimesh.creation.box([0.1, 0.05, 0.2]))
    com = mass_properties(box, 500.0).center_of_mass
    poses = stable_poses(box, com, symmetry_order=1)
    assert len(poses) == 6
    probs = np.array([p for _, p in poses])
    assert probs.sum() == pytest.approx(1.0)
    assert np.all(np.diff(probs) <= 1e-12)  # most probable first
    heights = []
    for T, _ in poses:
        placed = trimesh.transform_points(box.vertices, T)
        assert placed[:, 2].min() == pytest.approx(0.0, abs=1e-9)  # on the table
        assert (T[:3, :3] @ com + T[:3, 3])[:2] == pytest.approx([0, 0], abs=1e-9)
        heights.append((T[:3, :3] @ com + T[:3, 3])[2])
    # pairs of opposite faces, equally likely; the largest face (0.1 x 0.2) most often
    assert probs[0] == pytest.approx(probs[1]) and probs[2] == pytest.approx(probs[3])
    assert probs[4] == pytest.approx(probs[5])
    assert heights == pytest.approx([0.025, 0.025, 0.05, 0.05, 0.1, 0.1], abs=1e-9)
    # with the box's own C2 symmetry the side pairs become one pose each
    merged = stable_poses(box, com, symmetry_order=2)
    assert [round(p, 6) for _, p in merged] == [
        round(2 * probs[0], 6),
        round(2 * probs[2], 6),
        round(probs[4], 6),
        round(probs[5], 6),
    ]


def test_toppling_agrees_with_trimesh():
    pytest.importorskip("networkx")  # trimesh's reference implementation needs it
    solid = _in_object_frame(build_solid(parse_composite(MUG).parts))
    com = mass_properties(solid, 500.0).center_of_mass
    _, reference = trimesh.poses.compute_stable_poses(
        solid, center_mass=com, sigma=0.0, n_samples=1
    )
    ours = [p for _, p in stable_poses(solid, com, symmetry_order=1, max_poses=100)]
    assert len(ours) == len(reference) > 3
    assert ours == pytest.approx(reference / reference.sum(), rel=1e-6)
    assert topple_probabilities(solid.convex_hull, com).sum() == pytest.approx(1.0)


# ---------------------------------------------------------------------------------------
# repair and convex parts


def test_repair_merges_stl_soup_and_fills_a_missing_triangle():
    closed = trimesh.creation.icosphere(subdivisions=2, radius=0.05)
    soup = trimesh.Trimesh(
        closed.triangles.reshape(-1, 3),
        np.arange(3 * len(closed.faces)).reshape(-1, 3),
        process=False,
    )
    soup = trimesh.Trimesh(soup.vertices, soup.faces[1:], process=False)
    repaired, notes = repair_mesh(soup)
    # the shared corners merged again; the hole is closed by a fan around one new vertex
    assert repaired.is_watertight and len(repaired.vertices) == len(closed.vertices) + 1
    assert notes == ["filled 1 small hole(s)"]


def test_convex_solid_is_its_own_hull_and_an_l_shape_is_decomposed():
    box = trimesh.creation.box([0.1, 0.1, 0.1])
    parts, notes = convex_parts(box, 16)
    assert len(parts) == 1 and parts[0].volume == pytest.approx(box.volume) and notes == []
    a = trimesh.creation.box([0.2, 0.05, 0.05])
    b = trimesh.creation.box([0.05, 0.05, 0.2])
    b.apply_translation([0.075, 0.0, 0.075])
    ell = trimesh.boolean.union([a, b], engine="manifold")
    parts, notes = convex_parts(ell, 8)
    assert 2 <= len(parts) <= 8 and notes == []
    union = trimesh.boolean.union(parts, engine="manifold")
    # the hulls cover the solid and do not fill the L's corner
    assert union.volume >= 0.97 * ell.volume
    assert union.volume <= 1.15 * ell.volume
    assert all(p.is_convex for p in parts)
    exact, _ = convex_parts(ell, 8, exact_parts=[a, b])
    assert [p.volume for p in exact] == pytest.approx([a.volume, b.volume])
