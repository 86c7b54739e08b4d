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
3. **Observation model over clusters.** Pr(z | e), the probability that a WRT run at
   offset e yields an observation of cluster z: the sensor model of section 4.3.1 (Gaussians
   on each reading's location and normal angle, σ by sensor kind) evaluated between e's
   nominal observation and z's representative, for clusters of e's touch pattern (others:
   0), normalised over the kept clusters plus e's own cluster when that was pruned (its
   share is the pruned mass); each offset keeps its ``top_k`` most likely clusters. Soft,
   so that offsets whose observations differ by less than the sensor noise are not told
   apart by the lookahead (hard cluster membership made repeated goal grasps look decisive).
4. **Belief-dependent agglomeration** (on the initial belief only, as in the paper):
   clusters whose posteriors from the initial belief have similar entropy and variances,
   d = |ΔH| + Σ_r |ΔV_r| with V_r in grid cells² (the paper's metric mixes m² and rad²
   with nats; cells make the terms comparable), are merged by average-linkage
   agglomerative clustering up to a linkage distance ``merge_distance`` (the paper reports
   that this "cuts the number of clusters in half"). A merged group's probability at a
   search node is the sum of its members'; its successor belief is that of its most likely
   member there (``lookahead``).
5. **Belief-dependent sub-sampling** happens at each search node (``lookahead``): the
   most likely groups whose summed probability exceeds ``keep_mass`` (0.5).

Offsets whose observation was pruned carry the label -1, and their pruned share of Pr(z | e)
belongs to no branch, so the cluster masses at a node sum to at most 1.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from manipcli.tactile.grid import GridSpec, wrap_theta

__all__ = [
    "ClusterParams",
    "ReducedObservations",
    "build",
    "cached_build",
    "cluster_likelihood",
    "cluster_table",
    "reference_sigmas",
    "sensor_kind",
]


