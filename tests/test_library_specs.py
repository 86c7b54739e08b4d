"""The built-in object library's composite sources (objects/*/source.toml) are complete and sane.

These check the specifications themselves: the names the spine issue requires, the format's
required keys, positive finite dimensions, realistic masses, colours that colour-based
recognition can tell apart, and (through the composite builder) that each source becomes one
watertight solid whose size is that of the real object it stands for.
"""

from __future__ import annotations

import colorsys
import itertools
import math
import tomllib
from pathlib import Path

import numpy as np
import pytest

OBJECTS = Path(__file__).resolve().parents[1] / "objects"

TACTILE = ["box", "can", "cup", "teacup", "drill", "pitcher", "cooler", "bottle", "bowl", "mug"]
CONVEYOR = ["candlestick", "tallbottle", "shoe", "spritzer", "smallbasket", "bigbasket"]
POST_GRASP = ["marker"]
EXPECTED = TACTILE + CONVEYOR + POST_GRASP

# Dimensions each shape needs (the composite format, docs in api-composite / model-object).
SHAPE_KEYS = {
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "sphere": ("radius",),
    "capsule": ("radius", "height"),
    "torus": ("major_radius", "minor_radius"),
    "cone": ("radius", "height"),
}

# Real-world size of each object, (x, y, z) extents in metres as stated in objects/README.md
# (the conveyor paper states 15-45 cm tall, 8-25 cm broad for its objects).
REAL_EXTENTS = {
    "box": (0.135, 0.07, 0.075),
    "can": (0.067, 0.067, 0.10),
    "cup": (0.085, 0.085, 0.10),
    "teacup": (0.169, 0.13, 0.095),
    "drill": (0.22, 0.08, 0.23),
    "pitcher": (0.254, 0.12, 0.25),
    "cooler": (0.29, 0.20, 0.287),
    "bottle": (0.065, 0.065, 0.225),
    "bowl": (0.169, 0.169, 0.065),
    "mug": (0.137, 0.082, 0.096),
    "candlestick": (0.11, 0.11, 0.25),
    "tallbottle": (0.08, 0.08, 0.36),
    "shoe": (0.25, 0.09, 0.15),
    "spritzer": (0.135, 0.09, 0.28),
    "smallbasket": (0.20, 0.14, 0.16),
    "bigbasket": (0.24, 0.15, 0.30),
    "marker": (0.12, 0.021, 0.021),
}


def _load(name: str) -> dict:
    with open(OBJECTS / name / "source.toml", "rb") as f:
        return tomllib.load(f)


def _is_positive(x: object) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and x > 0


def _is_vec3(v: object) -> bool:
    return (
        isinstance(v, list)
        and len(v) == 3
        and all(isinstance(x, (int, float)) and math.isfinite(x) for x in v)
    )


def test_library_holds_exactly_the_required_objects():
    found = sorted(p.parent.name for p in OBJECTS.glob("*/source.toml"))
    assert found == sorted(EXPECTED)
    assert len(set(EXPECTED)) == 17


def test_readme_lists_every_object():
    readme = (OBJECTS / "README.md").read_text(encoding="utf-8")
    for name in EXPECTED:
        assert f"| `{name}` |" in readme, name


@pytest.mark.parametrize("name", EXPECTED)
def test_source_has_required_keys_and_sane_values(name: str):
    spec = _load(name)
    assert spec["schema_version"] == 1
    assert spec["units"] == "m"
    assert isinstance(spec["description"], str) and len(spec["description"]) > 20
    # A realistic mass: from a 15 g highlighter to a 1.3 kg drill.
    assert _is_positive(spec["mass"]) and 0.005 <= spec["mass"] <= 5.0
    color = spec["color"]
    assert len(color) in (3, 4) and all(0.0 <= c <= 1.0 for c in color)
    if "symmetry" in spec:
        sym = spec["symmetry"]
        assert sym == "Cinf" or (sym.startswith("C") and sym[1:].isdigit() and int(sym[1:]) >= 1)
    parts = spec["part"]
    assert isinstance(parts, list) and parts
    # Parts apply in order from an empty solid: carving first would carve nothing.
    assert parts[0].get("operation", "union") == "union"
    for i, part in enumerate(parts):
        where = f"{name} part {i}"
        assert part["shape"] in SHAPE_KEYS, where
        assert part.get("operation", "union") in ("union", "difference"), where
        for key in SHAPE_KEYS[part["shape"]]:
            value = part[key]
            values = value if isinstance(value, list) else [value]
            assert all(_is_positive(v) for v in values), f"{where}: {key} = {value}"
        if part["shape"] == "box":
            assert len(part["size"]) == 3, where
        if part["shape"] == "torus":
            assert part["minor_radius"] < part["major_radius"], where
        for key in ("xyz", "rpy"):
            if key in part:
                assert _is_vec3(part[key]), f"{where}: {key}"
        allowed = {"shape", "operation", "xyz", "rpy", *SHAPE_KEYS[part["shape"]]}
        assert set(part) <= allowed, f"{where}: unknown keys {set(part) - allowed}"


