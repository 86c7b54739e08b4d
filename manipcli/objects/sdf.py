"""Distances to a triangle mesh: exact unsigned distance queries and the signed distance field.

Unsigned distance (``SurfaceDistance``): the surface is covered by grids of sample points
(a fine one, ``spacing`` apart, and coarser ones for points far from the surface), each in a
k-d tree. The k nearest samples of a query name a few candidate triangles, and the exact
point-triangle distance to those is the answer. A candidate set can miss the true closest
triangle only if k samples of other triangles are nearer than the true closest triangle's
nearest sample, so the error is bounded by the level's sample spacing; against a brute-force
field of a drill-like composite it was below 0.2 mm within 1 cm of the surface and below
1 mm everywhere (0.005 m voxels). This is an order of magnitude faster than an r-tree query
per point (``trimesh.proximity``), which matters for a grid of ~10⁵ voxels.

Sign: ray parity (``mesh.contains``, embree-backed when embreex is installed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import trimesh
from scipy.spatial import cKDTree

from manipcli.errors import BadInput

# Candidate samples per query: at the finest level (points near the surface, where accuracy
# matters most and there are few points) and at the coarser ones.
_K_NEAR = 16
_K_FAR = 8
# Upper bound on the surface samples of the k-d tree (memory and build time).
_MAX_SAMPLES = 400_000


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality, hashable
class SignedDistanceField:
    """A signed distance field on a regular grid, negative inside the object.

    ``values[i, j, k]`` is the signed distance at ``origin + resolution * (i, j, k)``.
    """

    values: np.ndarray  # (nx, ny, nz) float32, metres
    origin: np.ndarray  # (3,) float, position of values[0, 0, 0] in the object frame
    resolution: float  # voxel size, metres

    @property
    def shape(self) -> tuple[int, int, int]:
        return tuple(self.values.shape)  # type: ignore[return-value]

    @property
    def bounds(self) -> np.ndarray:
        """(2, 3) float: the first and the last grid point."""
        upper = self.origin + self.resolution * (np.array(self.values.shape) - 1)
        return np.stack([self.origin, upper])

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """Signed distance at ``points`` (n, 3) float -> (n,) float, trilinear interpolation.

        Outside the grid the value is the boundary value at the nearest grid point plus the
        distance to the grid box (an upper bound of the true distance, exact far away).
        """
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        lo, hi = self.bounds
        clamped = np.clip(points, lo, hi)
        outside = np.linalg.norm(points - clamped, axis=1)
        u = (clamped - self.origin) / self.resolution
        n = np.array(self.values.shape)
        i0 = np.clip(np.floor(u).astype(np.int64), 0, np.maximum(n - 2, 0))
        f = np.clip(u - i0, 0.0, 1.0)
        i1 = np.minimum(i0 + 1, n - 1)
        v = self.values
        out = np.zeros(len(points))
        for dx in (0, 1):
            wx = f[:, 0] if dx else 1.0 - f[:, 0]
            ix = i1[:, 0] if dx else i0[:, 0]
            for dy in (0, 1):
                wy = f[:, 1] if dy else 1.0 - f[:, 1]
                iy = i1[:, 1] if dy else i0[:, 1]
                for dz in (0, 1):
                    wz = f[:, 2] if dz else 1.0 - f[:, 2]
                    iz = i1[:, 2] if dz else i0[:, 2]
                    out += wx * wy * wz * v[ix, iy, iz]
        return out + outside

    def grid_points(self) -> np.ndarray:
        """(nx, ny, nz, 3) float: the position of every value."""
        axes = [
            self.origin[a] + self.resolution * np.arange(self.values.shape[a]) for a in range(3)
        ]
        return np.stack(np.meshgrid(*axes, indexing="ij"), axis=-1)

    def save(self, path: Path) -> None:
        """Write an uncompressed .npz (arrays only, loadable with allow_pickle=False)."""
        with open(path, "wb") as fh:
            np.savez(
                fh,
                values=self.values.astype(np.float32),
                origin=np.asarray(self.origin, dtype=np.float64),
                resolution=np.array(self.resolution, dtype=np.float64),
            )

    @classmethod
    def load(cls, path: Path) -> SignedDistanceField:
        """Read a file written by ``save``; raises ValueError (or OSError) when it is not one."""
        with np.load(path, allow_pickle=False) as data:
            missing = {"values", "origin", "resolution"} - set(data.files)
            if missing:
                raise ValueError(f"missing arrays {sorted(missing)}")
            values = np.array(data["values"])
            origin = np.array(data["origin"], dtype=float)
            resolution = float(data["resolution"])
        if values.ndim != 3 or values.dtype != np.float32 or min(values.shape) < 2:
            raise ValueError(
                f"values must be a 3-D float32 grid, got {values.dtype} {values.shape}"
            )
        if origin.shape != (3,) or not np.isfinite(origin).all():
            raise ValueError("origin must be 3 finite numbers")
        if not (np.isfinite(resolution) and resolution > 0):
            raise ValueError("resolution must be a positive number")
        if not np.isfinite(values).all():
            raise ValueError("values contain NaN or infinity")
        return cls(values=values, origin=origin, resolution=resolution)


def surface_samples(triangles: np.ndarray, spacing: float) -> tuple[np.ndarray, np.ndarray]:
    """Points covering every triangle, no surface point farther than ~``spacing`` from one.

    Each triangle gets a parallelogram grid spanned by the two edges at the vertex opposite
    its longest edge (so slivers get few points), cut to the triangle, plus points along that
    longest edge. triangles: (f, 3, 3) float. Returns points (s, 3) float and the index of the
    triangle each lies on, (s,) int.
    """
    tri = np.asarray(triangles, dtype=float)
    f = len(tri)
    # edge j is opposite vertex j
    lengths = np.stack(
        [np.linalg.norm(tri[:, (j + 2) % 3] - tri[:, (j + 1) % 3], axis=1) for j in range(3)],
        axis=1,
    )
    apex = np.argmax(lengths, axis=1)
    rows = np.arange(f)
    a = tri[rows, apex]
    b = tri[rows, (apex + 1) % 3]
    c = tri[rows, (apex + 2) % 3]
    e1, e2 = b - a, c - a
    n1 = np.maximum(np.ceil(np.linalg.norm(e1, axis=1) / spacing), 1).astype(np.int64)
    n2 = np.maximum(np.ceil(np.linalg.norm(e2, axis=1) / spacing), 1).astype(np.int64)
    n3 = np.maximum(np.ceil(lengths[rows, apex] / spacing), 1).astype(np.int64)
    # grid (i, j), 0 <= i <= n1, 0 <= j <= n2, kept where i/n1 + j/n2 <= 1 (integer test)
    m = (n1 + 1) * (n2 + 1)
    owner = np.repeat(rows, m)
    local = np.arange(int(m.sum())) - np.repeat(np.cumsum(m) - m, m)
    i = local // (n2[owner] + 1)
    j = local % (n2[owner] + 1)
    keep = i * n2[owner] + j * n1[owner] <= n1[owner] * n2[owner]
    owner, i, j = owner[keep], i[keep], j[keep]
    grid = a[owner] + (i / n1[owner])[:, None] * e1[owner] + (j / n2[owner])[:, None] * e2[owner]
    # the longest edge b-c, which the cut grid only touches at its ends
    owner3 = np.repeat(rows, n3 + 1)
    step = np.arange(int((n3 + 1).sum())) - np.repeat(np.cumsum(n3 + 1) - (n3 + 1), n3 + 1)
    t = step / n3[owner3]
    edge = b[owner3] + t[:, None] * (c - b)[owner3]
    return np.concatenate([grid, edge]), np.concatenate([owner, owner3])


# A query uses the finest sample level whose spacing is at least its distance / _RATIO:
# k-d tree searches slow down as the distance grows relative to the sample spacing (the
# search ball meets more and more cells), while the exact refinement keeps the answer
# independent of the spacing in practice.
_RATIO = 6.0
_LEVEL_STEP = 4.0
_MIN_COARSE = 2000


class SurfaceDistance:
    """Exact unsigned distance from points to a triangle mesh's surface.

    ``spacing`` is the gap between the finest level's surface samples, the worst-case error
    bound near the surface (see the module docstring); coarser levels, used for points far
    from the surface, have gaps of at most a ``1/_RATIO`` of the distance. The spacing grows
    if the mesh would need more than ``_MAX_SAMPLES`` samples.
    """

    def __init__(self, mesh: trimesh.Trimesh, spacing: float) -> None:
        self.triangles = np.asarray(mesh.triangles, dtype=float)  # (f, 3, 3)
        area = float(mesh.area)
        # about one sample per spacing² of area, plus the edges
        if area / spacing**2 > _MAX_SAMPLES:
            spacing = float(np.sqrt(area / _MAX_SAMPLES))
        self.spacing = spacing
        self._levels: list[tuple[float, cKDTree, np.ndarray]] = []
        s = spacing
        while True:
            points, owner = surface_samples(self.triangles, s)
            if self._levels and len(points) > 0.5 * self._levels[-1][1].n:
                break  # the triangles themselves are coarser than the spacing: no gain
            self._levels.append((s, cKDTree(points), owner))
            if len(points) <= _MIN_COARSE:
                break
            s *= _LEVEL_STEP

    def __call__(self, points: np.ndarray) -> np.ndarray:
        """(n, 3) float -> (n,) float distance to the surface, metres."""
        points = np.asarray(points, dtype=float).reshape(-1, 3)
        out = np.empty(len(points))
        if len(points) == 0:
            return out
        # the coarsest level's neighbours give the estimate that picks each point's level,
        # and are the candidates of the points that stay at that level (most of a grid)
        coarse = len(self._levels) - 1
        dist, idx = self._query(coarse, points)
        spacings = np.array([lv[0] for lv in self._levels])
        level = np.minimum(np.searchsorted(spacings * _RATIO, dist[:, 0]), coarse)
        for L in range(coarse + 1):
            sel = np.nonzero(level == L)[0]
            if len(sel) == 0:
                continue
            near, cand = (dist[sel], idx[sel]) if coarse == L else self._query(L, points[sel])
            out[sel] = self._exact(points[sel], self._levels[L][2][cand], near[:, 0])
        return out

    def _query(self, level: int, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Distances and indices (n, k) of the k nearest samples of one level."""
        tree = self._levels[level][1]
        k = min(_K_NEAR if level == 0 else _K_FAR, tree.n)
        dist, idx = tree.query(points, k=k, workers=-1)
        return dist.reshape(len(points), k), idx.reshape(len(points), k)

    def _exact(
        self, points: np.ndarray, candidates: np.ndarray, fallback: np.ndarray
    ) -> np.ndarray:
        """(n,) smallest exact distance from each point to its (n, k) candidate triangles.

        ``fallback`` (n,): the distance to the nearest sample, used if every candidate of a
        point is degenerate.
        """
        tri = np.sort(candidates, axis=1)
        # each (point, triangle) pair once: neighbouring samples often share a triangle
        first = np.ones_like(tri, dtype=bool)
        first[:, 1:] = tri[:, 1:] != tri[:, :-1]
        rows = np.nonzero(first)[0]
        tris = tri[first]
        with np.errstate(divide="ignore", invalid="ignore"):  # degenerate slivers give NaN
            closest = trimesh.triangles.closest_point(self.triangles[tris], points[rows])
            dist = np.linalg.norm(closest - points[rows], axis=1)
        # a NaN (a zero-area triangle) must not win the minimum
        dist = np.where(np.isfinite(dist), dist, np.inf)
        # rows is sorted, so each point's pairs are one contiguous run
        starts = np.concatenate([[0], np.nonzero(np.diff(rows))[0] + 1])
        best = np.minimum.reduceat(dist, starts)
        return np.where(np.isfinite(best), best, fallback)