@dataclass(frozen=True)
class ClusterParams:
    """Parameters of the reduced observation space (defaults: the paper's, or ours).

    position_tol (m), angle_tol (rad): how close two contact locations / normals must be
    to share a cluster (ours: about twice the fingertip sensor's σ of 5 mm, and its σ of
    30°). prune: clusters below this probability under every reference level are dropped
    (the paper: 0.1 %). intermediate_factor: the intermediate level's σ is the initial σ
    divided by it (the paper: 5). merge_distance: the average-linkage distance up to which
    the belief-dependent agglomeration merges clusters. keep_mass: per search node, the most
    likely groups whose summed probability exceeds it are branched on (the paper: 0.5).
    sigma_position, sigma_angle: the sensor model's σ per sensor kind (section 4.3.1), for
    Pr(z | e); top_k: the clusters kept per offset in Pr(z | e); pad_locations: compare
    pads' locations and normals too (default: a pad counts only as touching or not).
    """

    position_tol: float = 0.01
    angle_tol: float = math.radians(30.0)
    prune: float = 1e-3
    intermediate_factor: float = 5.0
    merge_distance: float = 1.0
    keep_mass: float = 0.5
    sigma_position: Mapping[str, float] = field(
        default_factory=lambda: {"fingertip": 0.005, "pad": 0.01}
    )
    sigma_angle: Mapping[str, float] = field(
        default_factory=lambda: {"fingertip": math.radians(30.0), "pad": math.radians(90.0)}
    )
    top_k: int = 3
    pad_locations: bool = False


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class ReducedObservations:
    """The reduced observation space of one WRT over its table's offset grid.

    labels: (N,) int32, the cluster of each table cell's nominal observation (flat index
    (i·ny + j)·nθ + k of the table grid), -1 where it was pruned.
    top_cluster, top_prob: (N, K) int32 and float32, Pr(z | e) of each table cell's K most
    likely clusters (-1 and 0 pad), summing to at most 1 per cell.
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
    top_cluster: np.ndarray
    top_prob: np.ndarray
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
    if bits.shape[1] > 62:  # pragma: no cover - no hand has that many sensors
        patterns, inverse = np.unique(bits, axis=0, return_inverse=True)
        return inverse.reshape(-1), patterns
    # one integer per pattern: a 1-D unique is far faster than np.unique(axis=0)
    code = bits.astype(np.int64) @ (np.int64(1) << np.arange(bits.shape[1], dtype=np.int64))
    codes, inverse = np.unique(code, return_inverse=True)
    patterns = ((codes[:, None] >> np.arange(bits.shape[1])) & 1).astype(bool)
    return inverse.reshape(-1), patterns


def _located(table: Any, params: ClusterParams, kinds: Mapping[str, str] | None) -> np.ndarray:
    """(S,) bool: the sensors whose contact location and normal are compared (fingertips;
    pads too with ``pad_locations``). A pad senses contact, not where (section 4.3.1): its
    "location" is its own centre, so comparing two of them compares finger angles."""
    S = np.asarray(table.sensor_touch).shape[-1]
    names = tuple(table.sensors) or tuple(f"s{i}" for i in range(S))
    kind = [(kinds or {}).get(n, sensor_kind(n)) for n in names]
    return np.array([k == "fingertip" or params.pad_locations for k in kind], dtype=bool)


def cluster_table(
    table: Any,
    prior: np.ndarray,
    params: ClusterParams | None = None,
    kinds: Mapping[str, str] | None = None,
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
    located = _located(table, params, kinds)
    cos_tol = math.cos(params.angle_tol)
    tol2 = params.position_tol**2
    order = np.lexsort((np.arange(N), -np.asarray(prior, dtype=float)))  # most likely first
    labels = np.full(N, -1, dtype=np.int64)
    leaders: list[int] = []
    for pid in range(len(patterns)):
        members = order[keys[order] == pid]  # this pattern's cells, most likely first
        sensors = np.flatnonzero(patterns[pid, 1:] & located)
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


def sensor_kind(name: str) -> str:
    """The kind of a sensor from its name, as the hands name them: "…tip" fingertip F/T
    sensors, everything else a contact pad."""
    return "fingertip" if name.endswith("tip") else "pad"


def cluster_likelihood(
    table: Any,
    labels: np.ndarray,
    raw_labels: np.ndarray,
    raw_rep: np.ndarray,
    raw_keep: np.ndarray,
    params: ClusterParams | None = None,
    kinds: Mapping[str, str] | None = None,
    chunk: int = 2048,
) -> tuple[np.ndarray, np.ndarray]:
    """Pr(z | e) of the kept clusters (step 3): (N, K) int32 clusters and float32 probs.

    labels: (N,) kept cluster of each cell (-1 pruned); raw_labels, raw_rep, raw_keep: the
    clusters before pruning (labels, representatives, whether kept, in the same order as
    the kept ones). kinds: sensor name -> "fingertip" | "pad" (default ``sensor_kind``).
    """
    params = params or ClusterParams()
    N = table.grid.size
    K = params.top_k
    keys, patterns = _observation_keys(table)
    S = patterns.shape[1] - 1
    points = np.asarray(table.sensor_points, dtype=np.float64).reshape(N, S, 3)
    normals = np.asarray(table.sensor_normals, dtype=np.float64).reshape(N, S, 3)
    nrm = np.linalg.norm(normals, axis=-1, keepdims=True)
    normals = normals / np.where(nrm > 0, nrm, 1.0)
    names = tuple(table.sensors) or tuple(f"s{i}" for i in range(S))
    kind = [(kinds or {}).get(n, sensor_kind(n)) for n in names]
    located = _located(table, params, kinds)
    wp = np.array([0.5 / params.sigma_position[k] ** 2 for k in kind])
    wa = np.array([0.5 / params.sigma_angle[k] ** 2 for k in kind])
    kept_rep = raw_rep[raw_keep]  # kept cluster z -> its representative cell
    top_c = np.full((N, K), -1, dtype=np.int32)
    top_p = np.zeros((N, K), dtype=np.float32)
    for pid in range(len(patterns)):
        cells = np.flatnonzero(keys == pid)
        zs = np.flatnonzero(keys[kept_rep] == pid)  # kept clusters of this pattern
        if len(zs) == 0:
            continue
        sensors = np.flatnonzero(patterns[pid, 1:] & located)
        reps = kept_rep[zs]
        for start in range(0, len(cells), chunk):
            e = cells[start : start + chunk]
            # columns: the pattern's kept clusters, then e's own raw cluster's leader
            own = raw_rep[raw_labels[e]]
            logl = np.zeros((len(e), len(zs) + 1))
            for s_ in sensors:
                pe, ne = points[e, s_], normals[e, s_]
                for col, other in ((slice(0, len(zs)), reps), (slice(len(zs), None), None)):
                    if other is None:
                        d2 = ((pe - points[own, s_]) ** 2).sum(-1)[:, None]
                        cos = (ne * normals[own, s_]).sum(-1)[:, None]
                    else:
                        d2 = ((pe[:, None] - points[other, s_][None]) ** 2).sum(-1)
                        cos = (ne[:, None] * normals[other, s_][None]).sum(-1)
                    ang = np.arccos(np.clip(cos, -1.0, 1.0))
                    logl[:, col] -= wp[s_] * d2 + wa[s_] * ang * ang
            # the own cluster counts only when pruned (else it is one of the columns)
            own_kept = raw_keep[raw_labels[e]]
            logl[own_kept, -1] = -np.inf
            logl -= logl.max(axis=1, keepdims=True)
            prob = np.exp(logl)
            prob /= prob.sum(axis=1, keepdims=True)
            prob = prob[:, :-1]
            k = min(K, len(zs))
            best = np.argsort(-prob, axis=1, kind="stable")[:, :k]
            top_c[e, :k] = zs[best]
            top_p[e, :k] = np.take_along_axis(prob, best, axis=1)
    top_p[top_p < 1e-6] = 0.0
    top_c[top_p == 0] = -1
    return top_c, top_p


def build(
    tables: Mapping[str, Any],
    initial_belief: Any,
    params: ClusterParams | None = None,
    sigma: Sequence[float] | None = None,
    sensor_kinds: Mapping[str, str] | None = None,
    observation: Any = None,
) -> dict[str, ReducedObservations]:
    """The reduced observation space of every WRT (steps 1-3 of the module docstring).

    tables: WRT name -> its ``ObservationTable`` (same grid steps as the belief);
    initial_belief: the run's initial ``Belief`` (its MAP pose is where every WRT is
    evaluated for the agglomeration); sigma: the initial uncertainty (σx, σy, σθ), by
    default the standard deviations of ``initial_belief``; sensor_kinds: sensor name ->
    kind (default ``sensor_kind``); observation: the belief update's ``ObservationParams``,
    whose σ per sensor kind then replace ``params``' (so that the lookahead's sensor is as
    sharp as the update's, e.g. after ``episode.grid_observation_params`` widened it).
    """
    from manipcli.tactile.lookahead import MapGeometry, SparseBelief

    params = params or ClusterParams()
    if observation is not None:
        params = dataclasses.replace(
            params,
            sigma_position={**params.sigma_position, **dict(observation.sigma_position)},
            sigma_angle={**params.sigma_angle, **dict(observation.sigma_angle)},
        )
    if sigma is None:
        sigma = tuple(float(v) for v in np.sqrt(initial_belief.variances()))
    out: dict[str, ReducedObservations] = {}
    root = SparseBelief.from_belief(initial_belief)
    for name in sorted(tables):
        table = tables[name]
        tg = table.grid
        levels = reference_sigmas(sigma, tg, params.intermediate_factor)
        priors = [_offset_prior(tg, s) for s in levels]
        raw_labels, raw_rep = cluster_table(table, priors[0], params, sensor_kinds)
        n_raw = len(raw_rep)
        mass = np.stack([np.bincount(raw_labels, weights=pr, minlength=n_raw) for pr in priors])
        keep = mass.max(axis=0) >= params.prune
        new_id = np.full(n_raw, -1, dtype=np.int64)
        new_id[keep] = np.arange(int(keep.sum()))
        labels = new_id[raw_labels].astype(np.int32)
        rep = raw_rep[keep]
        n = len(rep)
        top_c, top_p = cluster_likelihood(
            table, labels, raw_labels, raw_rep, keep, params, sensor_kinds
        )
        # belief-dependent agglomeration on the initial belief, at its MAP pose
        geometry = MapGeometry(initial_belief.grid, tg)
        idx = geometry.table_index(root)
        cl, lk = top_c[idx], top_p[idx].astype(float) * root.p[:, None]
        masses = np.bincount(cl[cl >= 0], weights=lk[cl >= 0], minlength=n)
        live = np.flatnonzero(masses > 0)
        feats = np.empty((len(live), 4))
        for r, c in enumerate(live):
            w = np.where(cl == c, lk, 0.0).sum(axis=1)
            sel = w > 0
            feats[r] = _moments(initial_belief.grid, root.cells[sel], w[sel] / masses[c])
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
            top_cluster=top_c,
            top_prob=top_p,
            info={
                "raw_clusters": int(n_raw),
                "clusters": int(n),
                "groups": int(group.max()) + 1 if n else 0,
                "pruned_mass": [round(float(m[~keep].sum()), 6) for m in mass],
                "levels": [[round(float(v), 6) for v in s] for s in levels],
            },
        )
    return out


# ---------------------------------------------------------------- cache on disk


def _space_key(
    tables: Mapping[str, Any], initial_belief: Any, params: ClusterParams, sigma, observation
) -> str:
    """sha256 over everything ``build`` reads: the tables' input hashes, the initial
    belief, the parameters and the source of this module and of the lookahead (so a
    changed algorithm never meets an old cache)."""
    import hashlib
    import json
    from pathlib import Path

    from manipcli.tactile import lookahead

    h = hashlib.sha256()
    for module in (__file__, lookahead.__file__):
        h.update(Path(module).read_bytes())
    g = initial_belief.grid
    doc = {
        "tables": sorted((name, str(t.input_hash)) for name, t in tables.items()),
        "grid": [list(g.n), list(g.step), float(g.theta_period)],
        "origin": [float(v) for v in initial_belief.origin],
        "sigma": None if sigma is None else [float(v) for v in sigma],
        "params": dataclasses.asdict(params),
        "observation": None
        if observation is None
        else [dict(observation.sigma_position), dict(observation.sigma_angle)],
    }
    h.update(json.dumps(doc, sort_keys=True, default=str).encode())
    p = np.ascontiguousarray(initial_belief.p)
    h.update(str(p.dtype).encode() + str(p.shape).encode() + p.tobytes())
    return h.hexdigest()


_ARRAYS = ("labels", "group", "representative", "top_cluster", "top_prob")


def cached_build(
    folder: Any,
    tables: Mapping[str, Any],
    initial_belief: Any,
    params: ClusterParams | None = None,
    sigma: Sequence[float] | None = None,
    observation: Any = None,
) -> dict[str, ReducedObservations]:
    """``build``, kept in ``folder`` as ``space-<key>.npz`` (no pickles) and read from
    there while nothing it depends on changes (``_space_key``): every worker of every run
    on the same tables and initial belief builds it once between them."""
    import json
    from pathlib import Path

    from manipcli import atomic

    params = params or ClusterParams()
    key = _space_key(tables, initial_belief, params, sigma, observation)
    path = Path(folder) / f"space-{key[:20]}.npz"
    if path.exists():
        try:
            with np.load(path, allow_pickle=False) as z:
                if str(z["key"]) == key:
                    return {
                        name: ReducedObservations(
                            wrt=name,
                            grid=tables[name].grid,
                            **{a: z[f"{name}/{a}"] for a in _ARRAYS},
                            info=json.loads(str(z[f"{name}/info"])),
                        )
                        for name in sorted(tables)
                    }
        except (OSError, KeyError, ValueError):
            pass  # unreadable or another build's: build it again
    space = build(tables, initial_belief, params, sigma, observation=observation)
    arrays: dict[str, np.ndarray] = {"key": np.array(key)}
    for name, r in space.items():
        for a in _ARRAYS:
            arrays[f"{name}/{a}"] = getattr(r, a)
        arrays[f"{name}/info"] = np.array(json.dumps(r.info))
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic.replacing(path, "wb") as fh:
        np.savez(fh, **arrays)
    return space