def test_conveyor_colours_are_distinct_in_hue():
    # The conveyor system recognises objects by HSV colour statistics: each of its objects needs
    # a saturated colour (hue is meaningless for greys) and a hue well apart from the others.
    hues = {}
    for name in CONVEYOR:
        h, s, v = colorsys.rgb_to_hsv(*_load(name)["color"][:3])
        assert s >= 0.5 and v >= 0.4, f"{name}: colour too grey or dark for hue recognition"
        hues[name] = 360.0 * h
    for a, b in itertools.combinations(CONVEYOR, 2):
        gap = abs(hues[a] - hues[b])
        gap = min(gap, 360.0 - gap)
        assert gap >= 40.0, f"{a} and {b} hues only {gap:.0f} degrees apart"


def test_all_colours_differ():
    colors = {name: np.array(_load(name)["color"][:3], dtype=float) for name in EXPECTED}
    for a, b in itertools.combinations(EXPECTED, 2):
        assert np.linalg.norm(colors[a] - colors[b]) >= 0.15, f"{a} and {b} look alike"


# --- geometry, through the composite builder ------------------------------------------------

# Points that must be empty (cavities, handle openings, finger gaps the papers' grasps use) or
# solid (handles, triggers) in each object frame, from the geometry described in the README.
EMPTY = {
    "cup": [(0.0, 0.0, 0.05)],
    "teacup": [(0.0, 0.0, 0.05), (0.0736, 0.0, 0.052)],  # inside the cup; the handle's hole
    "mug": [(0.0, 0.0, 0.05), (0.061, 0.0, 0.05)],
    "bowl": [(0.0, 0.0, 0.04)],
    "pitcher": [(0.02, 0.0, 0.12), (-0.095, 0.0, 0.135)],  # inside; between body and grip
    "cooler": [(0.0, 0.0, 0.245)],  # under the carry handle
    "candlestick": [(0.0, 0.0, 0.24)],  # candle socket
    "shoe": [(-0.075, 0.0, 0.10), (0.03, 0.0, 0.0375)],  # collar opening; foot cavity
    "spritzer": [(0.03, 0.0, 0.20)],  # the gap under the sprayer head, behind the trigger
    # inside; where the handle ring's lower half was carved away
    "smallbasket": [(0.0, 0.0, 0.05), (0.0, 0.0, 0.0275)],
    "bigbasket": [(0.0, 0.0, 0.10), (0.0, 0.0, 0.0685)],
}
SOLID = {
    "teacup": [(0.0986, 0.0, 0.052)],  # the thin handle's far side
    "mug": [(0.089, 0.0, 0.05)],
    "pitcher": [(-0.127, 0.0, 0.135)],  # handle grip
    "cooler": [(0.0, 0.0, 0.276)],  # carry handle
    # trigger, grip, chuck
    "drill": [(-0.019, 0.0, 0.1375), (-0.045, 0.0, 0.12), (0.075, 0.0, 0.195)],
    "spritzer": [(0.05, 0.0, 0.22)],  # trigger
    "smallbasket": [(0.0, 0.0, 0.1525)],  # top of the handle arch
    "bigbasket": [(0.0, 0.0, 0.2915)],
}


@pytest.fixture(scope="module")
def solids() -> dict:
    from manipcli.objects.composite import build_solid, read_composite

    built = {}
    for name in EXPECTED:
        spec, _ = read_composite(OBJECTS / name / "source.toml")
        built[name] = build_solid(spec.parts, where=name)
    return built


@pytest.mark.parametrize("name", EXPECTED)
def test_source_builds_one_watertight_solid_of_real_size(name: str, solids: dict):
    mesh = solids[name]
    assert mesh.is_watertight and mesh.is_volume
    # one connected solid: handles touch their bodies, no sealed inner void (a second shell)
    assert len(mesh.split(only_watertight=False)) == 1
    lo, hi = mesh.bounds
    assert abs(lo[2]) < 1e-3, "the object must rest on z = 0"
    assert np.all(np.abs((lo[:2] + hi[:2]) / 2) < 0.03), "roughly centred on the origin in x, y"
    real = np.array(REAL_EXTENTS[name])
    assert np.allclose(hi - lo, real, rtol=0.05, atol=0.002), f"extents {hi - lo} vs {real}"
    # density of a real material between foam-filled plastic and solid brass: a mass that does
    # not fit the modelled volume points at a slip in either
    density = _load(name)["mass"] / mesh.volume
    assert 20 < density < 9000, f"density {density:.0f} kg/m³"


@pytest.mark.parametrize("name", CONVEYOR)
def test_conveyor_objects_in_the_papers_size_range(name: str, solids: dict):
    # "The objects chosen range in height from 15 cm to 45 cm, and breadth from 8 cm to 25 cm."
    ext = solids[name].extents
    tol = 1e-4  # the boolean engine works in single precision
    assert 0.15 - tol <= ext[2] <= 0.45 + tol
    assert 0.08 - tol <= max(ext[0], ext[1]) <= 0.25 + tol


@pytest.mark.parametrize("name", sorted(set(EMPTY) | set(SOLID)))
def test_cavities_openings_and_handles_are_where_the_grasps_need_them(name: str, solids: dict):
    mesh = solids[name]
    if name in EMPTY:
        assert not np.any(mesh.contains(np.array(EMPTY[name]))), "should be empty space"
    if name in SOLID:
        assert np.all(mesh.contains(np.array(SOLID[name]))), "should be material"
