"""Mass properties, the object frame and the stable resting poses of a solid."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import trimesh

from manipcli.transforms import rot_z

#: at most this many resting poses are kept (most probable first)
MAX_STABLE_POSES = 8
# Poses less likely than this are dropped (numerical dust of the toppling graph).
MIN_POSE_PROBABILITY = 1e-3
# Two resting poses are the same when the object's downward directions differ by less than
# this angle (radians) after a symmetry rotation.
_SAME_POSE_ANGLE = 1e-2


@dataclass(frozen=True)
class MassProperties:
    """Uniform-density mass properties of a closed mesh, in the mesh's frame."""

    volume: float  # m³
    density: float  # kg/m³
    mass: float  # kg
    center_of_mass: np.ndarray  # (3,) float
    inertia: np.ndarray  # (3, 3) float, about the centre of mass, frame axes, kg m²


def mass_properties(
    mesh: trimesh.Trimesh, density: float, mass: float | None = None
) -> MassProperties:
    """Mass properties at ``density``, or at the density that gives ``mass`` when given."""
    volume = float(mesh.volume)
    if mass is not None:
        density = mass / volume
    props = trimesh.triangles.mass_properties(mesh.triangles, density=density)
    inertia = np.asarray(props.inertia, dtype=float)
    return MassProperties(
        volume=volume,
        density=float(density),
        mass=float(density * volume),
        center_of_mass=np.asarray(props.center_mass, dtype=float),
        inertia=(inertia + inertia.T) / 2.0,  # exactly symmetric
    )


def object_frame_offset(mesh: trimesh.Trimesh, center_of_mass: np.ndarray) -> np.ndarray:
    """(3,) float translation that puts the origin under the centre of mass, on the table.

    After ``mesh.apply_translation(offset)`` the centre of mass has x = y = 0 and the
    lowest vertex has z = 0 (the object stands as authored, z up).
    """
    return np.array([-center_of_mass[0], -center_of_mass[1], -float(mesh.bounds[0, 2])])


def _merge_by_symmetry(
    directions: np.ndarray, probs: np.ndarray, symmetry_order: int
) -> list[tuple[int, float]]:
    """Group resting directions that are one pose up to the object's own symmetry.

    directions: (m, 3) unit vectors, the table's downward normal in the object frame, and
    their probabilities (m,). Two directions are the same pose when a symmetry rotation
    about the object's z axis maps one onto the other (for C∞: same angle from z). Returns
    [(index of the most probable member, summed probability)].
    """
    if symmetry_order == 0:
        polar = np.arctan2(np.linalg.norm(directions[:, :2], axis=1), directions[:, 2])
    else:
        turns = np.stack(
            [rot_z(2.0 * np.pi * k / symmetry_order) for k in range(symmetry_order)]
        )  # (n, 3, 3)
    remaining = np.argsort(-probs, kind="stable")
    groups = []
    while len(remaining):
        i, rest = remaining[0], remaining
        if symmetry_order == 0:
            same = np.abs(polar[rest] - polar[i]) < _SAME_POSE_ANGLE
        else:
            turned = np.einsum("kab,b->ka", turns, directions[i])  # (n, 3)
            cos = directions[rest] @ turned.T  # (r, n)
            same = np.arccos(np.clip(cos.max(axis=1), -1.0, 1.0)) < _SAME_POSE_ANGLE
        same[0] = True
        groups.append((int(i), float(probs[rest[same]].sum())))
        remaining = rest[~same]
    return groups


def rest_transform(R: np.ndarray, vertices: np.ndarray, center_of_mass: np.ndarray) -> np.ndarray:
    """(4, 4) T_table_obj for orientation R: lowest point on z = 0, COM above the origin."""
    T = np.eye(4)
    T[:3, :3] = R
    rotated = vertices @ R.T
    com = R @ center_of_mass
    T[:3, 3] = [-com[0], -com[1], -rotated[:, 2].min()]
    return T


def _face_neighbours(faces: np.ndarray) -> np.ndarray:
    """(f, 3) int: the face across the edge opposite each vertex of a closed mesh."""
    f = len(faces)
    # edge k of face i is opposite vertex k
    edges = np.stack([faces[:, [1, 2]], faces[:, [2, 0]], faces[:, [0, 1]]], axis=1).reshape(-1, 2)
    edges = np.sort(edges, axis=1)
    order = np.lexsort((edges[:, 1], edges[:, 0]))
    # a closed 2-manifold has every edge exactly twice: sorted, the pairs are adjacent
    a, b = order[0::2], order[1::2]
    owner = np.repeat(np.arange(f), 3)
    neighbours = np.empty(3 * f, dtype=np.int64)
    neighbours[a] = owner[b]
    neighbours[b] = owner[a]
    return neighbours.reshape(f, 3)


