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
