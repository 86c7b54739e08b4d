"""The in-hand state x = (r, θ) of a marker and the topology of its space.

A marker is a line in the hand's plane: r (m) is the signed distance of its axis from
the hand's centre, θ (rad) the axis' angle, wrapped to [-π/2, π/2) (period π). Two
topologies are supported:

- ``"mobius"`` (default): r is signed along the axis' normal n(θ), so turning the line
  by π flips that normal and (r, θ) is the same line as (-r, θ + π). Crossing the θ
  wrap negates r: the state space is a Möbius strip. This is the paper's picture
  (Fig. 5: "θ ∈ [0, π] ... allowed the distance r to take on negative values").
- ``"cylinder"``: (r, θ) and (r, θ + π) are the same state (r signed by a fixed hand
  axis); crossing the wrap leaves r alone.

Functions here take (n, 2) float arrays of states and never look at anything else.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np

Topology = Literal["mobius", "cylinder"]
TOPOLOGIES = ("mobius", "cylinder")
THETA_PERIOD = math.pi
THETA_LO = -math.pi / 2


def check_topology(topology: str) -> str:
    if topology not in TOPOLOGIES:
        raise ValueError(f"topology must be one of {TOPOLOGIES}, not {topology!r}")
    return topology


def canonical(x: np.ndarray, topology: Topology = "mobius") -> np.ndarray:
    """States with θ wrapped into [-π/2, π/2) (r negated per wrap on a Möbius strip).

    x : (..., 2) float (r, θ), θ anywhere → (..., 2) float
    """
    x = np.asarray(x, dtype=float)
    k = np.floor((x[..., 1] - THETA_LO) / THETA_PERIOD)
    theta = x[..., 1] - k * THETA_PERIOD
    # floating point can land exactly on the open end
    theta = np.where(theta >= THETA_LO + THETA_PERIOD, theta - THETA_PERIOD, theta)
    r = x[..., 0]
    if check_topology(topology) == "mobius":
        r = np.where(np.mod(k, 2) == 1, -r, r)
    return np.stack([r, theta], axis=-1)


def images(x: np.ndarray, shifts: int, topology: Topology = "mobius") -> np.ndarray:
    """The copies of states x under θ → θ + kπ for k = -shifts..shifts.

    x : (n, 2) float → ((2 shifts + 1) n, 2) float, k = 0 first.
    """
    x = np.asarray(x, dtype=float)
    out = [x]
    for k in range(1, shifts + 1):
        for sign in (1, -1):
            shifted = x.copy()
            shifted[:, 1] += sign * k * THETA_PERIOD
            if topology == "mobius" and k % 2 == 1:
                shifted[:, 0] = -shifted[:, 0]
            out.append(shifted)
    return np.concatenate(out, axis=0)


def features(x: np.ndarray, topology: Topology = "mobius") -> np.ndarray:
    """A smooth embedding of the state space in which every function of x is invariant.

    Möbius: (r cos θ, r sin θ, cos 2θ, sin 2θ), the foot of the perpendicular from the
    hand's centre to the line and the doubled axis angle, invariant under
    (r, θ) → (-r, θ + π). Cylinder: (r, cos 2θ, sin 2θ). Euclidean distances there are
    chord distances, so an RBF kernel on them is a valid kernel on the quotient space.

    x : (n, 2) float → (n, 4) or (n, 3) float
    """
    x = np.asarray(x, dtype=float)
    r, t = x[:, 0], x[:, 1]
    if check_topology(topology) == "mobius":
        return np.stack([r * np.cos(t), r * np.sin(t), np.cos(2 * t), np.sin(2 * t)], axis=1)
    return np.stack([r, np.cos(2 * t), np.sin(2 * t)], axis=1)


def difference(p: np.ndarray, x: np.ndarray, topology: Topology = "mobius") -> np.ndarray:
    """ε = p - x on the covering space: θ difference wrapped to [-π/2, π/2).

    When that wrap is an odd multiple of π on a Möbius strip, p is first replaced by its
    other representation (-r, θ ± π), so ε is the same whichever representation p has.

    p, x : (n, 2) float → (n, 2) float
    """
    p = np.asarray(p, dtype=float)
    x = np.asarray(x, dtype=float)
    dt = p[..., 1] - x[..., 1]
    k = np.round(dt / THETA_PERIOD)
    pr = p[..., 0]
    if check_topology(topology) == "mobius":
        pr = np.where(np.mod(k, 2) == 1, -pr, pr)
    return np.stack([pr - x[..., 0], dt - k * THETA_PERIOD], axis=-1)