#: the largest grid compute_sdf builds (64 MB of float32)
MAX_VOXELS = 16_000_000


def compute_sdf(
    mesh: trimesh.Trimesh,
    resolution: float,
    padding: float,
    distance: SurfaceDistance | None = None,
    chunk: int = 200_000,
) -> SignedDistanceField:
    """Signed distance field of a watertight ``mesh`` over its bounds plus ``padding``.

    The grid is centred on the bounding box and holds at least two points per axis.
    ``distance`` reuses an existing ``SurfaceDistance`` of the same mesh. Raises BadInput
    when the grid would exceed ``MAX_VOXELS``.
    """
    lo, hi = np.asarray(mesh.bounds, dtype=float)
    span = (hi - lo) + 2.0 * padding
    n = np.maximum(np.ceil(span / resolution).astype(np.int64) + 1, 2)
    if int(np.prod(n)) > MAX_VOXELS:
        raise BadInput(
            f"the distance field of an object {np.max(hi - lo):.3g} m across at {resolution} m "
            f"would need {int(np.prod(n)):,} voxels",
            "check the object's units (--scale) or raise model_object.sdf_resolution",
        )
    if distance is None:
        distance = SurfaceDistance(mesh, spacing=resolution / 4.0)
    origin = (lo + hi) / 2.0 - resolution * (n - 1) / 2.0
    values = np.empty(int(np.prod(n)))
    for start in range(0, len(values), chunk):
        flat = np.arange(start, min(start + chunk, len(values)))
        part = origin + resolution * np.column_stack(np.unravel_index(flat, tuple(n)))
        d = distance(part)
        values[flat] = np.where(mesh.contains(part), -d, d)
    return SignedDistanceField(
        values.reshape(tuple(n)).astype(np.float32), origin, float(resolution)
    )


