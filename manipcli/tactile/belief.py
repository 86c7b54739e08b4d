"""The belief state over the object's planar pose, its update (Eq. 1) and the goal risk.

The belief (paper, section 4.2) is a multinomial over a grid of planar offsets around an
initial estimate ``origin`` = (x0, y0, θ0) in the world: cell c stands for the world pose
``origin ∘ c`` (``T_world_cell = T_planar(*origin) @ T_planar(*c)``), its canonical pose.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import ndtr

from manipcli.tactile.grid import (
    HIGH_UNCERTAINTY,
    LOW_UNCERTAINTY,
    GridSpec,
    compose,
    relative,
    wrap_theta,
)
from manipcli.tactile.likelihood import ObservationParams, _evaluate
from manipcli.tactile.transition import TransitionParams, _one_blas_thread, transition

__all__ = [
    "HIGH_UNCERTAINTY",
    "LOW_UNCERTAINTY",
    "Belief",
    "BeliefParams",
    "concentration",
    "initial_belief",
    "regrid",
    "risk",
    "update",
]


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class Belief:
    """A multinomial over ``grid``: ``p[i, j, k]`` is the probability of cell (i, j, k).

    origin: (3,) float, the world planar pose (x, y, θ) the grid is centred on.
    p: (nx, ny, nθ) float64, non-negative, sums to 1.
    """

    grid: GridSpec
    origin: np.ndarray
    p: np.ndarray

    def __post_init__(self) -> None:
        object.__setattr__(self, "origin", np.asarray(self.origin, dtype=float).reshape(3))
        p = np.asarray(self.p, dtype=np.float64)
        if p.shape != self.grid.shape:
            raise ValueError(f"p has shape {p.shape}, the grid {self.grid.shape}")
        object.__setattr__(self, "p", p)

    def cell_poses(self) -> np.ndarray:
        """(nx, ny, nθ, 3) float: the world planar pose of every cell, origin ∘ offset."""
        return compose(self.origin, self.grid.centres())

    def map_index(self) -> tuple[int, int, int]:
        """Indices of the most probable cell (the first one on ties)."""
        return tuple(int(i) for i in np.unravel_index(int(np.argmax(self.p)), self.p.shape))

    def map_offset(self) -> np.ndarray:
        """(3,) float: the MAP cell's offset from the origin."""
        return self.grid.offset_of(np.array(self.map_index()))

    def map_pose(self) -> np.ndarray:
        """(3,) float: the MAP cell's world pose (x, y, θ), on the grid."""
        return compose(self.origin, self.map_offset())

    def entropy(self) -> float:
        """Shannon entropy -Σ p log p (nats) of the cell distribution."""
        q = self.p[self.p > 0]
        return float(-(q * np.log(q)).sum())

    def variances(self) -> np.ndarray:
        """(3,) float: variances of the offset along x, y, θ (m², m², rad²).

        θ deviations are taken from the MAP's θ, wrapped into the period, so a belief
        straddling ±P/2 is not mistaken for a wide one.
        """
        g = self.grid
        out = np.empty(3)
        for a in (0, 1):
            m = self.p.sum(axis=tuple(b for b in range(3) if b != a))
            ax = g.axis(a)
            mu = float(m @ ax)
            out[a] = float(m @ (ax - mu) ** 2)
        mt = self.p.sum(axis=(0, 1))
        t_map = g.axis(2)[int(np.argmax(mt))]
        dev = wrap_theta(g.axis(2) - t_map, g.theta_period) if g.theta_period > 0 else 0 * mt
        mu = float(mt @ dev)
        out[2] = float(mt @ (dev - mu) ** 2)
        return out

    def marginal_xy(self) -> np.ndarray:
        """(nx, ny) float: the belief summed over θ."""
        return self.p.sum(axis=2)

    def with_p(self, p: np.ndarray, origin: np.ndarray | None = None) -> Belief:
        """The same grid with new probabilities (normalised here) and optionally origin."""
        total = float(p.sum())
        if not (np.isfinite(total) and total > 0):
            raise ValueError("the belief has no mass left")
        o = self.origin if origin is None else origin
        return dataclasses.replace(self, p=p / total, origin=o)


def _axis_mass(centres: np.ndarray, step: float, sigma: float, period: float) -> np.ndarray:
    """Mass of N(0, σ²) in each cell [c - step/2, c + step/2]; wrapped by ``period`` if > 0."""
    if sigma <= 0 or len(centres) == 1:
        # a point mass (or the single cell of a C∞ θ axis): all in the centre cell
        m = (np.abs(centres) <= 0.5 * step + 1e-12).astype(float)
        return m if m.sum() > 0 else np.ones_like(centres)
    shifts = [0.0]
    if period > 0:  # a wrapped Gaussian: sum its images one, two… periods away
        k = int(math.ceil(5.0 * sigma / period))
        shifts = [j * period for j in range(-k, k + 1)]
    m = np.zeros_like(centres)
    for s in shifts:
        hi = (centres + s + 0.5 * step) / sigma
        lo = (centres + s - 0.5 * step) / sigma
        m += ndtr(hi) - ndtr(lo)
    return m


