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

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import xlogy

from manipcli.tactile.grid import GridSpec, compose, relative, wrap_theta

__all__ = ["Lookahead", "MapGeometry", "SparseBelief"]


@dataclass(eq=False)
class SparseBelief:
    """The cells of a belief on ``grid`` that carry mass.

    cells: (m,) int64 flat indices (i·ny + j)·nθ + k, ascending; p: (m,) float, sums to 1;
    i, j, k: (m,) int64, the cells' grid indices, and xy: (m,) int64 i·(2ny - 1) + j (what
    ``MapGeometry`` gathers with); derived from ``cells`` when not given.
    """

    grid: GridSpec
    cells: np.ndarray
    p: np.ndarray
    i: np.ndarray | None = None
    j: np.ndarray | None = None
    k: np.ndarray | None = None
    xy: np.ndarray | None = None
    _risk: float | None = field(default=None, repr=False)
    _index: dict = field(default_factory=dict, repr=False)  # MapGeometry -> table_index

    def __post_init__(self) -> None:
        if self.i is None or self.j is None or self.k is None:
            ij, self.k = np.divmod(self.cells, self.grid.n[2])
            self.i, self.j = np.divmod(ij, self.grid.n[1])
        if self.xy is None:
            self.xy = self.i * (2 * self.grid.n[1] - 1) + self.j

    @classmethod
    def from_belief(cls, belief: Any, cell_tol: float = 1e-3) -> SparseBelief:
        """The cells of a ``Belief`` that hold its mass (cells below cell_tol / m dropped)."""
        flat = np.asarray(belief.p, dtype=float).ravel()
        cells = np.flatnonzero(flat > 0)
        return cls(belief.grid, cells, flat[cells]).trimmed(cell_tol)

    def subset(self, mask: np.ndarray, p: np.ndarray | None = None) -> SparseBelief:
        """The cells selected by the (m,) bool ``mask``, with masses ``p`` (default: the
        current ones), not renormalised."""
        q = self.p[mask] if p is None else p
        return SparseBelief(
            self.grid, self.cells[mask], q, self.i[mask], self.j[mask], self.k[mask], self.xy[mask]
        )

    def trimmed(self, cell_tol: float) -> SparseBelief:
        """Normalised, cells below cell_tol / m of the mass dropped (at most cell_tol)."""
        total = float(self.p.sum())
        keep = self.p >= cell_tol * total / max(len(self.p), 1)
        if keep.all():
            return SparseBelief(
                self.grid, self.cells, self.p / total, self.i, self.j, self.k, self.xy
            )
        out = self.subset(keep)
        out.p = out.p / out.p.sum()
        return out

    @property
    def map_at(self) -> int:
        """Position in ``cells`` of the most probable cell (the first one on ties)."""
        return int(np.argmax(self.p))

    @property
    def map_cell(self) -> int:
        """Flat index of the most probable cell (as ``Belief.map_index``)."""
        return int(self.cells[self.map_at])

    def entropy(self) -> float:
        q = self.p[self.p > 0]
        return float(-(q * np.log(q)).sum())

    def dense(self) -> np.ndarray:
        """(nx, ny, nθ) float: the belief on its grid."""
        out = np.zeros(self.grid.size)
        out[self.cells] = self.p
        return out.reshape(self.grid.shape)


