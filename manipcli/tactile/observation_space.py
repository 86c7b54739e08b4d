"""The reduced observation space of section 4.4.1: a few observation clusters per WRT.

The lookahead of RRG-Info branches on observations, and a WRT's nominal observations
(one per cell of its table, ~24 000) are far too many. Built once per run, per WRT:

1. **Clustering.** The contact observation vector of a table cell is which sensors touch
   after closing (and whether the guarded move stopped on contact), with each touching
   sensor's contact location and object normal (``ObservationTable.sensor_*``, in the
   estimated object's frame). Two vectors are close when they have the same touch pattern
   (the paper: the distance is infinite when one of the measurements is None) and every
   touching sensor's locations are within ``position_tol`` and its normals within
   ``angle_tol``. Leader clustering: the most probable unassigned cell (under the initial
   belief's Gaussian over offsets) starts a cluster and takes every unassigned cell close
   to it, so each cluster is represented by its most likely observation, as in the paper.
   The arm's position at contact (φ) and the swept path (ψ) are ignored, as in the paper.
2. **Pruning.** Clusters with less than ``prune`` probability (0.1 %) under each of the
   three reference uncertainty levels are dropped: the initial (diffuse) Gaussian, an
   intermediate one with its standard deviations divided by 5, and a focused one of one
   grid step per axis (the paper: "quite small"; it gives no number). A reference level's
   probability of a cluster is the mass of the offsets e whose nominal observation is in
   it, e ~ N(0, diag σ²): the WRT run at the MAP pose of a belief centred on the truth.
3. **Belief-dependent agglomeration** (on the initial belief only, as in the paper):
   clusters whose posteriors from the initial belief have similar entropy and variances,
   d = |ΔH| + Σ_r |ΔV_r| with V_r in grid cells² (the paper's metric mixes m² and rad²
   with nats; cells make the terms comparable), are merged by average-linkage
   agglomerative clustering until ``merge_fraction`` of them remain (the paper: this
   "cuts the number of clusters in half"). A merged group's probability at a search node
   is the sum of its members'; its successor belief is that of its most likely member
   there (``lookahead``).
4. **Belief-dependent sub-sampling** happens at each search node (``lookahead``): the
   most likely groups whose summed probability exceeds ``keep_mass`` (0.5).

Offsets whose observation was pruned carry the label -1: no branch is grown for them, so
the cluster masses at a node sum to at most 1.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manipcli.tactile.grid import GridSpec, wrap_theta

__all__ = ["ClusterParams", "ReducedObservations", "build", "cluster_table", "reference_sigmas"]


@dataclass(frozen=True)
class ClusterParams:
    """Parameters of the reduced observation space (defaults: the paper's, or ours).

    position_tol (m), angle_tol (rad): how close two contact locations / normals must be
    to share a cluster (ours: about twice the fingertip sensor's σ of 5 mm, and its σ of
    30°). prune: clusters below this probability under every reference level are dropped
    (the paper: 0.1 %). intermediate_factor: the intermediate level's σ is the initial σ
    divided by it (the paper: 5). merge_fraction: the share of clusters the belief-
    dependent agglomeration keeps (the paper: half). keep_mass: per search node, the most
    likely groups whose summed probability exceeds it are branched on (the paper: 0.5).
    """

    position_tol: float = 0.01
    angle_tol: float = math.radians(30.0)
    prune: float = 1e-3
    intermediate_factor: float = 5.0
    merge_distance: float = 1.0
    keep_mass: float = 0.5


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class ReducedObservations:
    """The reduced observation space of one WRT over its table's offset grid.

    labels: (N,) int32, the cluster of each table cell's nominal observation (flat index
    (i·ny + j)·nθ + k of the table grid), -1 where it was pruned.
    group: (n_clusters,) int32, the merged group of each cluster (0..n_groups-1).
    representative: (n_clusters,) int64, the table cell of each cluster's representative
    (its most likely observation).
    info: JSON-ready counts (raw clusters, kept, groups, pruned mass).
    """

    wrt: str
    grid: GridSpec
    labels: np.ndarray
    group: np.ndarray
    representative: np.ndarray
    info: dict[str, Any] = field(default_factory=dict)

    @property
    def n_clusters(self) -> int:
        return len(self.group)

    @property
    def n_groups(self) -> int:
        return int(self.group.max()) + 1 if len(self.group) else 0


def reference_sigmas(
    sigma: Sequence[float], grid: GridSpec, factor: float = 5.0
) -> list[tuple[float, float, float]]:
    """The three reference uncertainty levels (σx m, σy m, σθ rad): initial, initial /
    ``factor``, and focused (one grid step per axis; θ 0 on a C∞ grid)."""
    s0 = tuple(float(v) for v in sigma)
    mid = tuple(v / factor for v in s0)
    focused = (grid.step[0], grid.step[1], grid.step[2] if grid.n[2] > 1 else 0.0)
    return [s0, mid, focused]  # type: ignore[list-item]


def _offset_prior(grid: GridSpec, sigma: Sequence[float]) -> np.ndarray:
    """(N,) the Gaussian N(0, diag σ²) over the offsets of ``grid`` (cell masses)."""
    from manipcli.tactile.belief import initial_belief

    return initial_belief(grid, np.zeros(3), sigma).p.ravel()


def _observation_keys(table: Any) -> tuple[np.ndarray, np.ndarray]:
    """(N,) int pattern id of each cell and (n_patterns, S + 1) bool patterns.

    A pattern is (the guarded move stopped on contact, which sensors touch).
    """
    N = table.grid.size
    touch = np.asarray(table.sensor_touch, dtype=bool).reshape(N, -1)
    stopped = np.isfinite(np.asarray(table.first_contact_u, dtype=float)).reshape(N, 1)
    bits = np.concatenate([stopped, touch], axis=1)
    patterns, inverse = np.unique(bits, axis=0, return_inverse=True)
    return inverse.reshape(-1), patterns


def cluster_table(
    table: Any, prior: np.ndarray, params: ClusterParams | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Leader clustering of a table's contact observation vectors (step 1).

    prior: (N,) float, the probability of each table cell; cells are taken in decreasing
    order of it (ties by index), so a cluster's leader is its most likely observation.
    Returns labels (N,) int32 (0..n-1, clusters numbered in order of their leaders'
    probability) and representative (n,) int64, each cluster's leader cell.
    """
    params = params or ClusterParams()
    N = table.grid.size
    keys, patterns = _observation_keys(table)
    S = patterns.shape[1] - 1
    points = np.asarray(table.sensor_points, dtype=np.float64).reshape(N, S, 3)
    normals = np.asarray(table.sensor_normals, dtype=np.float64).reshape(N, S, 3)
    nrm = np.linalg.norm(normals, axis=-1, keepdims=True)
    normals = normals / np.where(nrm > 0, nrm, 1.0)
    cos_tol = math.cos(params.angle_tol)
    tol2 = params.position_tol**2
    order = np.lexsort((np.arange(N), -np.asarray(prior, dtype=float)))  # most likely first
    labels = np.full(N, -1, dtype=np.int64)
    leaders: list[int] = []
    for pid in range(len(patterns)):
        members = order[keys[order] == pid]  # this pattern's cells, most likely first
        sensors = np.flatnonzero(patterns[pid, 1:])
        if len(sensors) == 0:  # nothing touches: one observation
            labels[members] = len(leaders)
            leaders.append(int(members[0]))
            continue
        P = points[members][:, sensors]  # (m, s, 3)
        Nn = normals[members][:, sensors]
        free = np.ones(len(members), dtype=bool)
        start = 0
        while True:
            while start < len(members) and not free[start]:
                start += 1
            if start == len(members):
                break
            rest = np.flatnonzero(free[start:]) + start
            d2 = ((P[rest] - P[start]) ** 2).sum(axis=-1)  # (r, s)
            cos = (Nn[rest] * Nn[start]).sum(axis=-1)
            near = rest[np.all((d2 <= tol2) & (cos >= cos_tol), axis=1)]
            labels[members[near]] = len(leaders)
            free[near] = False
            leaders.append(int(members[start]))
    # renumber by the leaders' probability (patterns were visited in pattern order)
    rep = np.asarray(leaders, dtype=np.int64)
    rank = np.lexsort((rep, -np.asarray(prior, dtype=float)[rep]))
    new = np.empty(len(rep), dtype=np.int64)
    new[rank] = np.arange(len(rep))
    return new[labels].astype(np.int32), rep[rank]


