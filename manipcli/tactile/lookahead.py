"""Fast approximate belief updates for the RRG-Info lookahead (section 3.4, Fig. 2).

A full ``belief.update`` (Eq. 1: transition, SDF-based likelihood of the readings) costs
milliseconds; a depth-3 search visits thousands of nodes. Inside the search, and only
there, the update is replaced by the discrete observation model of the reduced
observation space (``observation_space``):

- **Observation model.** An observation is one cluster z of the WRT's reduced space, and a
  belief cell s predicts the cluster of its nominal observation: Pr(z | s, a) =
  [labels_a(e(s)) = z] with e(s) = ŵ(b)⁻¹ ∘ s the cell's offset from the MAP pose the WRT
  is run for, looked up at the nearest table cell (clipped onto the table, as the full
  likelihood does). This is Bayes' rule with a deterministic, quantised sensor: the
  clusters partition the nominal observations, and they are about as wide as the sensor
  noise (``ClusterParams``), so a reading is explained by the cells of its cluster.
  Pr(z | b, a) is the mass of those cells, SE(b, a, z) the belief restricted to them
  (renormalised). Cells whose observation was pruned belong to no branch.
- **Transition.** Information and goal WRTs keep the object where it is (the bump mode
  of section 4.5 is left out: it shifts every contact branch alike and rarely changes
  which action is best). A reorientation WRT first conditions on its grasp's
  observation, then moves the mass with the three modes of its transition (failed, exact,
  in between, weighted as ``TransitionParams.reorient_weights``) as fixed nearest-cell
  index maps, without their blur.
- **Sparsity.** A node's belief is kept as its cells with mass (``SparseBelief``): cells
  below ``cell_tol`` / m of the mass are dropped (at most ``cell_tol`` in all), and
  successors only shrink.
- **Index maps.** e(s) depends on the node's MAP cell only: one map per MAP (x-y part and
  θ part, separable), cached and shared by every action and cluster; so is the goal box
  test of ρ, which is computed exactly as ``belief.risk`` does.

Sound because the search only ranks actions by expected risk (or entropy): the
approximation is the same for every action, exact for the no-contact/contact pattern of a
cell, and the belief the robot acts on is always updated with the full Eq. 1 after the
real observation (``belief.update``); the lookahead never feeds the real belief.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manipcli.tactile.grid import GridSpec, compose, relative, wrap_theta

__all__ = ["Lookahead", "MapGeometry", "SparseBelief"]


@dataclass(eq=False)
class SparseBelief:
    """The cells of a belief on ``grid`` that carry mass.

    cells: (m,) int64 flat indices (i·ny + j)·nθ + k, ascending; p: (m,) float, sums to 1.
    """

    grid: GridSpec
    cells: np.ndarray
    p: np.ndarray
    _risk: float | None = field(default=None, repr=False)

    @classmethod
    def from_belief(cls, belief: Any, cell_tol: float = 1e-3) -> SparseBelief:
        """The cells of a ``Belief`` that hold its mass (cells below cell_tol / m dropped)."""
        flat = np.asarray(belief.p, dtype=float).ravel()
        cells = np.flatnonzero(flat > 0)
        return cls(belief.grid, cells, flat[cells]).trimmed(cell_tol)

    def trimmed(self, cell_tol: float) -> SparseBelief:
        """Normalised, cells below cell_tol / m of the mass dropped (at most cell_tol)."""
        total = float(self.p.sum())
        keep = self.p >= cell_tol * total / max(len(self.p), 1)
        p = self.p[keep]
        return SparseBelief(self.grid, self.cells[keep], p / p.sum())

    @property
    def map_cell(self) -> int:
        """Flat index of the most probable cell (the first one on ties, as ``Belief``)."""
        return int(self.cells[int(np.argmax(self.p))])

    def entropy(self) -> float:
        q = self.p[self.p > 0]
        return float(-(q * np.log(q)).sum())

    def dense(self) -> np.ndarray:
        """(nx, ny, nθ) float: the belief on its grid."""
        out = np.zeros(self.grid.size)
        out[self.cells] = self.p
        return out.reshape(self.grid.shape)


class MapGeometry:
    """Per MAP cell: each belief cell's nearest table cell and the goal-box test of ρ.

    The offset e(s) = ŵ⁻¹ ∘ s of belief cell s = (i, j, k) from MAP cell m is separable: its
    x-y part depends on (i, j) only (rotated by the MAP's θ) and its θ part on k only, so a
    map is two small arrays, computed once per MAP and cached (``max_cached`` of them).
    """

    def __init__(
        self, grid: GridSpec, table_grid: GridSpec, goal_region: Any = None, max_cached: int = 4096
    ) -> None:
        self.grid = grid
        self.table_grid = table_grid
        self.goal_region = goal_region
        self.max_cached = max_cached
        self._cache: dict[int, tuple[np.ndarray, ...]] = {}
        self._ax = [grid.axis(a) for a in range(3)]

    def at(self, map_cell: int) -> tuple[np.ndarray, ...]:
        """(txy (nx·ny,) int64 table x-y part × table nθ, tt (nθ,) int64 table θ index,
        inside_xy (nx·ny,) bool, inside_t (nθ,) bool) for the MAP cell ``map_cell``."""
        hit = self._cache.get(map_cell)
        if hit is not None:
            return hit
        g, tg = self.grid, self.table_grid
        ny, nt = g.n[1], g.n[2]
        im, rem = divmod(map_cell, ny * nt)
        jm, km = divmod(rem, nt)
        ax = self._ax
        c, s = math.cos(ax[2][km]), math.sin(ax[2][km])
        dx = (ax[0][:, None] - ax[0][im]) + 0.0 * ax[1][None, :]
        dy = 0.0 * ax[0][:, None] + (ax[1][None, :] - ax[1][jm])
        ex = (c * dx + s * dy).ravel()
        ey = (-s * dx + c * dy).ravel()
        dt = ax[2] - ax[2][km]
        zeros_xy, zeros_t = np.zeros_like(ex), np.zeros_like(dt)
        txy, _ = tg.nearest_index(np.stack([ex, ey, zeros_xy], axis=-1))
        tt, _ = tg.nearest_index(np.stack([zeros_t, zeros_t, dt], axis=-1))
        txy_flat = (txy[:, 0] * tg.n[1] + txy[:, 1]) * tg.n[2]
        region = self.goal_region
        if region is not None:
            inside_xy = (np.abs(ex) <= region.x) & (np.abs(ey) <= region.y)
            if region.theta_period > 0:
                inside_t = np.abs(wrap_theta(dt, region.theta_period)) <= region.theta
            else:
                inside_t = np.ones(len(dt), dtype=bool)
        else:
            inside_xy = np.ones(len(ex), dtype=bool)
            inside_t = np.ones(len(dt), dtype=bool)
        out = (txy_flat.astype(np.int64), tt[:, 2].astype(np.int64), inside_xy, inside_t)
        if len(self._cache) >= self.max_cached:
            self._cache.pop(next(iter(self._cache)))
        self._cache[map_cell] = out
        return out

    def table_index(self, sb: SparseBelief, map_cell: int | None = None) -> np.ndarray:
        """(m,) int64: the table cell of each of ``sb``'s cells, for the WRT run at its MAP."""
        txy, tt, _, _ = self.at(sb.map_cell if map_cell is None else map_cell)
        ij, k = np.divmod(sb.cells, self.grid.n[2])
        return txy.take(ij) + tt.take(k)

    def risk(self, sb: SparseBelief) -> float:
        """ρ(b) of the goal WRT at ``sb``'s MAP pose (as ``belief.risk``, on the kept cells)."""
        if sb._risk is None:
            _, _, inside_xy, inside_t = self.at(sb.map_cell)
            ij, k = np.divmod(sb.cells, self.grid.n[2])
            inside = inside_xy.take(ij) & inside_t.take(k)
            sb._risk = max(0.0, 1.0 - float(sb.p[inside].sum()))
        return sb._risk


def reorient_maps(grid: GridSpec, alpha: float, fractions: Sequence[float]) -> list[np.ndarray]:
    """Per reorientation mode: (N,) int64, the cell each cell moves to (-1: off the grid).

    The object turns about its centre by fraction·α and the belief is recentred on the
    commanded result (origin turned by α, ``transition``): cell c goes to
    (0, 0, α)⁻¹ ∘ c ∘ (0, 0, fraction·α), the nearest cell. Independent of the origin.
    """
    c = grid.centres().reshape(-1, 3)
    out = []
    for frac in fractions:
        moved = compose(c, np.array([0.0, 0.0, frac * alpha]))
        new = relative(np.array([0.0, 0.0, alpha]), moved)
        idx, inside = grid.nearest_index(new)
        flat = (idx[:, 0] * grid.n[1] + idx[:, 1]) * grid.n[2] + idx[:, 2]
        out.append(np.where(inside, flat, -1).astype(np.int64))
    return out


class Lookahead:
    """Depth-d expectimin search over WRTs run at the MAP pose (section 3.4, Fig. 2).

    Values (the paper's backward induction, with ``leaf`` ρ or the entropy H)::

        V_0(b) = leaf(b)
        V_n(b) = min_a Σ_z Pr(z | b, a) U_n(SE(b, a, z), a)       (kept clusters z)
        U_n(b′, a) = leaf(b′)               if ρ(b′) < δ and a is the goal WRT
                   = leaf(b′) + c_goal      if ρ(b′) < δ (the goal grasp still to run)
                   = V_{n-1}(b′) + c_a      otherwise

    The second line is ours: the episode grasps as soon as ρ < δ, whatever ran last,
    which costs one goal execution. Pr(z | b, a) are the kept groups' masses
    renormalised to sum 1 (the paper does not say how the dropped mass is treated).

    space: WRT name -> its ``ReducedObservations``; kinds / rotate: each WRT's kind and
    reorientation angle; reorient_weights: (failed, exact, in between) weights and
    reorient_between the in-between fraction (``TransitionParams``).
    """

    def __init__(
        self,
        grid: GridSpec,
        space: Mapping[str, Any],
        goal_region: Any,
        delta: float,
        costs: Mapping[str, float],
        goal: str,
        kinds: Mapping[str, str] | None = None,
        rotate: Mapping[str, float] | None = None,
        reorient_weights: Sequence[float] = (0.2, 0.6, 0.2),
        reorient_between: float = 0.5,
        keep_mass: float = 0.5,
        max_branches: int = 8,
        cell_tol: float = 1e-3,
    ) -> None:
        self.grid = grid
        self.space = dict(space)
        self.actions = sorted(self.space)
        if goal not in self.space:
            raise ValueError(f"the goal WRT {goal!r} has no reduced observation space")
        self.goal = goal
        self.delta = float(delta)
        self.costs = {a: float(costs.get(a, 1.0)) for a in self.actions}
        self.keep_mass = keep_mass
        self.max_branches = max_branches
        self.cell_tol = cell_tol
        self.nodes = 0
        # the goal box test uses the belief grid only; one geometry per table grid
        self.goal_geometry = MapGeometry(grid, grid, goal_region)
        self._geometry: dict[tuple, MapGeometry] = {}
        self.geometry = {a: self._geometry_for(self.space[a].grid) for a in self.actions}
        self.members = {}
        for a in self.actions:
            group = np.asarray(self.space[a].group)
            order = np.argsort(group, kind="stable")
            bounds = np.searchsorted(group[order], np.arange(self.space[a].n_groups + 1))
            self.members[a] = [order[bounds[g] : bounds[g + 1]] for g in range(len(bounds) - 1)]
        kinds = dict(kinds or {})
        rotate = dict(rotate or {})
        fractions = (0.0, 1.0, reorient_between)
        self.reorient: dict[str, list[tuple[float, np.ndarray]]] = {}
        for a in self.actions:
            if kinds.get(a) == "reorient" and rotate.get(a, 0.0) != 0.0:
                maps = reorient_maps(grid, float(rotate[a]), fractions)
                self.reorient[a] = [
                    (float(w), m) for w, m in zip(reorient_weights, maps, strict=True) if w > 0
                ]

    def _geometry_for(self, table_grid: GridSpec) -> MapGeometry:
        key = (table_grid.n, table_grid.step, table_grid.theta_period)
        if key not in self._geometry:
            self._geometry[key] = MapGeometry(self.grid, table_grid)
        return self._geometry[key]

    # ----------------------------------------------------------------------------------
    # one step

    def risk(self, sb: SparseBelief) -> float:
        return self.goal_geometry.risk(sb)

    def leaf(self, sb: SparseBelief, kind: str) -> float:
        return self.risk(sb) if kind == "risk" else sb.entropy()

    def cluster_masses(self, sb: SparseBelief, action: str) -> tuple[np.ndarray, np.ndarray]:
        """(m,) int cluster label of each cell of ``sb`` (-1 pruned) and (n_clusters,)
        float Pr(z | b, a) for ``action`` run at ``sb``'s MAP pose (sums to <= 1)."""
        space = self.space[action]
        lab = space.labels.take(self.geometry[action].table_index(sb))
        ok = lab >= 0
        masses = np.bincount(lab[ok], weights=sb.p[ok], minlength=space.n_clusters)
        return lab, masses

    def branches(self, sb: SparseBelief, action: str) -> list[tuple[float, SparseBelief]]:
        """The kept observation branches of ``action`` at ``sb``: (Pr(group), SE(b, a, z)).

        Groups are sorted by probability and taken until their summed probability exceeds
        ``keep_mass`` (at most ``max_branches``); each successor is the belief given the
        group's most likely cluster. Probabilities are not renormalised here.
        """
        lab, masses = self.cluster_masses(sb, action)
        space = self.space[action]
        gm = np.bincount(space.group, weights=masses, minlength=space.n_groups)
        order = np.argsort(-gm, kind="stable")
        order = order[gm[order] > 0]
        if len(order) == 0:  # every observation pruned: nothing is learnt
            return [(1.0, self._moved(sb, action))]
        cum = np.cumsum(gm[order])
        n = min(int(np.searchsorted(cum, self.keep_mass, side="right")) + 1, len(order))
        out = []
        for g in order[: min(n, self.max_branches)]:
            members = self.members[action][g]
            z = int(members[int(np.argmax(masses[members]))])
            sel = lab == z
            child = SparseBelief(self.grid, sb.cells[sel], sb.p[sel] / masses[z])
            out.append((float(gm[g]), self._moved(child.trimmed(self.cell_tol), action)))
        return out

    def _moved(self, sb: SparseBelief, action: str) -> SparseBelief:
        """The reorientation transition's modes applied to ``sb`` (others: unchanged)."""
        modes = self.reorient.get(action)
        if not modes:
            return sb
        cells, mass = [], []
        for w, m in modes:
            to = m.take(sb.cells)
            ok = to >= 0
            cells.append(to[ok])
            mass.append(w * sb.p[ok])
        allc = np.concatenate(cells)
        if len(allc) == 0:
            return sb
        uniq, inv = np.unique(allc, return_inverse=True)
        p = np.bincount(inv, weights=np.concatenate(mass))
        return SparseBelief(self.grid, uniq, p / p.sum()).trimmed(self.cell_tol)

    # ----------------------------------------------------------------------------------
    # search

    def q_value(self, sb: SparseBelief, action: str, depth: int, leaf: str) -> float:
        """Σ_z Pr(z | b, a) U_depth(SE(b, a, z), a), over the kept branches."""
        self.nodes += 1
        total = weight = 0.0
        c_goal = self.costs[self.goal]
        for w, child in self.branches(sb, action):
            if self.risk(child) < self.delta:
                u = self.leaf(child, leaf) + (0.0 if action == self.goal else c_goal)
            else:
                u = self.value(child, depth - 1, leaf) + self.costs[action]
            total += w * u
            weight += w
        return total / weight

    def value(self, sb: SparseBelief, depth: int, leaf: str) -> float:
        """V_depth(b)."""
        if depth <= 0:
            return self.leaf(sb, leaf)
        return min(self.q_value(sb, a, depth, leaf) for a in self.actions)

    def evaluate(self, belief: Any, depth: int, leaf: str = "risk") -> dict[str, float]:
        """The value of every action at the root ``belief`` (a ``Belief``), depth >= 1."""
        if depth < 1:
            raise ValueError(f"the lookahead depth must be >= 1, got {depth}")
        if leaf not in ("risk", "entropy"):
            raise ValueError(f"leaf must be 'risk' or 'entropy', got {leaf!r}")
        root = SparseBelief.from_belief(belief, self.cell_tol)
        return {a: self.q_value(root, a, depth, leaf) for a in self.actions}

    def expected_leaf(self, belief: Any, action: str, leaf: str = "risk") -> float:
        """Σ_z Pr(z | b, a) leaf(SE(b, a, z)): the expected risk (entropy) after one action."""
        root = SparseBelief.from_belief(belief, self.cell_tol)
        br = self.branches(root, action)
        return sum(w * self.leaf(c, leaf) for w, c in br) / sum(w for w, _ in br)
