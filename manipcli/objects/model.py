"""Object models on disk: the folder ``objects/<name>/`` and its ``model.toml``.

A model folder holds::

    model.toml      schema_version, units, mass properties, symmetry, poses, hashes, files
    collision.obj   the watertight surface (metres, object frame)
    convex.obj      convex decomposition, one ``o`` group per hull
    model.urdf      one link "base": visual collision.obj, collision convex.obj
    sdf.npz         signed distance field (values, origin, resolution)
    source.<ext>    the input as given (a mesh file, or a composite TOML), to rebuild it

Object frame: z up, origin on the table plane (z = 0 at the lowest point as authored),
x and y at the centre of mass's projection.
"""

from __future__ import annotations

import math
import re
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import trimesh

from manipcli.errors import BadInput
from manipcli.objects.mesh_io import read_obj
from manipcli.objects.sdf import SignedDistanceField
from manipcli.objects.symmetry import parse_symmetry

SCHEMA_VERSION = 1
MODEL_FILE = "model.toml"
FILE_KEYS = {
    "collision_mesh": "collision.obj",
    "convex_parts": "convex.obj",
    "urdf": "model.urdf",
    "sdf": "sdf.npz",
}
SOURCE_KINDS = ("mesh", "primitive", "composite")
#: the distance field of the convex parts (``ObjectModel.contact_sdf``); optional: a model
#: written before it existed computes it on first use
CONTACT_SDF_FILE = "contact_sdf.npz"


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality, hashable
class StablePose:
    """A resting pose on a table and how likely a random drop ends in it."""

    T_table_obj: np.ndarray  # (4, 4): object frame when resting on the plane z = 0
    probability: float


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality, hashable
class ObjectModel:
    """An object model loaded from its folder (see the module docstring)."""

    name: str
    root: Path  # the folder objects/<name>/
    schema_version: int
    units: str  # "m"
    mass: float  # kg
    center_of_mass: np.ndarray  # (3,) float, object frame
    inertia: np.ndarray  # (3, 3) float, about the COM, object frame axes, kg m²
    extents: np.ndarray  # (3,) float, axis-aligned bounding box size in the object frame
    bounds: np.ndarray  # (2, 3) float, min and max corner
    color: tuple[float, float, float, float]  # RGBA in [0, 1]
    symmetry: str  # "C1", "C2", ..., "Cinf"
    symmetry_order: int  # 1, 2, ...; 0 means C∞
    symmetry_source: str  # "detected" or "override"
    stable_poses: list[StablePose]  # most probable first
    source: dict  # {"kind": "mesh"|"primitive"|"composite", "spec": str, "sha256": str, "file"}
    input_hash: str  # sha256 over the inputs (source bytes + options)
    collision_mesh_file: str  # "collision.obj"
    convex_parts_file: str  # "convex.obj"
    urdf_file: str  # "model.urdf"
    sdf_file: str  # "sdf.npz"
    volume: float = 0.0  # m³
    description: str = ""
    options: dict = field(default_factory=dict)  # the model-object options that were given
    _cache: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    @property
    def urdf_path(self) -> Path:
        return self.root / self.urdf_file

    @property
    def collision_mesh_path(self) -> Path:
        return self.root / self.collision_mesh_file

    @property
    def convex_parts_path(self) -> Path:
        return self.root / self.convex_parts_file

    @property
    def sdf_path(self) -> Path:
        return self.root / self.sdf_file

    @property
    def source_path(self) -> Path | None:
        """The copy of the input inside the folder (source.<ext>), if recorded."""
        name = self.source.get("file")
        return self.root / name if name else None

    def mesh(self) -> trimesh.Trimesh:
        """The watertight collision mesh (loaded once, then cached). Do not modify it."""
        if "mesh" not in self._cache:
            try:
                self._cache["mesh"] = read_obj(self.collision_mesh_path)
            except (OSError, ValueError) as exc:
                raise _corrupt(self.root, self.name, self.collision_mesh_path, str(exc)) from None
        return self._cache["mesh"]

    def sdf(self) -> SignedDistanceField:
        """The signed distance field (loaded once, then cached)."""
        if "sdf" not in self._cache:
            self._cache["sdf"] = _load_sdf(self.root, self.name, self.sdf_path)
        return self._cache["sdf"]

    def contact_sdf(self) -> SignedDistanceField:
        """The signed distance field of the shape the simulator's body has: the union of
        the convex parts (``convex.obj``, its collision shape) on the grid of ``sdf()``.

        What a hand touching the simulated object feels; ``sdf()`` is the watertight
        mesh's, which is what the camera renders. The two differ where the decomposition
        bridges a concavity (a cup's cavity: up to ~1 cm). Read from ``contact_sdf.npz``
        (written by model-object), else computed from the parts (seconds) and cached.
        """
        if "contact_sdf" not in self._cache:
            path = self.root / CONTACT_SDF_FILE
            if path.is_file():
                self._cache["contact_sdf"] = _load_sdf(self.root, self.name, path)
            else:
                from manipcli.objects.mesh_io import read_obj_groups
                from manipcli.objects.sdf import compute_parts_sdf

                try:
                    parts = read_obj_groups(self.convex_parts_path)
                except (OSError, ValueError) as exc:
                    raise _corrupt(self.root, self.name, self.convex_parts_path, str(exc)) from None
                self._cache["contact_sdf"] = compute_parts_sdf(parts, self.sdf())
        return self._cache["contact_sdf"]

    def planar_symmetry_period(self) -> float:
        """Yaw period of the symmetry: 2π/order, or 0.0 for C∞."""
        return 0.0 if self.symmetry_order == 0 else 2.0 * math.pi / self.symmetry_order