def initial_belief(
    grid: GridSpec, origin: Sequence[float] | np.ndarray, sigma: Sequence[float]
) -> Belief:
    """The discretised Gaussian N(origin, diag(σx², σy², σθ²)) on ``grid``.

    b(c) ∝ Πₐ ∫_{cell c along a} N(t; 0, σₐ²) dt, the cell masses of each axis (θ: of the
    Gaussian wrapped by the period when the θ axis tiles the whole period). Mass beyond the
    grid is dropped and the rest renormalised.
    """
    mass = [
        _axis_mass(
            grid.axis(a),
            grid.step[a],
            float(sigma[a]),
            grid.theta_period if (a == 2 and grid.theta_wraps) else 0.0,
        )
        for a in range(3)
    ]
    p = mass[0][:, None, None] * mass[1][None, :, None] * mass[2][None, None, :]
    return Belief(grid, np.asarray(origin, dtype=float), p / p.sum())


def _half_extent(grid: GridSpec) -> np.ndarray:
    """(3,) how far the cells of ``grid`` reach from its centre (m, m, rad; θ inf if it
    wraps: every angle is on it)."""
    out = np.array([0.5 * grid.n[a] * grid.step[a] for a in range(3)])
    if grid.theta_wraps:
        out[2] = np.inf
    return out


def concentration(belief: Belief, grid: GridSpec) -> float:
    """The mass of ``belief`` that lies inside ``grid`` centred on its MAP.

    What ``regrid`` onto that grid keeps: 1 means nothing would be lost. The belief is a
    density uniform inside each cell, so a cell counts with the fraction of its extent
    (its centre ± half a step, taken along the MAP frame's axes) that lies inside the
    grid's: a cell straddling the grid's edge counts in part rather than not at all (a fine
    grid a few coarse θ cells wide would otherwise need all the mass in one θ layer).
    """
    g = belief.grid
    off = relative(belief.map_pose(), belief.cell_poses())  # (nx, ny, nθ, 3)
    half = _half_extent(grid)
    step = np.asarray(g.step, dtype=float)
    frac = np.ones(g.shape)
    for a in (0, 1, 2):
        if a == 2 and (not np.isfinite(half[2]) or g.theta_period == 0):
            continue  # every angle is on the grid (C∞: θ is not resolved at all)
        d = wrap_theta(off[..., 2], g.theta_period) if a == 2 else off[..., a]
        s = step[a]
        overlap = np.minimum(d + 0.5 * s, half[a]) - np.maximum(d - 0.5 * s, -half[a])
        frac *= np.clip(overlap / s, 0.0, 1.0)
    return float((belief.p * frac).sum())


def regrid(belief: Belief, grid: GridSpec, origin: Sequence[float] | np.ndarray) -> Belief:
    """``belief`` resampled onto ``grid`` centred on the world pose ``origin``.

    The belief stands for a density that is uniform inside each of its cells; each cell
    of the new grid takes that density at its centre (the cell of ``belief`` its centre
    falls in), so a fine grid splits a coarse cell's mass evenly among the fine cells it
    holds. Mass of ``belief`` beyond ``grid`` is lost (``concentration`` says how much);
    the rest is renormalised. Both grids must share the object's symmetry period.
    """
    if abs(grid.theta_period - belief.grid.theta_period) > 1e-9:
        raise ValueError("regrid needs grids of the same symmetry period")
    origin = np.asarray(origin, dtype=float).reshape(3)
    off = relative(belief.origin, compose(origin, grid.centres()))
    idx, inside = belief.grid.nearest_index(off)
    p = belief.p[idx[..., 0], idx[..., 1], idx[..., 2]] * inside
    # the new cells all have the same volume: their mass is ∝ the density at the centre
    total = float(p.sum())
    if not total > 0:
        raise ValueError("the belief has no mass on the new grid")
    return Belief(grid, origin, p / total)


@dataclass(frozen=True)
class BeliefParams:
    """The observation and transition model parameters of ``update``."""

    observation: ObservationParams = field(default_factory=ObservationParams)
    transition: TransitionParams = field(default_factory=TransitionParams)


