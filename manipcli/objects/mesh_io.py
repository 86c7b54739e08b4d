"""Reading mesh files (OBJ, STL, PLY, GLB) and writing the OBJ files of a model."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import trimesh

from manipcli.errors import BadInput

#: file suffix -> trimesh file type
MESH_FORMATS = {".obj": "obj", ".stl": "stl", ".ply": "ply", ".glb": "glb"}

# glTF is +Y up by specification; manip's object frame is +Z up.
T_ZUP_YUP = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, -1.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)


def _scene_to_mesh(scene: trimesh.Scene) -> trimesh.Trimesh | None:
    """Every triangle mesh of a scene, with its node transforms applied, as one mesh."""
    parts = []
    for node in scene.graph.nodes_geometry:
        T, name = scene.graph[node]
        geom = scene.geometry.get(name)
        if isinstance(geom, trimesh.Trimesh) and len(geom.faces):
            part = trimesh.Trimesh(geom.vertices, geom.faces, process=False)
            part.apply_transform(T)
            parts.append(part)
    if not parts:
        return None
    return trimesh.util.concatenate(parts)


def read_mesh_file(path: Path) -> tuple[trimesh.Trimesh, bytes, list[str]]:
    """Load a mesh file as authored (no repair): the mesh, the file's bytes and notes.

    Raises ``BadInput`` for a missing, empty, unreadable or unsupported file, or one with
    no triangles. GLB files are turned from glTF's +Y up into +Z up.
    """
    path = Path(path)
    fmt = MESH_FORMATS.get(path.suffix.lower())
    if fmt is None:
        raise BadInput(
            f"mesh file {path} has an unsupported type '{path.suffix or '(none)'}'",
            "use an OBJ, STL, PLY or GLB file",
        )
    if not path.is_file():
        what = "is a folder" if path.is_dir() else "does not exist"
        raise BadInput(f"mesh file {path} {what}", "check the path given to --mesh")
    data = path.read_bytes()
    if not data.strip():
        raise BadInput(f"mesh file {path} is empty", "export the mesh again")
    try:
        loaded = trimesh.load(str(path), file_type=fmt, process=False)
    except Exception as exc:  # trimesh's parsers raise anything from KeyError to struct.error
        detail = str(exc).splitlines()[0][:80] if str(exc) else type(exc).__name__
        raise BadInput(
            f"mesh file {path} is not a readable {fmt.upper()} file ({detail})",
            "check that the file is a mesh and export it again",
        ) from None
    notes: list[str] = []
    if isinstance(loaded, trimesh.Scene):
        mesh = _scene_to_mesh(loaded)
    elif isinstance(loaded, trimesh.Trimesh):
        mesh = loaded
    else:
        mesh = None
    if mesh is None or len(mesh.faces) == 0:
        raise BadInput(
            f"mesh file {path} contains no triangles",
            f"check that it is a valid {fmt.upper()} file of triangles (not a point cloud or "
            "lines) and export it again",
        )
    if fmt == "glb":
        mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
        mesh.apply_transform(T_ZUP_YUP)
        notes.append("turned the GLB's +Y-up axes (glTF convention) into manip's +Z up")
    return mesh, data, notes


def _fmt(rows: np.ndarray, prefix: str, pattern: str) -> str:
    return "".join(prefix + (pattern % tuple(r)) + "\n" for r in rows.tolist())


def write_obj(path: Path, mesh: trimesh.Trimesh) -> None:
    """Write a mesh as a plain OBJ (vertices and faces only, order kept)."""
    write_obj_groups(path, [mesh], names=None)


def write_obj_groups(path: Path, meshes: list[trimesh.Trimesh], names: list[str] | None) -> None:
    """Write meshes into one OBJ, each in its own ``o`` group when ``names`` is given.

    pybullet loads the groups of an OBJ collision mesh as the convex children of a
    compound shape, which is how the convex decomposition reaches the simulator.
    """
    chunks = []
    offset = 1
    for i, mesh in enumerate(meshes):
        if names is not None:
            chunks.append(f"o {names[i]}\n")
        chunks.append(_fmt(np.asarray(mesh.vertices, dtype=float), "v ", "%.9g %.9g %.9g"))
        chunks.append(_fmt(np.asarray(mesh.faces, dtype=np.int64) + offset, "f ", "%d %d %d"))
        offset += len(mesh.vertices)
    Path(path).write_text("".join(chunks))


def _parse_obj(path: Path) -> tuple[np.ndarray, list[np.ndarray]]:
    """Vertices (n, 3) and, per ``o`` group, faces (m, 3) 0-based of an OBJ written by
    ``write_obj_groups`` (empty groups dropped); ValueError as ``read_obj`` says."""
    vertices: list[list[str]] = []
    groups: list[list[list[str]]] = [[]]
    for line in Path(path).read_text().splitlines():
        if line.startswith("o ") and groups[-1]:
            groups.append([])
        elif line.startswith("v "):
            vertices.append(line[2:].split())
        elif line.startswith("f "):
            groups[-1].append([item.split("/")[0] for item in line[2:].split()])
    try:
        v = np.array(vertices, dtype=float).reshape(-1, 3)
        faces = [np.array(g, dtype=np.int64).reshape(-1, 3) - 1 for g in groups]
    except ValueError as exc:
        raise ValueError(f"malformed vertex or face line ({exc})") from None
    every = np.concatenate(faces)
    if len(every) == 0:
        raise ValueError("no triangles")
    if every.min() < 0 or every.max() >= len(v):
        raise ValueError("face indices out of range")
    if not np.isfinite(v).all():
        raise ValueError("vertices with NaN or infinity")
    return v, [f for f in faces if len(f)]


def read_obj_groups(path: Path) -> list[trimesh.Trimesh]:
    """The ``o`` groups of an OBJ written by ``write_obj_groups``, one mesh each (a file
    without groups is one mesh). Raises ValueError on a malformed file."""
    v, faces = _parse_obj(path)
    out = []
    for f in faces:
        used = np.unique(f)
        remap = np.full(len(v), -1, dtype=np.int64)
        remap[used] = np.arange(len(used))
        out.append(trimesh.Trimesh(v[used], remap[f], process=False))
    return out


def read_obj(path: Path) -> trimesh.Trimesh:
    """Read an OBJ written by ``write_obj`` (every group into one mesh, vertex order kept).

    Raises ValueError when the file is not such an OBJ (truncated, indices out of range).
    """
    v, faces = _parse_obj(path)
    return trimesh.Trimesh(v, np.concatenate(faces), process=False)