# --------------------------------------------------------------------------------------
# model.toml


def _rebuild_hint(root: Path, name: str) -> str:
    """The command that rebuilds the model in ``root``, as precisely as the folder tells."""
    sources = sorted(root.glob("source.*")) if root.is_dir() else []
    if sources:
        src = sources[0]
        option = "--composite" if src.suffix == ".toml" else "--mesh"
        extra = "" if option == "--composite" else " ..."
        return f"re-run `manip model-object {name} {option} {src}{extra}`"
    return f"re-run `manip model-object {name} ...`"


def _corrupt(root: Path, name: str, file: Path, why: str) -> BadInput:
    return BadInput(f"object model file {file} is corrupt: {why}", _rebuild_hint(root, name))


def _load_sdf(root: Path, name: str, path: Path) -> SignedDistanceField:
    try:
        return SignedDistanceField.load(path)
    except Exception as exc:  # zipfile, numpy and OS errors of a damaged file
        raise _corrupt(root, name, path, str(exc) or type(exc).__name__) from None


def _array(doc: dict, key: str, shape: tuple[int, ...], fail) -> np.ndarray:
    if key not in doc:
        raise fail(f"missing '{key}'")
    try:
        value = np.array(doc[key], dtype=float)
    except (TypeError, ValueError):
        raise fail(f"'{key}' is not an array of numbers") from None
    if value.shape != shape:
        raise fail(f"'{key}' has shape {value.shape}, expected {shape}")
    if not np.isfinite(value).all():
        raise fail(f"'{key}' contains NaN or infinity")
    return value


def _number(doc: dict, key: str, fail, positive: bool = False) -> float:
    value = doc.get(key)
    if not isinstance(value, (int, float)) or isinstance(value, bool) or not math.isfinite(value):
        raise fail(f"'{key}' must be a finite number")
    if positive and value <= 0:
        raise fail(f"'{key}' must be positive")
    return float(value)


def _string(doc: dict, key: str, fail) -> str:
    value = doc.get(key)
    if not isinstance(value, str):
        raise fail(f"'{key}' must be a string")
    return value


