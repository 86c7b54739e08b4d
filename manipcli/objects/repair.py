"""Turn a triangle soup into a watertight solid, or say exactly why it cannot be done.

What is repaired: duplicate vertices (STL files store every triangle on its own),
degenerate and duplicate faces, inconsistent winding, inside-out bodies, and small holes
(a few missing triangles). Several bodies are kept when each one is closed; overlapping
bodies are merged into one solid with a boolean union (manifold3d). What is refused: large
holes, edges shared by more than two faces, surfaces that cannot be oriented, zero volume.
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import trimesh

from manipcli.errors import BadInput

# A hole is filled when its boundary has at most this many edges...
MAX_HOLE_EDGES = 32
# ... and its area is at most this fraction of the mesh's surface area.
MAX_HOLE_AREA_FRACTION = 0.05
# Bodies with less than this fraction of the total volume are slivers left by the file.
MIN_BODY_VOLUME_FRACTION = 1e-6

_FIX = "close the mesh in a modelling tool (e.g. Blender's 3D-Print Toolbox) and export it again"


def _boundary_loops(faces: np.ndarray) -> list[list[int]]:
    """Closed loops of the directed edges that have no opposite edge.

    faces: (f, 3) int with consistent winding. Each loop is a list of vertex indices
    (v0, v1, ..., vk) meaning edges v0->v1, ..., vk->v0, as they run in the faces.
    """
    edges = np.concatenate([faces[:, [0, 1]], faces[:, [1, 2]], faces[:, [2, 0]]])
    present = set(map(tuple, edges.tolist()))
    boundary = [(a, b) for a, b in edges.tolist() if (b, a) not in present]
    outgoing: dict[int, list[int]] = defaultdict(list)
    for a, b in boundary:
        outgoing[a].append(b)
    loops = []
    for start in list(outgoing):
        while outgoing[start]:
            loop = [start]
            v = outgoing[start].pop()
            while v != start:
                if not outgoing[v]:  # an open chain: winding is inconsistent near here
                    break
                loop.append(v)
                v = outgoing[v].pop()
            loops.append(loop)
    return loops


def _fill_small_holes(mesh: trimesh.Trimesh) -> tuple[trimesh.Trimesh, int, list[list[int]]]:
    """Fill each small boundary loop with a fan around its centroid.

    A new vertex at the loop's centroid, not a fan from one of the loop's vertices, keeps
    non-convex loops from folding over. Returns the mesh, the number of holes filled and the
    loops that were too large.
    """
    loops = _boundary_loops(np.asarray(mesh.faces))
    if not loops:
        return mesh, 0, []
    vertices = np.asarray(mesh.vertices)
    total_area = float(mesh.area)
    new_vertices, new_faces, too_large = [], [], []
    next_index = len(vertices)
    for loop in loops:
        ring = vertices[loop]
        centre = ring.mean(axis=0)
        # fan triangles (b, a, centre) for each boundary edge a->b: the new face runs the
        # edge in the opposite direction, so the winding matches the rest of the mesh
        a, b = ring, np.roll(ring, -1, axis=0)
        area = 0.5 * np.linalg.norm(np.cross(a - centre, b - centre), axis=1).sum()
        if len(loop) > MAX_HOLE_EDGES or area > MAX_HOLE_AREA_FRACTION * total_area:
            too_large.append(loop)
            continue
        for i, va in enumerate(loop):
            vb = loop[(i + 1) % len(loop)]
            new_faces.append([vb, va, next_index])
        new_vertices.append(centre)
        next_index += 1
    if not new_faces:
        return mesh, 0, too_large
    filled = trimesh.Trimesh(
        np.vstack([vertices, np.array(new_vertices)]),
        np.vstack([np.asarray(mesh.faces), np.array(new_faces)]),
        process=False,
    )
    return filled, len(new_vertices), too_large


def _clean(mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    """Merge coincident vertices, drop degenerate and duplicate faces."""
    mesh = trimesh.Trimesh(mesh.vertices, mesh.faces, process=False)
    mesh.merge_vertices(merge_tex=True, merge_norm=True)
    mesh.update_faces(mesh.nondegenerate_faces())
    mesh.update_faces(mesh.unique_faces())
    mesh.remove_unreferenced_vertices()
    return mesh


def repair_mesh(mesh: trimesh.Trimesh, label: str = "mesh") -> tuple[trimesh.Trimesh, list[str]]:
    """A watertight, outward-oriented copy of ``mesh``, and notes on what was repaired.

    ``label`` names the input in error messages. Raises ``BadInput`` when the mesh cannot be
    made watertight (with the reason), has NaN vertices or encloses no volume.
    """
    vertices = np.asarray(mesh.vertices, dtype=float)
    faces = np.asarray(mesh.faces)
    if len(faces) == 0:
        raise BadInput(f"{label} contains no triangles", "export the mesh with its faces")
    bad = ~np.isfinite(vertices).all(axis=1)
    if bad.any():
        raise BadInput(
            f"{label} has {int(bad.sum())} vertices with NaN or infinite coordinates",
            "fix or export the mesh again",
        )
    notes: list[str] = []
    n_faces = len(faces)
    mesh = _clean(mesh)
    if len(mesh.faces) == 0:
        raise BadInput(f"{label} has only degenerate triangles (no area)", _FIX)
    extents = np.asarray(mesh.extents)
    if extents.min() <= 1e-6 * extents.max():
        raise BadInput(f"{label} is flat (zero thickness), so it encloses no volume", _FIX)
    if len(mesh.faces) < n_faces:
        notes.append(f"removed {n_faces - len(mesh.faces)} degenerate or duplicate triangles")

    _, edge_count = np.unique(mesh.edges_sorted, axis=0, return_counts=True)
    nonmanifold = int((edge_count > 2).sum())
    if nonmanifold:
        raise BadInput(
            f"{label} is not watertight: {nonmanifold} edges are shared by more than two "
            "triangles (non-manifold)",
            _FIX,
        )

    bodies = mesh.split(only_watertight=False, repair=False)
    kept: list[trimesh.Trimesh] = []
    holes_filled = 0
    for body in bodies:
        body = trimesh.Trimesh(body.vertices, body.faces, process=False)
        trimesh.repair.fix_winding(body)
        if not body.is_winding_consistent:
            raise BadInput(
                f"{label} has inconsistent winding: its surface cannot be oriented "
                "(a twisted, Möbius-like strip or faces glued back to back)",
                _FIX,
            )
        if not body.is_watertight:
            body, filled, too_large = _fill_small_holes(body)
            holes_filled += filled
            if too_large:
                edges = sum(len(loop) for loop in too_large)
                raise BadInput(
                    f"{label} is not watertight: {len(too_large)} hole(s) with {edges} open "
                    "edges are too large to fill",
                    _FIX,
                )
            if not body.is_watertight:
                raise BadInput(f"{label} is not watertight and its holes could not be closed", _FIX)
        if body.volume < 0:
            body.invert()
        kept.append(body)
    if holes_filled:
        notes.append(f"filled {holes_filled} small hole(s)")

    total = sum(b.volume for b in kept)
    scale = float(np.max(mesh.extents))
    if total <= 1e-9 * scale**3:
        raise BadInput(f"{label} encloses no volume (it is flat or degenerate)", _FIX)
    solids = [b for b in kept if b.volume > MIN_BODY_VOLUME_FRACTION * total]
    if len(solids) < len(kept):
        notes.append(f"dropped {len(kept) - len(solids)} bodies without volume")
    if len(solids) == 1:
        return solids[0], notes
    # overlapping bodies would count their shared volume twice in the mass properties
    merged = trimesh.boolean.union(solids, engine="manifold")
    if not merged.is_watertight or merged.volume <= 0:
        raise BadInput(
            f"{label}: its {len(solids)} bodies could not be merged into one solid", _FIX
        )
    merged = trimesh.Trimesh(merged.vertices, merged.faces, process=False)
    remaining = len(merged.split(only_watertight=False, repair=False))
    if remaining == len(solids):
        notes.append(f"kept {len(solids)} separate bodies as one object")
    else:
        notes.append(f"merged {len(solids)} overlapping bodies into {remaining} solid(s)")
    return merged, notes
