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


def mass_properties(mesh: trimesh.Trimesh, density: float, mass: float | None = None) -> MassProperties:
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


def _same_rest(d1: np.ndarray, d2: np.ndarray, symmetry_order: int) -> bool:
    """Whether two downward directions (object frame) are one pose up to the symmetry."""
    if symmetry_order == 0:  # any turn about z: compare height and horizontal length
        a1 = np.arctan2(np.linalg.norm(d1[:2]), d1[2])
        a2 = np.arctan2(np.linalg.norm(d2[:2]), d2[2])
        return abs(a1 - a2) < _SAME_POSE_ANGLE
    for k in range(symmetry_order):
        turned = rot_z(2.0 * np.pi * k / symmetry_order) @ d1
        if np.arccos(np.clip(turned @ d2, -1.0, 1.0)) < _SAME_POSE_ANGLE:
            return True
    return False


def rest_transform(R: np.ndarray, vertices: np.ndarray, center_of_mass: np.ndarray) -> np.ndarray:
    """(4, 4) T_table_obj for orientation R: lowest point on z = 0, COM above the origin."""
    T = np.eye(4)
    T[:3, :3] = R
    rotated = vertices @ R.T
    com = R @ center_of_mass
    T[:3, 3] = [-com[0], -com[1], -rotated[:, 2].min()]
    return T


def stable_poses(
    mesh: trimesh.Trimesh,
    center_of_mass: np.ndarray,
    symmetry_order: int = 1,
    max_poses: int = MAX_STABLE_POSES,
) -> list[tuple[np.ndarray, float]]:
    """Resting poses on a table and their probabilities, most probable first.

    Returns [(T_table_obj (4, 4), probability)]: the object frame's pose when it rests on
    the plane z = 0, centre of mass above the table origin. Probabilities are those of a
    random drop under the quasi-static toppling model (trimesh.poses, deterministic here:
    no centre-of-mass noise); poses that differ only by the object's own symmetry about its
    vertical axis are merged, and the kept poses are renormalised to sum to 1.
    """
    transforms, probs = trimesh.poses.compute_stable_poses(
        mesh, center_mass=center_of_mass, sigma=0.0, n_samples=1, threshold=0.0, seed=0
    )
    vertices = np.asarray(mesh.convex_hull.vertices)
    merged: list[list] = []  # [R, down direction, probability]
    for T, p in zip(transforms, probs, strict=True):
        R = np.asarray(T[:3, :3], dtype=float)
        down = R.T @ np.array([0.0, 0.0, -1.0])  # the table's normal, seen from the object
        for entry in merged:
            if _same_rest(down, entry[1], symmetry_order):
                entry[2] += float(p)
                break
        else:
            merged.append([R, down, float(p)])
    merged.sort(key=lambda e: -e[2])
    kept = [e for e in merged if e[2] >= MIN_POSE_PROBABILITY][:max_poses] or merged[:1]
    total = sum(e[2] for e in kept)
    return [(rest_transform(e[0], vertices, center_of_mass), e[2] / total) for e in kept]