def update(
    belief: Belief,
    action: Any,
    observation: Any,
    table: Any,
    model_sdf: Any,
    params: BeliefParams | None = None,
) -> Belief:
    """The belief after executing ``action`` and observing ``observation`` (Eq. 1).

        SE(b, a, o)(s′) = Pr(o | s′, a) Σ_s Pr(s′ | s, a) b(s) / Pr(o | b, a)

    The sum is ``transition`` (the prediction b̄, section 4.5), the factor Pr(o | s′, a) is
    ``log_likelihood`` (section 4.3, read from the action's observation table Ω and the
    object's signed distance field ``model_sdf``), and the denominator is the normaliser.
    Computed in log space: log b′ = log L + log b̄ − logsumexp. The returned belief may have
    a new origin (reorientation WRTs recentre it on the commanded result). A reorientation
    is the one exception to the order: its readings come from its grasp, taken before the
    turn, so the belief is conditioned first and turned after (Pr(o | s, a) on the state
    before the action).

    action: the WRT (``.kind``, ``.rotate``); observation: an ``Observation``; table: the
    action's ``ObservationTable`` on the same grid steps as the belief.
    Raises ValueError if the observation is impossible under the predicted belief.
    """
    params = params or BeliefParams()
    with _one_blas_thread():  # every product here is small: BLAS threads would only wait
        if getattr(action, "kind", None) == "reorient":
            # A reorientation's readings come from its grasp, before the turn: they condition
            # the belief as it was, and the turn (the transition) moves the result.
            conditioned = _condition(belief, action, observation, table, model_sdf, params)
            return transition(conditioned, action, observation, params.transition)
        predicted = transition(belief, action, observation, params.transition)
        return _condition(predicted, action, observation, table, model_sdf, params)


def _condition(
    prior: Belief, action: Any, observation: Any, table: Any, model_sdf: Any, params: BeliefParams
) -> Belief:
    """Bayes' rule: ``prior`` times Pr(o | s′, a), normalised."""
    logl, post = _evaluate(prior, observation, table, model_sdf, params.observation, True)
    # the posterior in linear space (every factor is at most 1); if that underflowed
    # everywhere (the observation is very unlikely under the prediction), in log space
    if post is not None and float(post.sum()) > 1e-250:
        return prior.with_p(post.reshape(prior.p.shape))
    with np.errstate(divide="ignore"):
        logp = np.log(prior.p) + logl.reshape(prior.p.shape)
    top = float(np.max(logp))
    if not np.isfinite(top):
        raise ValueError(
            f"the observation of {getattr(action, 'name', action)!r} is impossible under the belief"
        )
    return prior.with_p(np.exp(logp - top))


def risk(belief: Belief, goal_region: Any, at: np.ndarray | None = None) -> float:
    """ρ(b): the probability that the goal WRT executed at the MAP pose misses the goal.

        ρ(b) = Σ_s b(s) · [e(s) ∉ G],   e(s) = ŵ(b)⁻¹ ∘ s

    (section 3.4): e(s) is cell s's pose in the MAP cell's frame (the true pose in the
    estimated object's frame, if s is true and the WRT is run for the MAP), G the goal
    region's box of half-widths (x, y, θ) with θ wrapped by its ``theta_period`` (0: θ is
    free). goal_region: a ``GoalRegion`` (``x``, ``y``, ``theta``, ``theta_period``).
    at: (3,) the world pose ŵ the goal WRT is (or was) run for, if not the MAP: the risk
    of a grasp already made, under what its own observation taught.
    """
    g = belief.grid
    ax = [g.axis(a) for a in range(3)]
    if at is None:
        i, j, k = belief.map_index()
        w = np.array([ax[0][i], ax[1][j], ax[2][k]])
    else:  # the pose as an offset on this grid
        w = relative(belief.origin, np.asarray(at, dtype=float))
    dt = ax[2] - w[2]  # (nθ,) the θ difference, independent of position
    c, s = math.cos(w[2]), math.sin(w[2])
    # x-y part of ŵ⁻¹ ∘ cell: R(-θ)(xy - xy_ŵ), rotated per θ of ŵ only
    dx = ax[0][:, None] - w[0]
    dy = ax[1][None, :] - w[1]
    ex = c * dx + s * dy  # (nx, ny)
    ey = -s * dx + c * dy
    tolerated = getattr(goal_region, "tolerated", None)
    if tolerated is not None:  # a measured set of errors: not a product of axes
        t = wrap_theta(dt, goal_region.theta_period) if goal_region.theta_period > 0 else 0 * dt
        inside = tolerated.contains(ex[:, :, None], ey[:, :, None], t[None, None, :])
        return max(0.0, 1.0 - float(belief.p[inside].sum()))
    inside_xy = (np.abs(ex) <= goal_region.x) & (np.abs(ey) <= goal_region.y)
    if goal_region.theta_period > 0:
        inside_t = np.abs(wrap_theta(dt, goal_region.theta_period)) <= goal_region.theta
    else:
        inside_t = np.ones(len(dt), dtype=bool)
    # the region is a product box: P(inside) = Σ_xy [xy inside] Σ_θ [θ inside] b
    inside = float(belief.p[inside_xy][:, inside_t].sum())
    return max(0.0, 1.0 - inside)
