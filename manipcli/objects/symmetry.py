"""Rotational symmetry about the object's vertical axis: parsing and detection.

An object has symmetry Cn when turning it by 2π/n about the vertical axis through its centre
of mass maps its surface onto itself, and C∞ ("Cinf", order 0) when any angle does (a
cylinder, a bottle). Detection turns points sampled on the surface and measures how far
they land from the surface.
"""

from __future__ import annotations

import re

import numpy as np
import trimesh

from manipcli.errors import BadInput
from manipcli.objects.sdf import SurfaceDistance
from manipcli.transforms import rot_z

MAX_ORDER = 99
DETECT_ORDERS = range(2, 13)
# Angles with no small rational relation to π: a shape that holds under all three is
# taken to be C∞ (a polygon with many sides deviates by less than the tolerance).
IRRATIONAL_ANGLES = (0.37, 1.1, 2.3)
_SAMPLES = 4000
# A rotation is a symmetry when 99 % of the turned points lie within the tolerance of the
# surface and none farther than _MAX_FACTOR times it: the percentile ignores noise on a
# scanned mesh, the maximum catches a thin handle (a few % of the surface).
_QUANTILE = 0.99
_MAX_FACTOR = 3.0

_PATTERN = re.compile(r"^c(\d{1,2}|inf|∞)$", re.IGNORECASE)


def parse_symmetry(text: str) -> tuple[str, int]:
    """Label and order of "C1".."C99" or "Cinf" (order 0); raises BadInput otherwise."""
    match = _PATTERN.match(str(text).strip())
    if match:
        body = match.group(1).lower()
        if body in ("inf", "∞"):
            return "Cinf", 0
        order = int(body)
        if 1 <= order <= MAX_ORDER:
            return f"C{order}", order
    raise BadInput(
        f"unknown symmetry '{text}'",
        f"use C1 (none), C2, ..., C{MAX_ORDER}, or Cinf (any rotation about the vertical axis)",
    )


def symmetry_label(order: int) -> str:
    """ "Cinf" for order 0, else "Cn"."""
    return "Cinf" if order == 0 else f"C{order}"


def sample_surface(mesh: trimesh.Trimesh, count: int, rng: np.random.Generator) -> np.ndarray:
    """(count, 3) float points drawn uniformly by area on the mesh's surface."""
    tri = np.asarray(mesh.triangles)
    area = np.asarray(mesh.area_faces)
    face = rng.choice(len(tri), size=count, p=area / area.sum())
    u, v = rng.random(count), rng.random(count)
    flip = u + v > 1.0
    u[flip], v[flip] = 1.0 - u[flip], 1.0 - v[flip]
    t = tri[face]
    return t[:, 0] + u[:, None] * (t[:, 1] - t[:, 0]) + v[:, None] * (t[:, 2] - t[:, 0])


def rotation_deviation(
    points: np.ndarray, distance: SurfaceDistance, angle: float, axis_xy: np.ndarray
) -> tuple[float, float]:
    """(quantile, max) distance to the surface of ``points`` (n, 3) turned by ±angle.

    The turn is about the vertical line through ``axis_xy`` (2,). Both directions count, so
    the measure is symmetric: a rotation that maps the surface into a part of itself fails.
    """
    centre = np.array([axis_xy[0], axis_xy[1], 0.0])
    worst_q, worst_max = 0.0, 0.0
    for a in (angle, -angle):
        turned = (points - centre) @ rot_z(a).T + centre
        d = distance(turned)
        worst_q = max(worst_q, float(np.quantile(d, _QUANTILE)))
        worst_max = max(worst_max, float(d.max()))
    return worst_q, worst_max


def detect_symmetry(
    mesh: trimesh.Trimesh,
    distance: SurfaceDistance,
    tolerance: float,
    rng: np.random.Generator,
    axis_xy: np.ndarray | None = None,
) -> tuple[str, int]:
    """The highest rotational symmetry about the vertical axis: ("Cn", n) or ("Cinf", 0).

    ``distance`` measures distances to ``mesh``; ``axis_xy`` (2,) is where the vertical axis
    crosses the table (default: the origin, the centre of mass in the object frame).
    ``tolerance`` is the surface deviation (m) under which a rotation counts.
    """
    axis = np.zeros(2) if axis_xy is None else np.asarray(axis_xy, dtype=float)
    points = sample_surface(mesh, _SAMPLES, rng)
    # a quick look with a few points rejects most angles of an asymmetric object cheaply
    probe = points[:400]

    def holds(angle: float) -> bool:
        q, m = rotation_deviation(probe, distance, angle, axis)
        if q > tolerance or m > _MAX_FACTOR * tolerance:
            return False
        q, m = rotation_deviation(points, distance, angle, axis)
        return q <= tolerance and m <= _MAX_FACTOR * tolerance

    def holds_order(order: int) -> bool:
        # Cn is a group: every multiple of 2π/n must hold, not only the first. A hexagonal
        # prism turned by 2π/7 or 2π/8 lands within the tolerance of its own surface; turned
        # by two or three of those steps it does not.
        return all(holds(2.0 * np.pi * k / order) for k in range(1, order // 2 + 1))

    if all(holds(a) for a in IRRATIONAL_ANGLES):
        return "Cinf", 0
    for order in sorted(DETECT_ORDERS, reverse=True):
        if holds_order(order):
            return symmetry_label(order), order
    return "C1", 1