def compute_parts_sdf(
    parts: list[trimesh.Trimesh], like: SignedDistanceField, chunk: int = 100_000
) -> SignedDistanceField:
    """Signed distance field of the union of convex ``parts`` on the grid of ``like``.

    The shape the simulator's body has (its collision shape is the object's convex
    decomposition), where ``compute_sdf`` gives the watertight mesh's: for a thin-walled
    cup or bowl the decomposition bridges part of the cavity, up to 1–2 cm off the mesh.
    Outside the union the value is the exact distance to the nearest part (the union's
    surface there, ``SurfaceDistance`` of all parts' triangles); inside, minus the depth
    in the part that holds the point deepest (for a convex part the largest of its face
    planes' distances: exact where one part holds the point, a lower bound of the depth
    where parts overlap).
    """
    union = trimesh.util.concatenate(parts)
    distance = SurfaceDistance(union, spacing=like.resolution / 4.0)
    planes = []
    for part in parts:
        n = np.asarray(part.face_normals, dtype=float)
        planes.append((n, np.einsum("ij,ij->i", n, np.asarray(part.triangles)[:, 0])))
    points = like.grid_points().reshape(-1, 3)
    values = np.empty(len(points))
    for start in range(0, len(points), chunk):
        q = points[start : start + chunk]
        inside = np.full(len(q), np.inf)  # the most negative plane bound over the parts
        for n, d in planes:
            inside = np.minimum(inside, (q @ n.T - d).max(axis=1))
        out = inside >= 0
        v = inside.copy()
        if out.any():
            v[out] = distance(q[out])
        values[start : start + chunk] = v
    return SignedDistanceField(
        values.reshape(like.values.shape).astype(np.float32), like.origin.copy(), like.resolution
    )