def load_model(root: Path, *, name: str | None = None) -> ObjectModel:
    """Load and check the model in folder ``root`` (``name``: default the folder's name).

    Raises ``BadInput`` naming the file and the command that rebuilds it when model.toml
    is missing or corrupt (syntax, schema version, keys, array shapes) or a file it lists
    is missing, empty, or (for sdf.npz) unreadable.
    """
    root = Path(root)
    name = root.name if name is None else name
    path = root / MODEL_FILE
    if not path.is_file():
        raise BadInput(f"object model {root} has no {MODEL_FILE}", _rebuild_hint(root, name))

    def fail(why: str) -> BadInput:
        return _corrupt(root, name, path, why)

    try:
        doc = tomllib.loads(path.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise fail(f"not valid TOML ({exc})") from None
    version = doc.get("schema_version")
    if version != SCHEMA_VERSION or isinstance(version, bool):
        if isinstance(version, int) and not isinstance(version, bool) and version > SCHEMA_VERSION:
            raise BadInput(
                f"object model file {path} has schema_version {version}, newer than this manip "
                f"reads ({SCHEMA_VERSION})",
                "update manip, or " + _rebuild_hint(root, name),
            )
        raise fail(f"schema_version is {version!r}, expected {SCHEMA_VERSION}")
    stored_name = _string(doc, "name", fail)
    if stored_name != name:
        raise fail(f"it names the object '{stored_name}' but its folder is '{name}'")
    units = _string(doc, "units", fail)
    if units != "m":
        raise fail(f"units are '{units}', expected 'm'")
    mass = _number(doc, "mass", fail, positive=True)
    volume = _number(doc, "volume", fail, positive=True) if "volume" in doc else 0.0
    com = _array(doc, "center_of_mass", (3,), fail)
    inertia = _array(doc, "inertia", (3, 3), fail)
    if (
        not np.allclose(inertia, inertia.T, rtol=1e-6, atol=1e-12)
        or np.linalg.eigvalsh(inertia).min() < -1e-12
    ):
        raise fail("'inertia' is not a symmetric positive semi-definite matrix")
    extents = _array(doc, "extents", (3,), fail)
    bounds = _array(doc, "bounds", (2, 3), fail)
    if (extents < 0).any() or (bounds[1] < bounds[0]).any():
        raise fail("'extents' or 'bounds' are negative")
    color = _array(doc, "color", (4,), fail)
    if (color < 0).any() or (color > 1).any():
        raise fail("'color' values must be in [0, 1]")
    symmetry = _string(doc, "symmetry", fail)
    try:
        label, order = parse_symmetry(symmetry)
    except BadInput:
        raise fail(f"'symmetry' is {symmetry!r}") from None
    if doc.get("symmetry_order") != order:
        raise fail(f"'symmetry_order' {doc.get('symmetry_order')!r} does not match {label}")
    symmetry_source = _string(doc, "symmetry_source", fail)
    if symmetry_source not in ("detected", "override"):
        raise fail(f"'symmetry_source' is {symmetry_source!r}, expected 'detected' or 'override'")
    input_hash = _string(doc, "input_hash", fail)
    if not re.fullmatch(r"[0-9a-f]{64}", input_hash):
        raise fail("'input_hash' is not a sha256 hex digest")
    source = doc.get("source")
    if not isinstance(source, dict) or source.get("kind") not in SOURCE_KINDS:
        raise fail("[source] is missing or its kind is not mesh, primitive or composite")
    for key in ("spec", "sha256"):
        if not isinstance(source.get(key), str):
            raise fail(f"[source] has no '{key}'")
    files = doc.get("files")
    if not isinstance(files, dict):
        raise fail("[files] is missing")
    names: dict[str, str] = {}
    for key in FILE_KEYS:
        value = files.get(key)
        # plain names only: a model never points outside its own folder
        if not isinstance(value, str) or not value or Path(value).name != value:
            raise fail(f"[files] '{key}' must be a file name in the model folder")
        file = root / value
        if not file.is_file() or file.stat().st_size == 0:
            raise BadInput(
                f"object model {root} lacks its file {value} (missing or empty)",
                _rebuild_hint(root, name),
            )
        names[key] = value
    poses_doc = doc.get("stable_poses")
    if not isinstance(poses_doc, list) or not poses_doc:
        raise fail("[[stable_poses]] is missing")
    poses = []
    for i, entry in enumerate(poses_doc):
        if not isinstance(entry, dict):
            raise fail(f"stable pose {i + 1} is not a table")

        def pose_fail(why: str, i: int = i) -> BadInput:
            return fail(f"stable pose {i + 1}: {why}")

        p = _number(entry, "probability", pose_fail)
        if not 0.0 <= p <= 1.0:
            raise pose_fail("probability must be in [0, 1]")
        T = _array(entry, "transform", (4, 4), pose_fail)
        R = T[:3, :3]
        if not np.allclose(R @ R.T, np.eye(3), atol=1e-6) or not np.allclose(T[3], [0, 0, 0, 1]):
            raise pose_fail("transform is not a rigid transform")
        poses.append(StablePose(T_table_obj=T, probability=p))
    description = doc.get("description", "")
    options = doc.get("options", {})
    model = ObjectModel(
        name=name,
        root=root,
        schema_version=SCHEMA_VERSION,
        units=units,
        mass=mass,
        center_of_mass=com,
        inertia=inertia,
        extents=extents,
        bounds=bounds,
        color=tuple(float(c) for c in color),  # type: ignore[arg-type]
        symmetry=label,
        symmetry_order=order,
        symmetry_source=symmetry_source,
        stable_poses=poses,
        source=dict(source),
        input_hash=input_hash,
        collision_mesh_file=names["collision_mesh"],
        convex_parts_file=names["convex_parts"],
        urdf_file=names["urdf"],
        sdf_file=names["sdf"],
        volume=volume,
        description=description if isinstance(description, str) else "",
        options=dict(options) if isinstance(options, dict) else {},
    )
    # reading the field now catches a truncated sdf.npz here, not in the middle of a run
    model._cache["sdf"] = _load_sdf(root, name, model.sdf_path)
    return model


def model_document(
    *,
    name: str,
    mass: float,
    volume: float,
    center_of_mass: np.ndarray,
    inertia: np.ndarray,
    bounds: np.ndarray,
    color: tuple[float, float, float, float],
    symmetry: str,
    symmetry_order: int,
    symmetry_source: str,
    stable_poses: list[tuple[np.ndarray, float]],
    source: dict,
    input_hash: str,
    description: str,
    options: dict,
    config: dict,
    files: dict,
) -> dict[str, Any]:
    """The content of model.toml as plain TOML-ready values."""

    def floats(a) -> list:
        return np.asarray(a, dtype=float).tolist()

    bounds = np.asarray(bounds, dtype=float)
    doc: dict[str, Any] = {
        "schema_version": SCHEMA_VERSION,
        "name": name,
        "units": "m",
        "description": description,
        "mass": float(mass),
        "volume": float(volume),
        "center_of_mass": floats(center_of_mass),
        "inertia": floats(inertia),
        "extents": floats(bounds[1] - bounds[0]),
        "bounds": floats(bounds),
        "color": floats(color),
        "symmetry": symmetry,
        "symmetry_order": int(symmetry_order),
        "symmetry_source": symmetry_source,
        "input_hash": input_hash,
        "source": source,
        "options": options,
        "config": config,
        "files": files,
        "stable_poses": [
            {"probability": float(p), "transform": floats(T)} for T, p in stable_poses
        ],
    }
    return doc