def _moments(grid: GridSpec, cells: np.ndarray, p: np.ndarray) -> np.ndarray:
    """(4,) entropy (nats) and variances along x, y, θ in cells² of a sparse belief.

    cells: (m,) flat indices of ``grid``; p: (m,) probabilities summing to 1. θ deviations
    are taken from the most likely cell's θ, wrapped when the θ axis tiles its period.
    """
    ny, nt = grid.n[1], grid.n[2]
    ij, k = np.divmod(cells, nt)
    i, j = np.divmod(ij, ny)
    q = p[p > 0]
    out = np.empty(4)
    out[0] = float(-(q * np.log(q)).sum())
    for a, idx in ((1, i), (2, j)):
        mu = float(p @ idx)
        out[a] = float(p @ (idx - mu) ** 2)
    kt = k.astype(float)
    if grid.theta_wraps and nt > 1:
        k0 = float(k[int(np.argmax(p))])
        kt = wrap_theta(kt - k0, float(nt))
    mu = float(p @ kt)
    out[3] = float(p @ (kt - mu) ** 2)
    return out


def _merge_groups(features: np.ndarray, distance: float) -> np.ndarray:
    """Average-linkage agglomeration (cityblock) of (n, 4) features, merging while the
    linkage distance is at most ``distance``; (n,) int labels numbered by first member."""
    n = len(features)
    if n <= 1 or distance <= 0:
        return np.arange(n)
    from scipy.cluster.hierarchy import fcluster, linkage

    Z = linkage(features, method="average", metric="cityblock")
    raw = fcluster(Z, t=distance, criterion="distance")
    _, first, inverse = np.unique(raw, return_index=True, return_inverse=True)
    order = np.argsort(np.argsort(first))  # groups numbered by their first member
    return order[inverse]


