"""Composite objects: a TOML list of primitive parts combined with boolean operations.

The format is /work/api-composite.md (kept in docs by the lead); in short::

    schema_version = 1
    units = "m"                 # or "mm"
    color = [0.8, 0.1, 0.1]     # optional RGB(A)
    mass = 1.2                  # optional kg
    symmetry = "C2"             # optional override
    description = "..."         # optional

    [[part]]
    shape = "box"               # box | cylinder | sphere | capsule | torus | cone
    size = [0.10, 0.05, 0.20]
    xyz = [0.0, 0.0, 0.10]      # optional
    rpy = [0.0, 0.0, 0.0]       # optional, fixed-axis roll, pitch, yaw
    operation = "union"         # optional: union | difference

Parts apply in order, starting from an empty solid. Every field is checked, and an error
names the file, the part (counted from 1) and the key.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass
from pathlib import Path

import tomli_w
import trimesh

from manipcli.errors import BadInput, closest
from manipcli.objects.primitives import (
    SHAPE_KEYS,
    Part,
    canonical_primitive,
    check_length,
    part_mesh,
    part_table,
)
from manipcli.objects.symmetry import parse_symmetry

SCHEMA_VERSION = 1
TOP_KEYS = ("schema_version", "units", "color", "mass", "symmetry", "description", "part")
POSE_KEYS = ("xyz", "rpy", "operation")
UNITS = {"m": 1.0, "mm": 0.001}
OPERATIONS = ("union", "difference")


@dataclass(frozen=True)
class CompositeSpec:
    """A parsed composite file; lengths already in metres."""

    parts: tuple[Part, ...]
    color: tuple[float, ...] | None = None  # RGB or RGBA in [0, 1]
    mass: float | None = None
    symmetry: str | None = None  # canonical label ("C2", "Cinf")
    description: str = ""
    units: str = "m"


def _is_number(value: object) -> bool:
    return isinstance(value, (int, float)) and not isinstance(value, bool)


def parse_color(value: object, where: str) -> tuple[float, ...]:
    """RGB or RGBA in [0, 1] as a tuple of floats, else BadInput naming ``where``."""
    fix = "give 3 or 4 numbers between 0 and 1, e.g. [0.8, 0.1, 0.1]"
    if not isinstance(value, (list, tuple)) or len(value) not in (3, 4):
        raise BadInput(f"{where} must be RGB or RGBA, got {value!r}", fix)
    for v in value:
        if not _is_number(v) or not math.isfinite(v) or not 0.0 <= v <= 1.0:
            raise BadInput(f"{where} has {v!r}, not a number between 0 and 1", fix)
    return tuple(float(v) for v in value)


def _vector(value: object, where: str, fix: str) -> tuple[float, float, float]:
    if not isinstance(value, list) or len(value) != 3:
        raise BadInput(f"{where} must be a list of 3 numbers, got {value!r}", fix)
    for v in value:
        if not _is_number(v) or not math.isfinite(v):
            raise BadInput(f"{where} has {v!r}, not a finite number", fix)
    return (float(value[0]), float(value[1]), float(value[2]))


def _parse_part(table: object, index: int, unit: float, where: str) -> Part:
    label = f"{where}: part {index}"
    if not isinstance(table, dict):
        raise BadInput(f"{label} is not a table", "write each part as a [[part]] table")
    shape = table.get("shape")
    if shape is None:
        raise BadInput(
            f"{label} has no 'shape'", 'add shape = "box" (or ' + ", ".join(SHAPE_KEYS) + ")"
        )
    if shape not in SHAPE_KEYS:
        near = closest(str(shape), list(SHAPE_KEYS))
        raise BadInput(
            f"{label}: unknown shape {shape!r}",
            f"did you mean '{near}'?" if near else "use one of: " + ", ".join(SHAPE_KEYS),
        )
    label = f"{label} ({shape})"
    allowed = ("shape",) + SHAPE_KEYS[shape] + POSE_KEYS
    for key in table:
        if key not in allowed:
            near = closest(key, list(allowed))
            hint = f"did you mean '{near}'? " if near else ""
            raise BadInput(
                f"{label}: unknown key '{key}'", f"{hint}a {shape} takes: " + ", ".join(allowed[1:])
            )
    dims: dict = {}
    for key in SHAPE_KEYS[shape]:
        fix = f"a {shape} needs " + ", ".join(SHAPE_KEYS[shape]) + " (see the composite format)"
        if key not in table:
            raise BadInput(f"{label}: missing '{key}'", fix)
        value = table[key]
        if key == "size":
            size = _vector(value, f"{label}: 'size'", "size = [x, y, z], full side lengths")
            dims[key] = tuple(check_length(v * unit, f"{label}: 'size'", fix) for v in size)
        else:
            if not _is_number(value):
                raise BadInput(f"{label}: '{key}' must be a number, got {value!r}", fix)
            dims[key] = check_length(value * unit, f"{label}: '{key}'", fix)
    if shape == "torus" and dims["minor_radius"] >= dims["major_radius"]:
        raise BadInput(
            f"{label}: minor_radius must be smaller than major_radius",
            "a ring needs a hole: make the tube thinner than the ring's radius",
        )
    fix = "xyz = [x, y, z] in the object frame; rpy = [roll, pitch, yaw] in radians"
    xyz = _vector(table.get("xyz", [0.0, 0.0, 0.0]), f"{label}: 'xyz'", fix)
    rpy = _vector(table.get("rpy", [0.0, 0.0, 0.0]), f"{label}: 'rpy'", fix)
    operation = table.get("operation", "union")
    if operation not in OPERATIONS:
        raise BadInput(
            f'{label}: \'operation\' must be "union" or "difference", got {operation!r}',
            'use operation = "difference" to carve the part out of the solid so far',
        )
    return Part(
        shape=shape,
        dims=dims,
        xyz=tuple(v * unit for v in xyz),  # type: ignore[arg-type]
        rpy=rpy,
        operation=operation,
        label=label,
    )


def parse_composite(text: str, where: str = "composite file") -> CompositeSpec:
    """Parse and check a composite TOML document; ``where`` names it in messages."""
    try:
        doc = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise BadInput(
            f"{where} is not valid TOML ({exc})", "fix the syntax at that line"
        ) from None
    for key in doc:
        if key not in TOP_KEYS:
            near = closest(key, list(TOP_KEYS))
            hint = f"did you mean '{near}'? " if near else ""
            raise BadInput(
                f"{where}: unknown key '{key}'", f"{hint}valid keys: " + ", ".join(TOP_KEYS)
            )
    version = doc.get("schema_version")
    if version is None:
        raise BadInput(
            f"{where} has no schema_version", f"add schema_version = {SCHEMA_VERSION} at the top"
        )
    if not isinstance(version, int) or isinstance(version, bool) or version != SCHEMA_VERSION:
        raise BadInput(
            f"{where} has schema_version {version!r}; this manip reads version {SCHEMA_VERSION}",
            f"write schema_version = {SCHEMA_VERSION} (or update manip for newer files)",
        )
    units = doc.get("units", "m")
    if units not in UNITS:
        raise BadInput(f'{where}: units must be "m" or "mm", got {units!r}', 'set units = "m"')
    color = None if "color" not in doc else parse_color(doc["color"], f"{where}: color")
    mass = doc.get("mass")
    if mass is not None:
        if not _is_number(mass) or not math.isfinite(mass) or mass <= 0:
            raise BadInput(
                f"{where}: mass must be a positive number of kg, got {mass!r}", "e.g. mass = 1.2"
            )
        mass = float(mass)
    symmetry = None
    if "symmetry" in doc:
        try:
            symmetry = parse_symmetry(doc["symmetry"])[0]
        except BadInput as exc:
            raise BadInput(f"{where}: {exc.problem}", exc.fix) from None
    description = doc.get("description", "")
    if not isinstance(description, str):
        raise BadInput(f"{where}: description must be a string", 'quote it: description = "..."')
    tables = doc.get("part")
    if not tables:
        raise BadInput(f"{where} has no parts", "add at least one [[part]] table")
    if not isinstance(tables, list):
        raise BadInput(f"{where}: 'part' must be an array of tables", "write each part as [[part]]")
    parts = tuple(_parse_part(t, i + 1, UNITS[units], where) for i, t in enumerate(tables))
    if parts[0].operation == "difference":
        raise BadInput(
            f"{where}: part 1 is a difference, but there is nothing to carve yet",
            "start with a union part; differences carve the parts before them",
        )
    return CompositeSpec(
        parts=parts, color=color, mass=mass, symmetry=symmetry, description=description, units=units
    )


def read_composite(path: Path) -> tuple[CompositeSpec, bytes]:
    """Parse a composite file; returns the spec and the file's bytes."""
    path = Path(path)
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "does not exist"
        raise BadInput(f"composite file {path} {what}", "check the path given to --composite")
    data = path.read_bytes()
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise BadInput(
            f"composite file {path} is not a text (UTF-8) file", "give a TOML file"
        ) from None
    return parse_composite(text, where=str(path)), data


