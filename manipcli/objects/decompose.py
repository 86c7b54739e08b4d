"""Convex decomposition of a solid for the simulator's collision shapes."""

from __future__ import annotations

import trimesh

# A solid this close to its convex hull is its hull (a box, a can): no decomposition.
CONVEX_VOLUME_RATIO = 0.99
# V-HACD voxel count. On a drill-like solid (16 hulls) 50 000 takes ~1.5 s with hulls
# within ~4 mm of the surface (95th percentile); the default 400 000 takes ~5 s for ~3 mm.
VHACD_RESOLUTION = 50_000
VHACD_MAX_VERTICES = 64


def convex_parts(
    mesh: trimesh.Trimesh,
    max_hulls: int,
    exact_parts: list[trimesh.Trimesh] | None = None,
) -> tuple[list[trimesh.Trimesh], list[str]]:
    """Convex hulls whose union approximates ``mesh``, at most ``max_hulls``; and notes.

    ``exact_parts``: convex solids whose union is exactly ``mesh`` (the parts of a
    composite made of unions only); they are used as they are when there are few enough.
    A nearly convex solid gives its own hull. Otherwise V-HACD decomposes the mesh; if it
    fails, the single convex hull is used and a note says so.
    """
    hull = mesh.convex_hull
    if max_hulls == 1 or mesh.volume >= CONVEX_VOLUME_RATIO * hull.volume:
        return [hull], []
    if exact_parts and len(exact_parts) <= max_hulls:
        return [p.convex_hull for p in exact_parts], []
    try:
        raw = trimesh.decomposition.convex_decomposition(
            mesh,
            maxConvexHulls=int(max_hulls),
            resolution=VHACD_RESOLUTION,
            maxNumVerticesPerCH=VHACD_MAX_VERTICES,
        )
    except Exception as exc:  # vhacdx is a C++ extension: report, fall back to the hull
        return [hull], [f"convex decomposition failed ({exc}); using the convex hull"]
    parts = []
    for piece in raw if isinstance(raw, list) else [raw]:
        if isinstance(piece, dict):
            piece = trimesh.Trimesh(**piece, process=True)
        if len(piece.vertices) < 4:
            continue
        try:
            part = piece.convex_hull
        except Exception:  # coplanar points (qhull): a flat sliver adds nothing
            continue
        if part.volume > 1e-9 * hull.volume:
            parts.append(part)
    if not parts:
        return [hull], ["convex decomposition gave no parts; using the convex hull"]
    return parts, []
