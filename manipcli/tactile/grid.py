"""The (x, y, θ) grid shared by the belief state and the observation tables.

An offset e = (dx, dy, dθ) is a planar pose expressed in another pose's frame (the true
object pose in the estimated object's frame, or a belief cell in the belief's origin frame):
``T_a_b = T_planar(*e)``. Planar poses compose like the (4, 4) transforms they stand for,
``compose(a, b) == T_planar(*a) @ T_planar(*b)``.

Cell i along an axis sits at ``(i - (n - 1) / 2) * step`` (centred at 0). θ lives in the
object's symmetry period P (2π for C1, 2π/n for Cn); a θ axis whose cells cover the whole
period (``n_θ * step_θ ≥ P``) wraps around, otherwise it is an interval and mass that leaves
it is lost. C∞ objects have ``theta_period = 0``, one θ cell and θ is ignored.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

#: the paper's initial uncertainty levels (σx m, σy m, σθ rad), section 5.1
LOW_UNCERTAINTY = (0.01, 0.01, math.radians(3.0))
HIGH_UNCERTAINTY = (0.05, 0.05, math.radians(30.0))
#: the paper's grid, section 4.2
DEFAULT_CELLS = (31, 31, 25)


def period_of(symmetry_order: int) -> float:
    """θ period of an object with symmetry C``order`` (0 = C∞ gives 0)."""
    if symmetry_order < 0:
        raise ValueError(f"symmetry order must be >= 0, got {symmetry_order}")
    return 0.0 if symmetry_order == 0 else 2.0 * math.pi / symmetry_order


def wrap_theta(theta: np.ndarray | float, period: float) -> np.ndarray:
    """Angles wrapped into [-P/2, P/2); period 0 (C∞) maps every angle to 0."""
    theta = np.asarray(theta, dtype=float)
    if period <= 0:
        return np.zeros_like(theta)
    return (theta + 0.5 * period) % period - 0.5 * period


def compose(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar poses a ∘ b: (..., 3) (x, y, θ) each, broadcast; θ not wrapped."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    x = a[..., 0] + c * b[..., 0] - s * b[..., 1]
    y = a[..., 1] + s * b[..., 0] + c * b[..., 1]
    return np.stack(np.broadcast_arrays(x, y, a[..., 2] + b[..., 2]), axis=-1)


def relative(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Planar pose of b in a's frame, a⁻¹ ∘ b: (..., 3) each, broadcast; θ not wrapped."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    c, s = np.cos(a[..., 2]), np.sin(a[..., 2])
    dx, dy = b[..., 0] - a[..., 0], b[..., 1] - a[..., 1]
    x = c * dx + s * dy
    y = -s * dx + c * dy
    return np.stack(np.broadcast_arrays(x, y, b[..., 2] - a[..., 2]), axis=-1)


def planar_from_T(T: np.ndarray) -> np.ndarray:
    """(3,) (x, y, yaw) of a (4, 4) pose of an object resting on the table."""
    T = np.asarray(T, dtype=float)
    return np.array([T[0, 3], T[1, 3], math.atan2(T[1, 0], T[0, 0])])


@dataclass(frozen=True)
class GridSpec:
    """A centred (nx, ny, nθ) grid of planar offsets with steps (sx m, sy m, sθ rad).

    ``theta_period``: 2π/order of the object's symmetry, 0 for C∞ (then nθ = 1).
    """

    n: tuple[int, int, int]
    step: tuple[float, float, float]
    theta_period: float

    def __post_init__(self) -> None:
        n = tuple(int(v) for v in self.n)
        step = tuple(float(v) for v in self.step)
        if len(n) != 3 or min(n) < 1 or len(step) != 3:
            raise ValueError(f"a grid needs 3 positive cell counts and 3 steps, got {n}, {step}")
        if self.theta_period < 0 or self.theta_period > 2 * math.pi + 1e-9:
            raise ValueError(f"theta_period must be in [0, 2π], got {self.theta_period}")
        if self.theta_period == 0 and n[2] != 1:
            raise ValueError("a C∞ grid (theta_period 0) has exactly one θ cell")
        if min(step[:2]) <= 0 or (n[2] > 1 and step[2] <= 0):
            raise ValueError(f"steps must be positive, got {step}")
        if self.theta_period > 0 and n[2] * step[2] > self.theta_period * (1 + 1e-9):
            raise ValueError("the θ cells overlap: n_θ * step_θ exceeds the period")
        object.__setattr__(self, "n", n)
        object.__setattr__(self, "step", step)

    @classmethod
    def from_extent(
        cls,
        extent: tuple[float, float, float],
        n: tuple[int, int, int] = DEFAULT_CELLS,
        symmetry_order: int = 1,
    ) -> GridSpec:
        """The grid spanning ±extent per axis (m, m, rad): step = 2·extent / (n - 1).

        θ is clipped to the period: when ±extent_θ would exceed it, the θ cells tile the
        whole period (step P / nθ) and the axis wraps. C∞ (order 0): one θ cell.
        """
        period = period_of(symmetry_order)
        nx, ny, nt = (int(v) for v in n)
        sx, sy = (2.0 * extent[a] / max(n[a] - 1, 1) for a in (0, 1))
        if period == 0:
            nt, st = 1, 0.0
        elif nt == 1:
            st = period
        else:
            st = min(2.0 * extent[2] / (nt - 1), period / nt)
        # rounded to 1e-12 so that equal grids reached by different arithmetic (±0.15 m
        # from the config, ±3σ = 3 × 0.05 m from an uncertainty level) compare, and hash,
        # equal: otherwise simulate-tactile recomputed the tables precompute-wrt had written
        sx, sy, st = (round(v, 12) for v in (sx, sy, st))
        return cls((nx, ny, nt), (sx, sy, st), period)

    @classmethod
    def from_uncertainty(
        cls,
        sigma: tuple[float, float, float] = LOW_UNCERTAINTY,
        n: tuple[int, int, int] = DEFAULT_CELLS,
        symmetry_order: int = 1,
    ) -> GridSpec:
        """The grid spanning ±3σ per axis (``from_extent`` with extent 3σ)."""
        return cls.from_extent(tuple(3.0 * s for s in sigma), n, symmetry_order)

    @property
    def shape(self) -> tuple[int, int, int]:
        return self.n

    @property
    def size(self) -> int:
        return self.n[0] * self.n[1] * self.n[2]

    @property
    def theta_wraps(self) -> bool:
        """Whether the θ cells tile the whole period (index arithmetic modulo nθ)."""
        if self.theta_period == 0:
            return True  # one cell, every angle lands in it
        return self.n[2] * self.step[2] >= self.theta_period * (1 - 1e-9)

    def axis(self, a: int) -> np.ndarray:
        """(n[a],) float: the cell centres along axis a (0 x, 1 y, 2 θ)."""
        return (np.arange(self.n[a]) - 0.5 * (self.n[a] - 1)) * self.step[a]

    def centres(self) -> np.ndarray:
        """(nx, ny, nθ, 3) float: the offset of every cell."""
        return np.stack(np.meshgrid(*(self.axis(a) for a in range(3)), indexing="ij"), -1)

    def wrap(self, theta: np.ndarray | float) -> np.ndarray:
        """θ wrapped into this grid's period, [-P/2, P/2) (0 for C∞)."""
        return wrap_theta(theta, self.theta_period)

    def continuous_index(self, offsets: np.ndarray) -> np.ndarray:
        """(..., 3) offsets -> (..., 3) float cell coordinates (cell i at i); θ wrapped.

        On a wrapping θ axis the coordinate lies in [-0.5, nθ - 0.5) so that rounding it
        gives an index modulo nθ.
        """
        offsets = np.asarray(offsets, dtype=float)
        out = np.empty(offsets.shape)
        for a in (0, 1):
            out[..., a] = offsets[..., a] / self.step[a] + 0.5 * (self.n[a] - 1)
        if self.theta_period == 0 or self.n[2] == 1:
            out[..., 2] = 0.0
        else:
            c = self.wrap(offsets[..., 2]) / self.step[2] + 0.5 * (self.n[2] - 1)
            if self.theta_wraps:
                c = (c + 0.5) % self.n[2] - 0.5
            out[..., 2] = c
        return out

    def nearest_index(self, offsets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Nearest cell of (..., 3) offsets: (..., 3) int indices and (...) bool inside.

        Indices are clipped onto the grid (``inside`` says which were not clipped); a
        wrapping θ axis never clips.
        """
        idx = np.rint(self.continuous_index(offsets)).astype(np.int64)
        n = np.array(self.n)
        inside = np.all((idx >= 0) & (idx < n), axis=-1)
        if self.theta_wraps:
            idx[..., 2] %= self.n[2]
        return np.clip(idx, 0, n - 1), inside

    def offset_of(self, index: np.ndarray) -> np.ndarray:
        """(..., 3) int cell indices -> (..., 3) float offsets (the cells' centres)."""
        index = np.asarray(index)
        return np.stack(
            [(index[..., a] - 0.5 * (self.n[a] - 1)) * self.step[a] for a in range(3)], -1
        )

    def sigma_cells(self, sigma: tuple[float, float, float]) -> tuple[float, float, float]:
        """A Gaussian's (σx m, σy m, σθ rad) in cells of this grid (θ: 0 on a C∞ grid)."""
        st = 0.0 if self.n[2] == 1 else sigma[2] / self.step[2]
        return (sigma[0] / self.step[0], sigma[1] / self.step[1], st)
