"""``build_model``: the core of ``manip model-object NAME``.

From one source (a mesh file, a primitive spec or a composite TOML) it makes a watertight
solid, puts it in the object frame, computes its mass properties, symmetry, resting poses,
signed distance field and convex decomposition, and writes the model folder atomically:
everything is written into a temporary sibling ``.tmp-<name>-…`` that then replaces the
folder, so an error leaves the previous model (or nothing) behind, never a half model.
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import math
import os
import re
import shutil
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import tomli_w

from manipcli import atomic
from manipcli.config import ModelObjectConfig
from manipcli.errors import BadInput
from manipcli.objects import composite as composite_mod
from manipcli.objects.decompose import convex_parts
from manipcli.objects.mesh_io import read_mesh_file, write_obj, write_obj_groups
from manipcli.objects.model import (
    CONTACT_SDF_FILE,
    FILE_KEYS,
    MODEL_FILE,
    ObjectModel,
    load_model,
    model_document,
)
from manipcli.objects.primitives import canonical_primitive, parse_primitive, part_mesh
from manipcli.objects.properties import mass_properties, object_frame_offset, stable_poses
from manipcli.objects.repair import repair_mesh
from manipcli.objects.sdf import SurfaceDistance, compute_parts_sdf, compute_sdf
from manipcli.objects.symmetry import detect_symmetry, parse_symmetry
from manipcli.objects.urdf import write_urdf

# Shapes whose meshes are convex (a torus is not).
CONVEX_SHAPES = ("box", "cylinder", "sphere", "capsule", "cone")
#: bump when a change of this module changes the models it writes (stale-model detection)
ALGORITHM_VERSION = 1
NAME_PATTERN = re.compile(r"[a-z0-9][a-z0-9_-]{0,39}")
DEFAULT_COLOR = (0.6, 0.6, 0.6, 1.0)
# Meshes smaller than this (m) after scaling get a warning: probably wrong units.
SMALL_OBJECT = 0.005
# Seed of the surface samples used for symmetry detection: models are reproducible.
_SYMMETRY_SEED = 0


@dataclass
class BuildTimings:
    """Seconds spent in each stage of the last ``build_model`` call (for benchmarks)."""

    stages: dict[str, float] = field(default_factory=dict)

    def add(self, stage: str, start: float) -> float:
        now = time.perf_counter()
        self.stages[stage] = self.stages.get(stage, 0.0) + now - start
        return now


#: timings of the most recent build in this process (read by benchmarks, never by logic)
last_timings = BuildTimings()


def validate_name(name: str) -> str:
    """``name`` if it is a short lowercase model name, else BadInput."""
    if not isinstance(name, str) or not NAME_PATTERN.fullmatch(name):
        raise BadInput(
            f"invalid object name {name!r}",
            "use 1-40 lowercase letters, digits, '_' or '-', starting with a letter or digit "
            "(e.g. 'drill', 'tea_box')",
        )
    return name


def _check_positive(value: float | None, option: str, example: str) -> float | None:
    if value is None:
        return None
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise BadInput(
            f"{option} must be a number, got {value!r}", f"e.g. {option} {example}"
        ) from None
    if not math.isfinite(v) or v <= 0:
        raise BadInput(
            f"{option} must be a finite positive number, got {value}", f"e.g. {option} {example}"
        )
    return v


def _canonical_color(color) -> tuple[float, float, float, float] | None:
    if color is None:
        return None
    rgba = composite_mod.parse_color(list(color), "--color")
    return rgba if len(rgba) == 4 else (*rgba, 1.0)  # type: ignore[return-value]


def _one_source(mesh_file, primitive, composite_file) -> str:
    given = [
        k
        for k, v in (("mesh", mesh_file), ("primitive", primitive), ("composite", composite_file))
        if v is not None
    ]
    if len(given) != 1:
        problem = "no object source given" if not given else "more than one object source given"
        raise BadInput(
            problem, "give exactly one of --mesh FILE, --primitive SPEC or --composite FILE"
        )
    return given[0]


def _hash(kind: str, source_sha256: str, options: dict, config: ModelObjectConfig) -> str:
    doc = {
        "algorithm": ALGORITHM_VERSION,
        "kind": kind,
        "source_sha256": source_sha256,
        "options": options,
        "config": _config_used(config),
    }
    return hashlib.sha256(json.dumps(doc, sort_keys=True).encode()).hexdigest()


def _config_used(config: ModelObjectConfig) -> dict:
    """The config values that change a model (millimetre_threshold only refuses)."""
    return {
        "density": float(config.density),
        "sdf_resolution": float(config.sdf_resolution),
        "sdf_padding": float(config.sdf_padding),
        "max_convex_hulls": int(config.max_convex_hulls),
        "symmetry_tolerance": float(config.symmetry_tolerance),
    }


def _options(mass, scale, symmetry, color) -> dict:
    """The model-object options that were given, canonical (TOML- and JSON-ready)."""
    out: dict = {}
    if scale is not None:
        out["scale"] = scale
    if mass is not None:
        out["mass"] = mass
    if symmetry is not None:
        out["symmetry"] = symmetry
    if color is not None:
        out["color"] = list(color)
    return out


def _checked_options(mass, scale, symmetry, color) -> dict:
    mass = _check_positive(mass, "--mass", "0.5")
    scale = _check_positive(scale, "--scale", "0.001")
    label = parse_symmetry(symmetry)[0] if symmetry is not None else None
    return _options(mass, scale, label, _canonical_color(color))


def _source_bytes(kind: str, mesh_file, primitive, composite_file) -> bytes:
    if kind == "primitive":
        return canonical_primitive(parse_primitive(primitive)).encode()
    path = Path(mesh_file if kind == "mesh" else composite_file)
    if not path.is_file():
        raise BadInput(f"{kind} file {path} does not exist", f"check the path given to --{kind}")
    return path.read_bytes()


def model_input_hash(
    *,
    mesh_file: Path | None = None,
    primitive: str | None = None,
    composite_file: Path | None = None,
    config: ModelObjectConfig,
    mass: float | None = None,
    scale: float | None = None,
    symmetry: str | None = None,
    color: tuple | None = None,
) -> str:
    """The ``input_hash`` that ``build_model`` with these arguments writes into model.toml.

    sha256 over the source (the file's bytes, or the primitive spec in canonical form), the
    options that change the result and the config values used; a model whose stored hash
    differs from this is stale.
    """
    kind = _one_source(mesh_file, primitive, composite_file)
    data = _source_bytes(kind, mesh_file, primitive, composite_file)
    options = _checked_options(mass, scale, symmetry, color)
    return _hash(kind, hashlib.sha256(data).hexdigest(), options, config)


def recompute_input_hash(model: ObjectModel, config: ModelObjectConfig) -> str:
    """The input hash of ``model`` rebuilt from its own source copy and recorded options.

    Compare with ``model.input_hash`` to see whether the config (or manip) has changed
    since the model was built.
    """
    opts = model.options
    kwargs = {
        "mass": opts.get("mass"),
        "scale": opts.get("scale"),
        "symmetry": opts.get("symmetry"),
        "color": opts.get("color"),
    }
    kind = model.source.get("kind")
    if kind == "primitive":
        return model_input_hash(primitive=model.source["spec"], config=config, **kwargs)
    src = model.source_path
    if src is None or not src.is_file():
        raise BadInput(
            f"object model {model.root} has no copy of its source",
            f"re-run `manip model-object {model.name} ...`",
        )
    if kind == "mesh":
        return model_input_hash(mesh_file=src, config=config, **kwargs)
    return model_input_hash(composite_file=src, config=config, **kwargs)


def _check_target(final: Path) -> None:
    """Refuse to replace a folder that is not an object model (someone's own files)."""
    if not final.exists():
        return
    if not final.is_dir():
        raise BadInput(f"{final} exists and is not a folder", "remove it or choose another name")
    entries = {p.name for p in final.iterdir()}
    if entries and MODEL_FILE not in entries and not any(e.startswith("source.") for e in entries):
        raise BadInput(
            f"{final} exists and is not an object model (no {MODEL_FILE})",
            "remove the folder or choose another name",
        )


def _replace_folder(tmp: Path, final: Path) -> None:
    """Put ``tmp`` in the place of ``final``; the old folder is moved aside, then deleted."""
    old = None
    if final.exists():
        old = Path(tempfile.mkdtemp(prefix=f".tmp-{final.name}-old-", dir=final.parent))
        os.rmdir(old)  # mkdtemp reserved a unique name; rename needs it free
        os.replace(final, old)
    try:
        os.replace(tmp, final)
    except BaseException:
        if old is not None:
            os.replace(old, final)
        raise
    if old is not None:
        shutil.rmtree(old, ignore_errors=True)


def build_model(
    name: str,
    *,
    mesh_file: Path | None = None,
    primitive: str | None = None,
    composite_file: Path | None = None,
    out_root: Path,
    config: ModelObjectConfig,
    mass: float | None = None,
    scale: float | None = None,
    symmetry: str | None = None,
    color: tuple | None = None,
) -> tuple[ObjectModel, list[str]]:
    """Model an object and write ``out_root/<name>/``; returns the model and warnings.

    Exactly one of ``mesh_file`` (OBJ, STL, PLY, GLB), ``primitive`` ("box X Y Z",
    "cylinder R H", "sphere R", "capsule R H", metres) or ``composite_file`` (TOML, see
    ``manipcli.objects.composite``). ``mass`` (kg) replaces the uniform density
    ``config.density``; ``scale`` multiplies every length (a source larger than
    ``config.millimetre_threshold`` metres is refused without it); ``symmetry`` ("C1".."C99",
    "Cinf") replaces detection; ``color`` is RGB or RGBA in [0, 1]. Options given here win
    over the same fields of a composite file. Raises ``BadInput`` for anything the user can
    fix; on any error the previous model (if any) is left untouched.
    """
    timings = BuildTimings()
    t = time.perf_counter()
    validate_name(name)
    kind = _one_source(mesh_file, primitive, composite_file)
    options = _checked_options(mass, scale, symmetry, color)
    out_root = Path(out_root)
    final = out_root / name
    _check_target(final)
    warnings: list[str] = []

    # ---- the solid, as authored
    description = ""
    file_mass = file_symmetry = file_color = None
    exact_parts: list | None = None
    if kind == "mesh":
        path = Path(mesh_file)  # type: ignore[arg-type]
        raw, data, notes = read_mesh_file(path)
        solid, repairs = repair_mesh(raw, label=f"mesh file {path}")
        warnings += notes + [f"{path.name}: {r}" for r in repairs]
        spec = path.name
        source_name = "source" + path.suffix.lower()
    elif kind == "primitive":
        part = parse_primitive(primitive)  # type: ignore[arg-type]
        solid = part_mesh(part)
        spec = canonical_primitive(part)
        data = spec.encode()
        source_name = "source.toml"
        description = f"primitive: {spec}"
    else:
        path = Path(composite_file)  # type: ignore[arg-type]
        comp, data = composite_mod.read_composite(path)
        solid = composite_mod.build_solid(comp.parts, where=str(path))
        spec = path.name
        source_name = "source.toml"
        description = comp.description
        file_mass, file_symmetry, file_color = comp.mass, comp.symmetry, comp.color
        if all(p.operation == "union" and p.shape in CONVEX_SHAPES for p in comp.parts):
            # the parts are an exact convex decomposition, better and faster than V-HACD's
            exact_parts = [part_mesh(p) for p in comp.parts]
    source_sha = hashlib.sha256(data).hexdigest()
    input_hash = _hash(kind, source_sha, options, config)
    t = timings.add("solid", t)

    # ---- units
    size = float(np.max(solid.extents))
    scale_v = options.get("scale")
    if scale_v is None and size > config.millimetre_threshold:
        raise BadInput(
            f"{kind} {spec} is {size:.4g} m across, which looks like millimetres",
            "pass --scale 0.001 to convert (or --scale 1 to keep)",
        )
    if scale_v is not None and scale_v != 1.0:
        solid.apply_scale(scale_v)
        for p in exact_parts or []:
            p.apply_scale(scale_v)
        warnings.append(
            f"scaled by {scale_v:g} (--scale): {size:.4g} → {size * scale_v:.4g} m across"
            + (
                " (the source looked like millimetres)"
                if size > config.millimetre_threshold
                else ""
            )
        )
    elif scale_v == 1.0 and size > config.millimetre_threshold:
        warnings.append(f"kept the size, {size:.4g} m across, as --scale 1 asked")
    if float(np.max(solid.extents)) < SMALL_OBJECT:
        warnings.append(
            f"the object is only {1000 * float(np.max(solid.extents)):.3g} mm across; "
            "check its units (--scale)"
        )

    # ---- object frame and mass properties
    density = config.density
    target_mass = options.get("mass", file_mass)
    props = mass_properties(solid, density, target_mass)
    offset = object_frame_offset(solid, props.center_of_mass)
    solid.apply_translation(offset)
    for p in exact_parts or []:
        p.apply_translation(offset)
    props = mass_properties(solid, density, target_mass)
    t = timings.add("mass", t)

    # ---- symmetry, poses, distance field, convex parts
    distance = SurfaceDistance(
        solid, spacing=min(config.sdf_resolution / 4.0, config.symmetry_tolerance / 3.0)
    )
    t = timings.add("distance_index", t)
    override = options.get("symmetry", file_symmetry)
    if override is not None:
        sym_label, sym_order = parse_symmetry(override)
        sym_source = "override"
    else:
        sym_label, sym_order = detect_symmetry(
            solid, distance, config.symmetry_tolerance, np.random.default_rng(_SYMMETRY_SEED)
        )
        sym_source = "detected"
    t = timings.add("symmetry", t)
    poses = stable_poses(solid, props.center_of_mass, sym_order)
    t = timings.add("stable_poses", t)
    field_ = compute_sdf(solid, config.sdf_resolution, config.sdf_padding, distance)
    t = timings.add("sdf", t)
    hulls, notes = convex_parts(solid, config.max_convex_hulls, exact_parts)
    warnings += notes
    t = timings.add("convex_decomposition", t)
    contact_field = compute_parts_sdf(hulls, field_)
    t = timings.add("contact_sdf", t)

    rgba = options.get("color")
    if rgba is None:
        rgba = _canonical_color(file_color) if file_color is not None else DEFAULT_COLOR
    source = {"kind": kind, "spec": spec, "sha256": source_sha, "file": source_name}
    doc = model_document(
        name=name,
        mass=props.mass,
        volume=props.volume,
        center_of_mass=props.center_of_mass,
        inertia=props.inertia,
        bounds=np.asarray(solid.bounds),
        color=tuple(rgba),  # type: ignore[arg-type]
        symmetry=sym_label,
        symmetry_order=sym_order,
        symmetry_source=sym_source,
        stable_poses=poses,
        source=source,
        input_hash=input_hash,
        description=description,
        options=options,
        config=_config_used(config),
        files=dict(FILE_KEYS),
    )

    # ---- write into a temporary sibling, then swap it in
    created_root = not out_root.exists()
    out_root.mkdir(parents=True, exist_ok=True)
    tmp = atomic.temporary_dir(final)
    try:
        write_obj(tmp / FILE_KEYS["collision_mesh"], solid)
        write_obj_groups(
            tmp / FILE_KEYS["convex_parts"], hulls, names=[f"hull_{i}" for i in range(len(hulls))]
        )
        write_urdf(
            tmp / FILE_KEYS["urdf"],
            name=name,
            mass=props.mass,
            center_of_mass=props.center_of_mass,
            inertia=props.inertia,
            color=tuple(rgba),
            visual_file=FILE_KEYS["collision_mesh"],
            collision_file=FILE_KEYS["convex_parts"],
        )
        field_.save(tmp / FILE_KEYS["sdf"])
        contact_field.save(tmp / CONTACT_SDF_FILE)
        if kind == "primitive":
            (tmp / source_name).write_text(composite_mod.primitive_composite_toml(part))
        else:
            (tmp / source_name).write_bytes(data)
        (tmp / MODEL_FILE).write_text(tomli_w.dumps(doc))
        load_model(tmp, name=name)  # never swap in a model that would not load
        _replace_folder(tmp, final)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        if created_root:
            with contextlib.suppress(OSError):
                out_root.rmdir()  # only if still empty
        raise
    timings.add("write", t)
    global last_timings
    last_timings = timings
    return load_model(final), warnings


__all__ = [
    "ALGORITHM_VERSION",
    "BuildTimings",
    "build_model",
    "model_input_hash",
    "recompute_input_hash",
    "validate_name",
]