def build_solid(parts: tuple[Part, ...] | list[Part], where: str = "composite") -> trimesh.Trimesh:
    """The watertight solid of ``parts`` applied in order (unions and differences).

    Consecutive unions are merged in one boolean call (manifold3d), which is faster and
    more robust than one call per part.
    """
    solid: trimesh.Trimesh | None = None
    i = 0
    while i < len(parts):
        op = parts[i].operation
        j = i
        while j < len(parts) and parts[j].operation == op:
            j += 1
        meshes = [part_mesh(p) for p in parts[i:j]]
        if op == "union":
            group = [solid] + meshes if solid is not None else meshes
            solid = group[0] if len(group) == 1 else trimesh.boolean.union(group, engine="manifold")
        else:
            solid = trimesh.boolean.difference([solid] + meshes, engine="manifold")
        if solid is None or len(solid.faces) == 0 or solid.volume <= 0:
            raise BadInput(
                f"{where}: nothing is left after part {j} (the differences carve away everything)",
                "check the sizes and positions of the difference parts",
            )
        i = j
    assert solid is not None
    solid = trimesh.Trimesh(solid.vertices, solid.faces, process=True)
    if not solid.is_watertight:  # manifold3d's output is closed; this guards the engine
        raise BadInput(
            f"{where}: the boolean operations did not give a closed solid", "simplify the parts"
        )
    return solid


def primitive_composite_toml(part: Part) -> str:
    """A composite file equivalent to a ``--primitive`` part (written as source.toml)."""
    doc = {
        "schema_version": SCHEMA_VERSION,
        "units": "m",
        "description": f"primitive: {canonical_primitive(part)}",
        "part": [part_table(part)],
    }
    return tomli_w.dumps(doc)


__all__ = [
    "CompositeSpec",
    "build_solid",
    "parse_color",
    "parse_composite",
    "primitive_composite_toml",
    "read_composite",
]
