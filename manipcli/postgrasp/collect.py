"""Geometry of data collection: the in-hand state x, perturbations, state-parameterised poses.

Pure numpy (the simulated trials that use these live in ``manipcli.sim.postgrasp``).

The in-hand state (paper, section 1: "the polar coordinates x = (r, θ) of its axis").
The object's axis is the line through its centre of mass along its principal axis of
least inertia (a marker's length). In the hand frame (origin at the palm face centre,
+z the approach, fingers closing along ±y) the axis is projected along z onto the palm
plane z = 0, giving a line with direction u and a point c:

- θ = atan2(u_y, u_x), wrapped to [-π/2, π/2) (a line has no direction: θ and θ + π are
  the same line);
- r = c · n(θ) with n(θ) = (-sin θ, cos θ): the signed distance of the line from the palm
  centre (the point where the hand's centre line, its approach axis, meets the palm).

So (r, θ) and (-r, θ + π) are the same line, the state space is a Möbius strip, and
``manipcli.postgrasp.state.canonical`` / ``difference`` (topology "mobius") are the
matching wrap and difference. Extras recorded with x (not part of the state): ``s``, the
signed position along u of the object's centre of mass relative to the foot of the
perpendicular from the palm centre; ``height``, the axis' distance from the palm plane at
that point (m); ``tilt``, the axis' angle out of the palm plane (rad).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from manipcli.postgrasp.state import canonical, difference

STATE_NAMES = ("r", "theta")
THETA_PERIOD = math.pi


@dataclass(frozen=True)
class ObjectAxis:
    """An object's axis in its own frame: ``point`` (3,) on it (the centre of mass),
    unit ``direction`` (3,), and the object's extent along it (``lo`` < 0 < ``hi``, m,
    measured from ``point``) and across it (``radius``, m)."""

    point: tuple[float, float, float]
    direction: tuple[float, float, float]
    lo: float
    hi: float
    radius: float

    @property
    def half_length(self) -> float:
        return 0.5 * (self.hi - self.lo)


def object_axis(
    center_of_mass: np.ndarray, inertia: np.ndarray, vertices: np.ndarray
) -> ObjectAxis:
    """The axis of least inertia through the centre of mass, and the extents of ``vertices``.

    center_of_mass : (3,) float; inertia : (3, 3) float about the COM; vertices : (m, 3).
    The direction is the eigenvector with the smallest eigenvalue, signed so that its
    largest component is positive (a deterministic choice).
    """
    com = np.asarray(center_of_mass, dtype=float)
    w, v = np.linalg.eigh(np.asarray(inertia, dtype=float))
    d = v[:, int(np.argmin(w))]
    if d[int(np.argmax(np.abs(d)))] < 0:
        d = -d
    rel = np.asarray(vertices, dtype=float) - com
    along = rel @ d
    across = np.linalg.norm(rel - np.outer(along, d), axis=1)
    return ObjectAxis(
        point=tuple(float(c) for c in com),
        direction=tuple(float(c) for c in d),
        lo=float(along.min()),
        hi=float(along.max()),
        radius=float(np.percentile(across, 99)),
    )


def line_state(c: np.ndarray, u: np.ndarray) -> np.ndarray:
    """(2,) canonical (r, θ) of the planar line through ``c`` (2,) along ``u`` (2,)."""
    theta = math.atan2(float(u[1]), float(u[0]))
    n = np.array([-math.sin(theta), math.cos(theta)])
    return canonical(np.array([float(np.dot(c, n)), theta]))


def in_hand_state(T_hand_obj: np.ndarray, axis: ObjectAxis) -> dict[str, float | list[float]]:
    """The state x = (r, θ) of the object at ``T_hand_obj`` (4, 4) and the extras.

    Returns ``{"x": [r, θ], "s": m, "height": m, "tilt": rad}`` (see the module docstring).
    """
    T = np.asarray(T_hand_obj, dtype=float)
    p = T[:3, :3] @ np.asarray(axis.point) + T[:3, 3]
    d = T[:3, :3] @ np.asarray(axis.direction)
    planar = d[:2]
    norm = float(np.linalg.norm(planar))
    if norm < 1e-9:  # the axis along the approach: any θ; keep the record finite
        planar, norm = np.array([1.0, 0.0]), 1.0
    u2 = planar / norm
    x = line_state(p[:2], u2)
    r, theta = float(x[0]), float(x[1])
    u = np.array([math.cos(theta), math.sin(theta)])
    s = float(np.dot(p[:2], u))  # the foot of the perpendicular is orthogonal to u
    # the axis point that projects onto the foot: p + t d with t = -(p_xy . d_xy) / |d_xy|²
    t_foot = -float(np.dot(p[:2], d[:2])) / max(norm * norm, 1e-18)
    height = float(p[2] + t_foot * d[2])
    return {
        "x": [r, theta],
        "s": s,
        "height": height,
        "tilt": float(math.asin(min(1.0, abs(float(d[2]))))),
    }


def perturb(
    x: np.ndarray, half_range: tuple[float, float], rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray]:
    """p = x + ε with ε uniform in [-Δr, Δr] × [-Δθ, Δθ]; returns (canonical p, ε).

    The recorded ε is ``difference(p, x)``, equal to the drawn one when Δθ < π/2.
    """
    dr, dth = half_range
    eps = np.array([rng.uniform(-dr, dr), rng.uniform(-dth, dth)])
    p = canonical(np.asarray(x, dtype=float) + eps)
    return p, difference(p, np.asarray(x, dtype=float))


def T_world_hand_for_axis(
    p: np.ndarray,
    axis_height: float,
    target: np.ndarray,
    approach: np.ndarray = (1.0, 0.0, 0.0),
) -> np.ndarray:
    """(4, 4) hand pose that makes the line p = (r, θ) vertical, pointing down along +u(θ),
    its foot point (at ``axis_height`` above the palm) at ``target`` (3,), the hand's
    approach axis along the horizontal ``approach`` (3,).

    This is the state-parameterised action's geometry: if the object's axis is where p
    says, it ends up vertical through ``target``.
    """
    r, theta = float(p[0]), float(p[1])
    u = np.array([math.cos(theta), math.sin(theta), 0.0])
    n = np.array([-math.sin(theta), math.cos(theta), 0.0])
    zh = np.array([0.0, 0.0, 1.0])
    c = r * n + axis_height * zh  # the foot point in the hand frame
    a = np.asarray(approach, dtype=float)
    a = a / np.linalg.norm(a)
    down = np.array([0.0, 0.0, -1.0])
    M_w = np.column_stack([down, np.cross(a, down), a])  # images of u, n, z_hand
    M_h = np.column_stack([u, n, zh])
    R = M_w @ M_h.T
    T = np.eye(4)
    T[:3, :3] = R
    T[:3, 3] = np.asarray(target, dtype=float) - R @ c
    return T


def parse_perturb(text: str) -> tuple[float, float]:
    """``"0.01,0.2"`` → (Δr m, Δθ rad); ``ValueError`` with the reason otherwise."""
    parts = [t.strip() for t in text.split(",")]
    if len(parts) != 2:
        raise ValueError("needs two numbers Δr,Δθ")
    try:
        dr, dth = float(parts[0]), float(parts[1])
    except ValueError:
        raise ValueError("Δr and Δθ must be numbers") from None
    if not (math.isfinite(dr) and math.isfinite(dth)) or dr < 0 or dth < 0:
        raise ValueError("Δr and Δθ must be finite and non-negative")
    if dth >= math.pi / 2:
        raise ValueError("Δθ must be below π/2 (θ has period π)")
    return dr, dth
