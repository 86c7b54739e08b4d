"""Primitive solids: the shapes of ``--primitive`` and of composite parts.

Every shape is centred on its own frame with its axis along z, as /work/api-composite.md
describes: box (full side lengths), cylinder (radius, full height), sphere (radius),
capsule (radius, height of the cylindrical section; caps added), torus (major and minor
radius, ring in the xy plane), cone (radius, height; base at z = -height/2).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import trimesh

from manipcli.errors import BadInput
from manipcli.transforms import T_from_xyz_rpy

#: shape -> its dimension keys, in the order ``--primitive`` takes them
SHAPE_KEYS: dict[str, tuple[str, ...]] = {
    "box": ("size",),
    "cylinder": ("radius", "height"),
    "sphere": ("radius",),
    "capsule": ("radius", "height"),
    "torus": ("major_radius", "minor_radius"),
    "cone": ("radius", "height"),
}
#: the shapes ``--primitive`` accepts, with the usage shown in error messages
PRIMITIVE_USAGE = {
    "box": "box X Y Z",
    "cylinder": "cylinder R H",
    "sphere": "sphere R",
    "capsule": "capsule R H",
}
LENGTH_KEYS = ("size", "radius", "height", "major_radius", "minor_radius")

# Tessellation: fine enough that a 64-gon deviates from its circle by 0.12 % of the radius,
# far below the symmetry tolerance for hand-sized objects.
SECTIONS = 64
SPHERE_SUBDIVISIONS = 3


@dataclass(frozen=True)
class Part:
    """One primitive solid placed in the object frame."""

    shape: str
    dims: dict[str, float | tuple[float, float, float]]  # metres; "size" is (3,)
    xyz: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rpy: tuple[float, float, float] = (0.0, 0.0, 0.0)
    operation: str = "union"
    label: str = field(default="", compare=False)  # names the part in messages


def check_length(value: float, what: str, fix: str) -> float:
    """A finite, positive length, else BadInput naming ``what``."""
    if not math.isfinite(value) or value <= 0:
        raise BadInput(f"{what} must be a finite positive length, got {value}", fix)
    return float(value)


def part_mesh(part: Part) -> trimesh.Trimesh:
    """The watertight mesh of one part, placed at its pose."""
    d = part.dims
    if part.shape == "box":
        mesh = trimesh.creation.box(extents=d["size"])
    elif part.shape == "cylinder":
        mesh = trimesh.creation.cylinder(radius=d["radius"], height=d["height"], sections=SECTIONS)
    elif part.shape == "sphere":
        mesh = trimesh.creation.icosphere(subdivisions=SPHERE_SUBDIVISIONS, radius=d["radius"])
    elif part.shape == "capsule":
        mesh = trimesh.creation.capsule(
            height=d["height"], radius=d["radius"], count=[SECTIONS // 2, SECTIONS]
        )
    elif part.shape == "torus":
        mesh = trimesh.creation.torus(
            major_radius=d["major_radius"],
            minor_radius=d["minor_radius"],
            major_sections=SECTIONS,
            minor_sections=SECTIONS // 2,
        )
    elif part.shape == "cone":
        mesh = trimesh.creation.cone(radius=d["radius"], height=d["height"], sections=SECTIONS)
        mesh.apply_translation([0.0, 0.0, -d["height"] / 2.0])  # trimesh puts the base at 0
    else:  # parsing rejects unknown shapes; this guards programming errors
        raise ValueError(f"unknown shape {part.shape}")
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=True)
    if mesh.volume < 0:
        mesh.invert()
    mesh.apply_transform(T_from_xyz_rpy(part.xyz, part.rpy))
    return mesh


def parse_primitive(spec: str) -> Part:
    """A ``--primitive`` spec such as "box 0.1 0.05 0.2" (metres) as a Part."""
    usage = "; ".join(PRIMITIVE_USAGE.values())
    words = str(spec).replace(",", " ").split()
    if not words:
        raise BadInput("empty --primitive", f"give a shape and its sizes in metres: {usage}")
    shape = words[0].lower()
    if shape not in PRIMITIVE_USAGE:
        from manipcli.errors import unknown

        raise unknown("primitive shape", shape, list(PRIMITIVE_USAGE))
    numbers = []
    for word in words[1:]:
        try:
            numbers.append(float(word))
        except ValueError:
            raise BadInput(
                f"primitive '{spec}': '{word}' is not a number", f"use {PRIMITIVE_USAGE[shape]}"
            ) from None
    wanted = 3 if shape == "box" else len(SHAPE_KEYS[shape])
    if len(numbers) != wanted:
        raise BadInput(
            f"primitive '{spec}': {shape} takes {wanted} sizes, got {len(numbers)}",
            f"use {PRIMITIVE_USAGE[shape]} (metres)",
        )
    fix = f"use {PRIMITIVE_USAGE[shape]} with positive sizes in metres"
    for value in numbers:
        check_length(value, f"primitive '{spec}': every size", fix)
    if shape == "box":
        dims: dict = {"size": tuple(numbers)}
    else:
        dims = dict(zip(SHAPE_KEYS[shape], numbers, strict=True))
    return Part(shape=shape, dims=dims, label=f"primitive '{spec}'")


def canonical_primitive(part: Part) -> str:
    """The spec of a primitive part in one canonical spelling ("box 0.1 0.05 0.2")."""
    values: list[float] = []
    for key in SHAPE_KEYS[part.shape]:
        v = part.dims[key]
        values.extend(v if isinstance(v, tuple) else (v,))
    return " ".join([part.shape] + [repr(float(v)) for v in values])


def part_table(part: Part) -> dict:
    """The [[part]] table of a composite file that describes ``part``."""
    table: dict = {"shape": part.shape}
    for key in SHAPE_KEYS[part.shape]:
        v = part.dims[key]
        table[key] = [float(x) for x in v] if isinstance(v, tuple) else float(v)
    if any(part.xyz):
        table["xyz"] = [float(x) for x in part.xyz]
    if any(part.rpy):
        table["rpy"] = [float(x) for x in part.rpy]
    if part.operation != "union":
        table["operation"] = part.operation
    return table