def _rest_rotation(normal: np.ndarray) -> np.ndarray:
    """(3, 3) rotation that turns the outward ``normal`` (3,) of a face to point down."""
    z = -normal / np.linalg.norm(normal)
    x = np.array([-z[1], z[0], 0.0])
    x = np.array([1.0, 0.0, 0.0]) if np.linalg.norm(x) < 1e-12 else x / np.linalg.norm(x)
    y = np.cross(z, x)
    return np.array([x, y / np.linalg.norm(y), z])


def topple_probabilities(hull: trimesh.Trimesh, center_of_mass: np.ndarray) -> np.ndarray:
    """(f,) float: the probability that a random drop ends resting on each hull face.

    The quasi-static model of Goldberg et al. ("Part pose statistics", 1999), as in
    ``trimesh.poses.compute_stable_poses``, vectorised: the object first touches face i
    with the probability of the solid angle it subtends from the centre of mass; a face
    whose plane does not hold the centre of mass's projection topples across the edge the
    projection lies farthest beyond (its most negative barycentric coordinate), which
    always lowers the centre of mass, so the toppling graph has no cycles. The probability
    of a face is that of every face that topples into it.
    """
    tri = np.asarray(hull.triangles) - center_of_mass  # (f, 3, 3), from the COM
    a, b, c = tri[:, 0], tri[:, 1], tri[:, 2]
    la, lb, lc = (np.linalg.norm(v, axis=1) for v in (a, b, c))
    # solid angle of a triangle (Van Oosterom & Strackee)
    numer = np.abs(np.einsum("ij,ij->i", a, np.cross(b, c)))
    denom = (
        la * lb * lc
        + np.einsum("ij,ij->i", a, b) * lc
        + np.einsum("ij,ij->i", a, c) * lb
        + np.einsum("ij,ij->i", b, c) * la
    )
    static = 2.0 * np.arctan2(numer, denom) / (4.0 * np.pi)
    normals = np.asarray(hull.face_normals)
    projected = -np.einsum("ij,ij->i", normals, -a)[:, None] * normals  # COM onto each plane
    bary = trimesh.triangles.points_to_barycentric(tri, projected)
    worst = np.argmin(bary, axis=1)
    stable = bary[np.arange(len(tri)), worst] >= -1e-9  # on an edge counts as stable
    succ = np.where(
        stable,
        np.arange(len(tri)),
        _face_neighbours(np.asarray(hull.faces))[np.arange(len(tri)), worst],
    )
    for _ in range(64):  # pointer jumping: each pass doubles the path followed
        nxt = succ[succ]
        if np.array_equal(nxt, succ):
            break
        succ = nxt
    return np.bincount(succ, weights=static, minlength=len(tri))


def stable_poses(
    mesh: trimesh.Trimesh,
    center_of_mass: np.ndarray,
    symmetry_order: int = 1,
    max_poses: int = MAX_STABLE_POSES,
) -> list[tuple[np.ndarray, float]]:
    """Resting poses on a table and their probabilities, most probable first.

    Returns [(T_table_obj (4, 4), probability)]: the object frame's pose when it rests on
    the plane z = 0, centre of mass above the table origin. Probabilities follow
    ``topple_probabilities``; the triangles of one hull facet are one pose, poses that differ
    only by the object's own symmetry about its vertical axis are merged, at most
    ``max_poses`` are kept and they are renormalised to sum to 1.
    """
    hull = mesh.convex_hull
    probs = topple_probabilities(hull, center_of_mass)
    normals = np.asarray(hull.face_normals)
    resting = np.nonzero(probs > 0)[0]
    groups = _merge_by_symmetry(normals[resting], probs[resting], symmetry_order)
    groups.sort(key=lambda g: -g[1])
    kept = [g for g in groups if g[1] >= MIN_POSE_PROBABILITY][:max_poses] or groups[:1]
    total = sum(g[1] for g in kept)
    vertices = np.asarray(hull.vertices)
    return [
        (rest_transform(_rest_rotation(normals[resting[i]]), vertices, center_of_mass), p / total)
        for i, p in kept
    ]