def build(
    tables: Mapping[str, Any],
    initial_belief: Any,
    params: ClusterParams | None = None,
    sigma: Sequence[float] | None = None,
) -> dict[str, ReducedObservations]:
    """The reduced observation space of every WRT (steps 1-3 of the module docstring).

    tables: WRT name -> its ``ObservationTable`` (same grid steps as the belief);
    initial_belief: the run's initial ``Belief`` (its MAP pose is where every WRT is
    evaluated for the agglomeration); sigma: the initial uncertainty (σx, σy, σθ), by
    default the standard deviations of ``initial_belief``.
    """
    from manipcli.tactile.lookahead import MapGeometry, SparseBelief

    params = params or ClusterParams()
    if sigma is None:
        sigma = tuple(float(v) for v in np.sqrt(initial_belief.variances()))
    out: dict[str, ReducedObservations] = {}
    root = SparseBelief.from_belief(initial_belief)
    for name in sorted(tables):
        table = tables[name]
        tg = table.grid
        levels = reference_sigmas(sigma, tg, params.intermediate_factor)
        priors = [_offset_prior(tg, s) for s in levels]
        labels, rep = cluster_table(table, priors[0], params)
        n_raw = len(rep)
        mass = np.stack([np.bincount(labels, weights=pr, minlength=n_raw) for pr in priors])
        keep = mass.max(axis=0) >= params.prune
        new_id = np.full(n_raw, -1, dtype=np.int64)
        new_id[keep] = np.arange(int(keep.sum()))
        labels = new_id[labels].astype(np.int32)
        rep = rep[keep]
        n = len(rep)
        # belief-dependent agglomeration on the initial belief, at its MAP pose
        geometry = MapGeometry(initial_belief.grid, tg)
        idx = geometry.table_index(root)
        lab = labels.take(idx)
        masses = np.bincount(lab[lab >= 0], weights=root.p[lab >= 0], minlength=n)
        live = np.flatnonzero(masses > 0)
        feats = np.empty((len(live), 4))
        for r, c in enumerate(live):
            sel = lab == c
            feats[r] = _moments(initial_belief.grid, root.cells[sel], root.p[sel] / masses[c])
        group = np.full(n, -1, dtype=np.int64)
        merged = _merge_groups(feats, params.merge_distance)
        group[live] = merged
        dead = np.flatnonzero(masses <= 0)
        start = int(merged.max()) + 1 if len(merged) else 0
        group[dead] = start + np.arange(len(dead))
        out[name] = ReducedObservations(
            wrt=name,
            grid=tg,
            labels=labels,
            group=group.astype(np.int32),
            representative=rep,
            info={
                "raw_clusters": int(n_raw),
                "clusters": int(n),
                "groups": int(group.max()) + 1 if n else 0,
                "pruned_mass": [round(float(m[~keep].sum()), 6) for m in mass],
                "levels": [[round(float(v), 6) for v in s] for s in levels],
            },
        )
    return out