class MapGeometry:
    """Each belief cell's nearest table cell, and the goal-box test of ρ, for any MAP cell.

    The offset e(s) = ŵ⁻¹ ∘ s of belief cell s = (i, j, k) from MAP cell m = (i_m, j_m, k_m)
    is separable: its x-y part is R(-θ_m)·((i - i_m) sx, (j - j_m) sy), a function of the
    integer differences and k_m only, and its θ part a function of (k, k_m). So both are
    tabulated once, over every difference and every k_m ((nθ, 2nx-1, 2ny-1) and (nθ, nθ)),
    and a node's map is a gather: no per-MAP computation at all.
    """

    def __init__(self, grid: GridSpec, table_grid: GridSpec, goal_region: Any = None) -> None:
        self.grid = grid
        self.table_grid = table_grid
        nx, ny, nt = grid.n
        tg = table_grid
        self._w = 2 * ny - 1
        self._h = 2 * nx - 1
        di = np.arange(-(nx - 1), nx) * grid.step[0]
        dj = np.arange(-(ny - 1), ny) * grid.step[1]
        th = grid.axis(2)
        c, s = np.cos(th)[:, None, None], np.sin(th)[:, None, None]
        ex = c * di[None, :, None] + s * dj[None, None, :]  # (nθ, H, W)
        ey = -s * di[None, :, None] + c * dj[None, None, :]
        z = np.zeros_like(ex)
        txy, _ = tg.nearest_index(np.stack([ex, ey, z], axis=-1))
        self._txy = ((txy[..., 0] * tg.n[1] + txy[..., 1]) * tg.n[2]).astype(np.int64).ravel()
        dt = th[None, :] - th[:, None]  # [k_m, k]
        zt = np.zeros_like(dt)
        tt, _ = tg.nearest_index(np.stack([zt, zt, dt], axis=-1))
        self._tt = tt[..., 2].astype(np.int64).ravel()  # (nθ·nθ,)
        region = goal_region
        self._in_joint = None  # (nθ·H·W, nθ) for a measured set of errors
        tolerated = getattr(region, "tolerated", None)
        if tolerated is not None:
            t = wrap_theta(dt, region.theta_period) if region.theta_period > 0 else 0 * dt
            # [k_m, di, dj, k]: the x-y part of the offset depends on k_m, the θ part on
            # (k_m, k); a set is no product of the two, so it is tabulated jointly
            joint = tolerated.contains(ex[..., None], ey[..., None], t[:, None, None, :])
            self._in_joint = joint.reshape(-1, nt)
            self._in_xy = np.ones(ex.size, dtype=bool)
            self._in_t = np.ones(dt.size, dtype=bool)
        elif region is not None:
            self._in_xy = ((np.abs(ex) <= region.x) & (np.abs(ey) <= region.y)).ravel()
            if region.theta_period > 0:
                self._in_t = (np.abs(wrap_theta(dt, region.theta_period)) <= region.theta).ravel()
            else:
                self._in_t = np.ones(dt.size, dtype=bool)
        else:
            self._in_xy = np.ones(ex.size, dtype=bool)
            self._in_t = np.ones(dt.size, dtype=bool)

    def _gather_index(
        self, sb: SparseBelief, idx: np.ndarray | None = None, at: int | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """Positions in the x-y tables and in the θ tables of ``sb``'s cells (or of its
        cells ``idx``) for the MAP at position ``at`` (default: ``sb``'s MAP)."""
        nx, ny, nt = self.grid.n
        at = sb.map_at if at is None else at
        im, jm, km = int(sb.i[at]), int(sb.j[at]), int(sb.k[at])
        base = (km * self._h + nx - 1 - im) * self._w + ny - 1 - jm
        if idx is None:
            return base + sb.xy, km * nt + sb.k
        return base + sb.xy.take(idx), km * nt + sb.k.take(idx)

    def inside(self, sb: SparseBelief, idx: np.ndarray | None, at: int) -> np.ndarray:
        """(m,) bool: whether ``sb``'s cells (or its cells ``idx``) are inside the goal box
        of the MAP cell at position ``at`` (where a successor of ``sb`` has its MAP)."""
        xy, t = self._gather_index(sb, idx, at)
        return self._inside(sb, xy, t, idx)

    def _inside(self, sb: SparseBelief, xy: np.ndarray, t: np.ndarray, idx=None) -> np.ndarray:
        if self._in_joint is not None:
            k = sb.k if idx is None else sb.k.take(idx)
            return self._in_joint.reshape(-1).take(xy * self.grid.n[2] + k)
        return self._in_xy.take(xy) & self._in_t.take(t)

    def table_index(self, sb: SparseBelief) -> np.ndarray:
        """(m,) int64: the table cell of each of ``sb``'s cells, for the WRT run at its MAP
        (cached on ``sb``: every action with this table grid shares it)."""
        out = sb._index.get(id(self))
        if out is None:
            xy, t = self._gather_index(sb)
            out = sb._index[id(self)] = self._txy.take(xy) + self._tt.take(t)
        return out

    def risk(self, sb: SparseBelief) -> float:
        """ρ(b) of the goal WRT at ``sb``'s MAP pose (as ``belief.risk``, on the kept cells)."""
        if sb._risk is None:
            xy, t = self._gather_index(sb)
            inside = self._inside(sb, xy, t)
            sb._risk = max(0.0, 1.0 - float(sb.p[inside].sum()) / float(sb.p.sum()))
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
    which costs one goal execution. The first is the paper's, whose robot lifts from the
    goal WRT that brought ρ under δ; manip's episode grasps after it too, so the line
    prices that WRT one action cheap. Charged as the episode runs it, the drill passed
    90 % sooner but the box, the can and the cup lost 3–8 points at their targets: the
    search's observation model overrates information WRTs, which the bonus offsets
    (docs/tactile.md, "Charging the grasp to every touch that ends the episode").
    Pr(z | b, a) are the kept groups' masses renormalised to sum 1 (the paper does not
    say how the dropped mass is treated).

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
        # one geometry per table grid (the goal box test of ρ with any of them)
        self.goal_region = goal_region
        self._geometry: dict[tuple, MapGeometry] = {}
        self.geometry = {a: self._geometry_for(self.space[a].grid) for a in self.actions}
        self.goal_geometry = self.geometry[goal]
        # Pr(z | e) of each table cell as (K, N) rows (gathers along K are then row
        # operations); the pad cluster -1 becomes a dummy bin n_clusters
        self._top: dict[str, tuple[np.ndarray, np.ndarray]] = {}
        for a in self.actions:
            sp = self.space[a]
            tc = np.asarray(sp.top_cluster, dtype=np.int64).T.copy()
            tc[tc < 0] = sp.n_clusters
            self._top[a] = (tc, np.ascontiguousarray(np.asarray(sp.top_prob, np.float64).T))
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
        # reorientations whose successors can never terminate: the modes' turns are more
        # than the goal box's θ width apart, so at most one mode's mass is inside the box
        # of any MAP, and no single mode weighs 1 - δ (then Q >= c_a: pruned at once)
        self.never_ends: set[str] = set()
        region = goal_region
        for a, modes in self.reorient.items():
            turns = [
                f * float(rotate[a])
                for f, w in zip(fractions, reorient_weights, strict=True)
                if w > 0
            ]
            period = getattr(region, "theta_period", 0.0)
            apart = all(
                abs(float(wrap_theta(t1 - t2, period))) > 2 * region.theta
                for n, t1 in enumerate(turns)
                for t2 in turns[n + 1 :]
            )
            if period > 0 and apart and max(w for w, _ in modes) < 1.0 - self.delta:
                self.never_ends.add(a)

    def _geometry_for(self, table_grid: GridSpec) -> MapGeometry:
        key = (table_grid.n, table_grid.step, table_grid.theta_period)
        if key not in self._geometry:
            self._geometry[key] = MapGeometry(self.grid, table_grid, self.goal_region)
        return self._geometry[key]

    # ----------------------------------------------------------------------------------
    # one step

    def risk(self, sb: SparseBelief) -> float:
        return self.goal_geometry.risk(sb)

    def leaf(self, sb: SparseBelief, kind: str) -> float:
        return self.risk(sb) if kind == "risk" else sb.entropy()

    def observe(self, sb: SparseBelief, action: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``action`` run at ``sb``'s MAP pose: (K, m) int clusters z and (K, m) float
        b(s) Pr(z | s) of each cell of ``sb`` (padded with the dummy cluster n_clusters and
        0), and (n_clusters,) float Pr(z | b, a) = Σ_s b(s) Pr(z | s) (sums to <= 1: pruned
        observations are missing)."""
        tc, tp = self._top[action]
        idx = self.geometry[action].table_index(sb)
        cl = tc.take(idx, axis=1)
        lk = tp.take(idx, axis=1)
        n = self.space[action].n_clusters
        lk *= sb.p  # b(s) Pr(z | s), what everything below uses
        masses = np.bincount(cl.ravel(), weights=lk.ravel(), minlength=n + 1)[:n]
        return cl, lk, masses

    def cluster_masses(self, sb: SparseBelief, action: str) -> np.ndarray:
        """(n_clusters,) Pr(z | b, a) for ``action`` at ``sb``'s MAP pose (``observe``)."""
        return self.observe(sb, action)[2]

    def kept(
        self, sb: SparseBelief, action: str
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[tuple[float, int]]]:
        """``observe``'s arrays and the branches [(Pr(group), its most likely cluster z)].

        Groups are sorted by probability and taken until their summed probability exceeds
        ``keep_mass`` (at most ``max_branches``). Empty when every observation was pruned.
        """
        cl, lk, masses = self.observe(sb, action)
        space = self.space[action]
        gm = np.bincount(space.group, weights=masses, minlength=space.n_groups)
        order = np.argsort(-gm, kind="stable")
        order = order[gm[order] > 0]
        if len(order) == 0:
            return cl, lk, masses, []
        cum = np.cumsum(gm[order])
        n = min(int(np.searchsorted(cum, self.keep_mass, side="right")) + 1, len(order))
        out = []
        for g in order[: min(n, self.max_branches)]:
            members = self.members[action][g]
            out.append((float(gm[g]), int(members[int(np.argmax(masses[members]))])))
        return cl, lk, masses, out

    @staticmethod
    def _posterior(cl: np.ndarray, lk: np.ndarray, z: int) -> tuple[np.ndarray, np.ndarray]:
        """SE(b, a, z) up to its normaliser: (r,) positions in ``sb`` of the cells with
        Pr(z | s) > 0 and (r,) b(s) Pr(z | s) there. A cell lists each cluster at most once
        among its K, so the entries of z are one per cell."""
        m = cl.shape[1]
        flat = np.flatnonzero(cl.ravel() == z)
        return flat % m, lk.ravel().take(flat)

    def branches(self, sb: SparseBelief, action: str) -> list[tuple[float, SparseBelief]]:
        """The kept observation branches of ``action`` at ``sb``: (Pr(group), SE(b, a, z)),
        each successor the belief given the group's most likely cluster z (``kept``).
        Probabilities are not renormalised here."""
        cl, lk, masses, kept = self.kept(sb, action)
        if not kept:  # every observation pruned: nothing is learnt
            return [(1.0, self._moved(sb, action))]
        out = []
        for w, z in kept:
            idx, q = self._posterior(cl, lk, z)
            order = np.argsort(idx, kind="stable")  # cells stay ascending
            child = sb.subset(idx.take(order), q.take(order) / masses[z])
            out.append((w, self._moved(child.trimmed(self.cell_tol), action)))
        return out

    def _leaf_q(self, sb: SparseBelief, action: str, leaf: str) -> float:
        """``q_value`` at depth 1 without building the successors (not reorientations):
        each branch's risk (and entropy) straight from the parent's cells."""
        cl, lk, masses, kept = self.kept(sb, action)
        c_goal, c_a = self.costs[self.goal], self.costs[action]
        bonus = 0.0 if action == self.goal else c_goal
        if not kept:
            r = self.risk(sb)
            return self.leaf(sb, leaf) + (bonus if r < self.delta else c_a)
        geometry = self.goal_geometry
        total = weight = 0.0
        for w, z in kept:
            idx, q = self._posterior(cl, lk, z)
            total_q = float(q.sum())
            # the successor's MAP: its most probable cell, the first in cell order on ties
            top = np.flatnonzero(q == q.max())
            at = int(idx.take(top).min())
            inside = geometry.inside(sb, idx, at)
            r = max(0.0, 1.0 - float(q[inside].sum()) / total_q)
            v = r if leaf == "risk" else float(-xlogy(q, q / total_q).sum()) / total_q
            total += w * (v + (bonus if r < self.delta else c_a))
            weight += w
        return total / weight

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

    def q_value(
        self, sb: SparseBelief, action: str, depth: int, leaf: str, bound: float = np.inf
    ) -> float:
        """Σ_z Pr(z | b, a) U_depth(SE(b, a, z), a), over the kept branches.

        bound: the best value found so far among ``action``'s siblings. As soon as a lower
        bound of the result reaches it the search of this action stops and returns that
        lower bound (>= bound, so the parent's minimum is unchanged): branches not yet
        searched count with their least possible U (leaf >= 0, so c_a, or leaf + the goal
        bonus for a branch that terminates).
        """
        self.nodes += 1
        c_goal, c_a = self.costs[self.goal], self.costs[action]
        if action in self.never_ends and c_a >= bound:
            return c_a  # every branch costs c_a and more
        if depth == 1 and action not in self.reorient:
            return self._leaf_q(sb, action, leaf)
        bonus = 0.0 if action == self.goal else c_goal
        branches = self.branches(sb, action)
        weight = sum(w for w, _ in branches)
        ends = [self.risk(child) < self.delta for _, child in branches]
        u_low = [
            self.leaf(child, leaf) + bonus if end else c_a
            for (_, child), end in zip(branches, ends, strict=True)
        ]
        low = sum(w * u for (w, _), u in zip(branches, u_low, strict=True))
        if low / weight >= bound:
            return low / weight
        for n, ((w, child), end) in enumerate(zip(branches, ends, strict=True)):
            if end:
                continue  # exact already
            # the bound this branch's value must beat for the action to stay below bound
            rest = (bound * weight - (low - w * u_low[n])) / w - c_a
            u = self.value(child, depth - 1, leaf, rest) + c_a
            low += w * (u - u_low[n])
            if low / weight >= bound:
                return low / weight
        return low / weight

    def value(self, sb: SparseBelief, depth: int, leaf: str, bound: float = np.inf) -> float:
        """V_depth(b) (or a lower bound of it >= ``bound``, see ``q_value``)."""
        if depth <= 0:
            return self.leaf(sb, leaf)
        best = bound
        found = np.inf
        for a in self.actions:
            v = self.q_value(sb, a, depth, leaf, best)
            found = min(found, v)
            best = min(best, v)
        return found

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
