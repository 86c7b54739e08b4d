"""Perception of known objects on a work surface from registered depth and colour images.

The staged pipeline of the conveyor paper's section III, on the CPU:

1. **Back-projection** of every ``stride``-th pixel with world-frame rays precomputed for
   the camera (one multiply-add per pixel).
2. **Work surface** (III-B, ``estimate_surface``): a coarse-then-fine histogram of point
   heights above the floor finds the most populated band ``surface_band`` thick; its
   largest connected component in the image is the surface; a plane fitted to it gives
   the normal and height, and the principal axis of the inliers' xy covariance its
   direction (snapped to the nearest side of their minimum-area rectangle, and signed to
   agree with the belt direction), their spread its extents.
   Re-estimated every ``surface_period`` seconds of frame time; a new estimate is
   built completely, then swapped in with one assignment, and each frame reads the
   current one once at its start.
3. **Segmentation** (III-C): points not in the box above the surface are dropped.
4. **Clustering** along the surface direction: a histogram of the points' coordinate
   along it, split at empty stretches at least ``cluster_gap`` long.
5. **Coarse recognition**: per cluster, the hue and saturation of its saturated pixels
   and its extents; each object type's recogniser fires if the height, horizontal extent
   and hue agree with its model. No recogniser: the cluster stays unknown (early exit).
6. **Refined localization** (III-D, ``DistanceFieldLocalizer``): the pose (x, y, yaw) on
   the surface (x, y only for C∞ objects) minimising the sum over the cluster's points of
   the squared, truncated, trilinearly interpolated distance-field value, by scipy's
   trust-region least squares (``dogbox``, a dogleg method, or ``trf``) from the best of a
   batch of starting poses; accepted when the points' mean distance is small.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from typing import TYPE_CHECKING

import numpy as np
from scipy import ndimage
from scipy.optimize import least_squares

from manipcli.conveyor.camera import CameraModel, Frame

if TYPE_CHECKING:
    from manipcli.config import PerceptionConfig
    from manipcli.objects.model import ObjectModel
    from manipcli.objects.sdf import SignedDistanceField

TWO_PI = 2.0 * math.pi


# --------------------------------------------------------------------------------------
# Results


@dataclass(frozen=True)
class Detection:
    """A recognised, localized object in one frame (world frame, SI units)."""

    object: str  # recognised type (object model name)
    x: float
    y: float
    yaw: float  # in [-period/2, period/2); 0 for C∞ objects
    z: float  # the object frame's origin: on the surface
    t: float  # frame time, s
    mean_distance: float  # accepted localization residual, m
    n_points: int
    yaw_period: float = TWO_PI  # 2π / symmetry order; 0.0 for C∞


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class Surface:
    """The work surface: the plane ``normal · p = offset`` and its extent."""

    normal: np.ndarray  # (3,) float, unit, pointing up
    offset: float  # m
    direction: np.ndarray  # (2,) float, unit: principal axis in the world xy-plane
    center: np.ndarray  # (2,) float: xy centre of the extent
    half_extents: np.ndarray  # (2,) float: half length along direction, half width across
    t: float  # frame time of the estimate, s
    n_inliers: int

    def height(self, points: np.ndarray) -> np.ndarray:
        """(..., 3) points -> (...) height above the plane, m."""
        return points @ self.normal - self.offset

    def z_at(self, x: float, y: float) -> float:
        """Height z of the plane at world (x, y)."""
        n = self.normal
        return float((self.offset - n[0] * x - n[1] * y) / n[2])


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class Cluster:
    """A cluster of points above the surface and its coarse summary."""

    centroid: np.ndarray  # (3,) float
    n_points: int
    height: float  # top above the surface, m
    extent: float  # largest horizontal extent seen, m
    hue: float  # circular mean hue of the saturated pixels, rad in [0, 2π); NaN if none
    saturation: float  # mean saturation of all its pixels
    candidates: tuple[str, ...]  # object types whose coarse recogniser fired
    object: str | None  # accepted type, None if unknown


@dataclass(frozen=True, eq=False)  # arrays inside: identity equality
class PerceptionResult:
    """What ``Perception.process`` found in one frame.

    ``points`` (n, 3) float and ``colors`` (n, 3) uint8: the frame's valid points at twice
    the processing stride, for logging; computed on first access (a frame that is not
    logged does not pay for them).
    """

    t: float
    detections: list[Detection]
    clusters: list[Cluster]
    surface: Surface | None
    timings_ms: dict[str, float]
    _depth: np.ndarray = field(repr=False)  # (h'', w'') float32
    _rgb: np.ndarray = field(repr=False)  # (h'', w'', 3) uint8
    _rays: np.ndarray = field(repr=False)  # (h'', w'', 3) float
    _origin: np.ndarray = field(repr=False)  # (3,) float

    @cached_property
    def _valid(self) -> np.ndarray:
        return np.isfinite(self._depth)

    @cached_property
    def points(self) -> np.ndarray:
        v = self._valid
        return self._origin + self._depth[v][:, None].astype(float) * self._rays[v]

    @cached_property
    def colors(self) -> np.ndarray:
        return self._rgb[self._valid]


@dataclass(frozen=True)
class Localization:
    """The outcome of one distance-field localization."""

    x: float
    y: float
    yaw: float
    mean_distance: float  # mean truncated distance of the points at the optimum, m
    cost: float  # sum of squared truncated distances
    evaluations: int


# --------------------------------------------------------------------------------------
# Colour


def hue_saturation(rgb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(n, 3) uint8 colours -> hue (n,) rad in [0, 2π) and saturation (n,) in [0, 1] (HSV)."""
    c = np.asarray(rgb, dtype=np.float32) / 255.0
    r, g, b = c[:, 0], c[:, 1], c[:, 2]
    mx = c.max(axis=1)
    mn = c.min(axis=1)
    delta = mx - mn
    safe = np.where(delta > 0, delta, 1.0)
    hue = np.where(
        mx == r,
        ((g - b) / safe) % 6.0,
        np.where(mx == g, (b - r) / safe + 2.0, (r - g) / safe + 4.0),
    )
    hue = np.where(delta > 0, hue, 0.0) * (math.pi / 3.0)
    sat = np.where(mx > 0, delta / np.where(mx > 0, mx, 1.0), 0.0)
    return hue.astype(float), sat.astype(float)


def _order_statistics(values: np.ndarray, fractions: tuple[float, ...]) -> np.ndarray:
    """The elements at the given fractions (0..1) of the sorted (n,) ``values``, by a
    partial sort (np.percentile costs ten times more on a cluster's few hundred points)."""
    k = [min(len(values) - 1, int(f * (len(values) - 1) + 0.5)) for f in fractions]
    return np.partition(values, k)[k]


def circular_distance(a, b, period: float = TWO_PI):
    """|a - b| on a circle of circumference ``period`` (arrays broadcast)."""
    d = np.mod(np.asarray(a) - np.asarray(b), period)
    return np.minimum(d, period - d)


def circular_mean(angles: np.ndarray, period: float = TWO_PI) -> float:
    """Mean of (n,) angles with period ``period``, in [-period/2, period/2)."""
    s = TWO_PI / period
    a = np.asarray(angles, dtype=float) * s
    m = math.atan2(float(np.sin(a).sum()), float(np.cos(a).sum())) / s
    return float((m + period / 2) % period - period / 2)


# --------------------------------------------------------------------------------------
# Work surface


def _min_area_rectangle_axis(xy: np.ndarray) -> np.ndarray | None:
    """(2,) unit direction of one side of the minimum-area rectangle enclosing ``xy``
    (n, 2) (rotating calipers over the convex hull's edges), None if degenerate."""
    from scipy.spatial import ConvexHull, QhullError

    try:
        hull = xy[ConvexHull(xy).vertices]
    except (QhullError, ValueError):
        return None
    edges = np.roll(hull, -1, axis=0) - hull
    angles = np.arctan2(edges[:, 1], edges[:, 0])
    c, s = np.cos(angles), np.sin(angles)
    u = hull[None, :, 0] * c[:, None] + hull[None, :, 1] * s[:, None]  # (edges, vertices)
    v = -hull[None, :, 0] * s[:, None] + hull[None, :, 1] * c[:, None]
    area = (u.max(axis=1) - u.min(axis=1)) * (v.max(axis=1) - v.min(axis=1))
    k = int(np.argmin(area))
    return np.array([c[k], s[k]])


def estimate_surface(
    points: np.ndarray,
    config: PerceptionConfig,
    belt_direction: np.ndarray,
    t: float,
) -> Surface | None:
    """Find the work surface in an organised cloud ``points`` (h, w, 3) (NaN = invalid).

    Returns None when no band of heights holds ``surface_min_fraction`` of the valid points.
    """
    z = points[..., 2]
    valid = np.isfinite(z)
    n_valid = int(valid.sum())
    if n_valid == 0:
        return None
    above_floor = valid & (z > config.surface_min_height)
    zs = z[above_floor]
    if len(zs) == 0:
        return None
    band = config.surface_band
    need = config.surface_min_fraction * n_valid
    # coarse pass: the most populated band-wide bin (two offset grids, so that a surface
    # on a bin edge is not split in two)
    lo = float(zs.min())
    best_count, best_lo = -1, lo
    for shift in (0.0, 0.5 * band):
        edges = np.arange(lo - shift, float(zs.max()) + band, band)
        if len(edges) < 2:
            edges = np.array([lo - shift, lo - shift + band])
        counts, _ = np.histogram(zs, bins=edges)
        k = int(np.argmax(counts))
        if counts[k] > best_count:
            best_count, best_lo = int(counts[k]), float(edges[k])
    # fine pass: the band-wide window of fine bins with most points, within the coarse bin ± band
    fine = band / 10.0
    sel = zs[(zs >= best_lo - band) & (zs < best_lo + 2 * band)]
    edges = np.arange(best_lo - band, best_lo + 2 * band + fine, fine)
    counts, _ = np.histogram(sel, bins=edges)
    window = np.convolve(counts, np.ones(10, dtype=int), mode="valid")
    k = int(np.argmax(window))
    z_lo, z_hi = edges[k], edges[k] + band
    inlier = above_floor & (z >= z_lo) & (z < z_hi)
    # the largest connected component of the inlier pixels is the surface
    labels, n = ndimage.label(inlier)
    if n == 0:
        return None
    sizes = np.bincount(labels.ravel())
    sizes[0] = 0
    surface_mask = labels == int(np.argmax(sizes))
    P = points[surface_mask]
    if len(P) < need or len(P) < 3:
        return None
    # plane by least squares (smallest principal axis); subsampled, the fit needs few points
    sub = P[:: max(1, len(P) // 4000)]
    centre = sub.mean(axis=0)
    _, _, vt = np.linalg.svd(sub - centre, full_matrices=False)
    normal = vt[2] if vt[2][2] >= 0 else -vt[2]
    offset = float(normal @ centre)
    # direction: eigenvector of the largest eigenvalue of the xy covariance (the paper's),
    # then turned onto the nearest side of the minimum-area rectangle around the inliers:
    # the image border cuts the visible surface obliquely, which tilts the principal axis
    # by several degrees, while the rectangle follows the surface's straight long edges
    xy = sub[:, :2]
    evals, evecs = np.linalg.eigh(np.cov((xy - xy.mean(axis=0)).T))
    direction = evecs[:, int(np.argmax(evals))]
    rectangle = _min_area_rectangle_axis(P[:, :2])
    if rectangle is not None:
        side = (
            rectangle if abs(rectangle @ direction) >= math.sqrt(0.5) else rectangle[::-1] * [-1, 1]
        )
        direction = side if side @ direction >= 0 else -side
    belt = np.asarray(belt_direction, dtype=float)
    if direction @ belt < 0:
        direction = -direction
    across = np.array([-direction[1], direction[0]])
    a = P[:, :2] @ direction
    c = P[:, :2] @ across
    a_lo, a_hi = np.percentile(a, [0.5, 99.5])
    c_lo, c_hi = np.percentile(c, [0.5, 99.5])
    center = direction * (a_lo + a_hi) / 2 + across * (c_lo + c_hi) / 2
    return Surface(
        normal=normal,
        offset=offset,
        direction=direction,
        center=center,
        half_extents=np.array([(a_hi - a_lo) / 2, (c_hi - c_lo) / 2]),
        t=float(t),
        n_inliers=len(P),
    )


# --------------------------------------------------------------------------------------
# Clustering


def cluster_along(coord: np.ndarray, bin_size: float, gap: float, min_points: int) -> np.ndarray:
    """Cluster labels (n,) int (-1: none) of points by their coordinate ``coord`` (n,) along a
    line: a histogram with ``bin_size`` bins, split where at least ``gap`` of empty bins lie.
    Clusters of fewer than ``min_points`` points get -1. Labels are 0, 1, ... in order along.
    """
    labels = np.full(len(coord), -1, dtype=np.int64)
    if len(coord) == 0:
        return labels
    lo = float(coord.min())
    bins = ((coord - lo) / bin_size).astype(np.int64)
    counts = np.bincount(bins)
    occupied = np.nonzero(counts > 0)[0]
    # a new run starts where the empty stretch before an occupied bin is at least `gap`
    gap_bins = max(1, math.ceil(gap / bin_size))
    starts = np.concatenate([[True], np.diff(occupied) > gap_bins])
    run_of_bin = np.full(len(counts), -1, dtype=np.int64)
    run_of_bin[occupied] = np.cumsum(starts) - 1
    run = run_of_bin[bins]
    sizes = np.bincount(run)
    keep = sizes >= min_points
    new_id = np.full(len(sizes), -1, dtype=np.int64)
    new_id[keep] = np.arange(int(keep.sum()))
    labels[:] = new_id[run]
    return labels


# --------------------------------------------------------------------------------------
# Distance-field localization


def powell_dogleg(
    fun_jac: Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]],
    x0: np.ndarray,
    scale: np.ndarray,
    max_evaluations: int = 40,
    radius: float = 2.0,
    xtol: float = 0.05,
    ftol: float = 1e-3,
    gtol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray, int]:
    """Minimise ½‖r(x)‖² by Powell's dogleg trust-region method.

    ``fun_jac(x)`` returns the residuals (n,) and their Jacobian (n, m) at x (m,). The
    trust region is a ball in the scaled variables ``x / scale`` (m,), of initial radius
    ``radius``; each step is the Gauss-Newton step if it fits, else the steepest-descent
    (Cauchy) step cut to the ball, else the point where the segment between them leaves
    the ball (Madsen, Nielsen and Tingleff, "Methods for non-linear least squares
    problems", 2004, §3.3). Stops when the step is below ``xtol`` (scaled), an accepted
    step lowers the cost by less than the fraction ``ftol``, the gradient falls below
    ``gtol`` or the model's predicted decrease below ``ftol`` of the cost, or after
    ``max_evaluations``. Returns x, r(x) and the evaluation count.
    """
    x = np.asarray(x0, dtype=float).copy()
    r, J = fun_jac(x)
    nfev = 1
    Js = J * scale
    F = 0.5 * float(r @ r)
    delta = radius
    while nfev < max_evaluations:
        g = Js.T @ r  # gradient in the scaled variables
        gnorm2 = float(g @ g)
        if gnorm2 <= gtol * gtol:
            break
        Jg = Js @ g
        alpha = gnorm2 / max(float(Jg @ Jg), 1e-300)
        JtJ = Js.T @ Js
        try:
            h_gn = np.linalg.solve(JtJ + 1e-12 * np.trace(JtJ) * np.eye(len(x)), -g)
        except np.linalg.LinAlgError:
            h_gn = -alpha * g
        if np.linalg.norm(h_gn) <= delta:
            h = h_gn
        elif alpha * math.sqrt(gnorm2) >= delta:
            h = -(delta / math.sqrt(gnorm2)) * g
        else:
            a = -alpha * g
            b = h_gn - a
            # the beta in (0, 1] with ‖a + beta b‖ = delta
            bb, ab, aa = float(b @ b), float(a @ b), float(a @ a)
            beta = (-ab + math.sqrt(max(ab * ab + bb * (delta * delta - aa), 0.0))) / bb
            h = a + beta * b
        hnorm = float(np.linalg.norm(h))
        if hnorm <= xtol:
            break
        Jh = Js @ h
        gain = -float(h @ g) - 0.5 * float(Jh @ Jh)  # decrease the linear model predicts
        if gain <= ftol * F:
            break  # nothing worth an evaluation left to gain
        x_new = x + h * scale
        r_new, J_new = fun_jac(x_new)
        nfev += 1
        F_new = 0.5 * float(r_new @ r_new)
        rho = (F - F_new) / gain if gain > 0 else -1.0
        if rho > 0:
            converged = F - F_new <= ftol * F
            x, r, F, Js = x_new, r_new, F_new, J_new * scale
            if converged:
                break
        if rho > 0.75:
            delta = max(delta, 3.0 * hnorm)
        elif rho < 0.25:
            delta = 0.5 * min(delta, hnorm)  # below the step just tried, or it would recur
            if delta <= xtol:
                break
    return x, r, nfev


class DistanceFieldLocalizer:
    """Planar pose of one object type from surface points, by its truncated distance field.

    At construction the object's signed distance field becomes a grid of
    ``min(|d|, truncation)`` with a two-voxel border of ``truncation``: trilinear lookups
    with coordinates clamped into the grid then read ``truncation`` anywhere outside it (the
    paper's clamped 3-D texture), so outliers cost a constant and pull nothing.

    symmetry_order: 1, 2, ... (yaw searched over 2π/order); 0 for C∞ (x, y only).
    """

    def __init__(
        self,
        sdf: SignedDistanceField,
        symmetry_order: int,
        truncation: float = 0.02,
        yaw_starts: int = 12,
        method: str = "dogleg",
        max_evaluations: int = 40,
    ) -> None:
        self.symmetry_order = int(symmetry_order)
        self.period = 0.0 if self.symmetry_order == 0 else TWO_PI / self.symmetry_order
        self.truncation = float(truncation)
        self.yaw_starts = int(yaw_starts)
        self.method = method
        self.max_evaluations = int(max_evaluations)
        values = np.minimum(np.abs(sdf.values.astype(np.float64)), self.truncation)
        # two border layers: a clamped lookup outside reads the truncation, gradient zero
        self.grid = np.pad(values, 2, constant_values=self.truncation)
        self.flat = self.grid.ravel()
        self.res = float(sdf.resolution)
        self.inv_res = 1.0 / self.res
        self.origin = np.asarray(sdf.origin, dtype=float) - 2 * self.res
        self.shape = np.array(self.grid.shape)
        self.hi = self.shape - 2
        self.strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1])
        bits = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)])
        self.corners = bits @ self.strides  # (8,) flat offsets of a cell's corners
        self.half_extent = float(np.max(np.abs(sdf.bounds[:, :2])))  # rough radius, m

    def lookup(self, p: np.ndarray, gradient: bool = False):
        """Truncated distance at object-frame points ``p`` (..., 3): values (...) and, with
        ``gradient``, the gradient (..., 3) (zero outside the grid)."""
        u = (p - self.origin) * self.inv_res
        i0 = np.minimum(np.maximum(np.floor(u).astype(np.int64), 0), self.hi)
        f = np.minimum(np.maximum(u - i0, 0.0), 1.0)
        # the 8 corners in one gather, ordered (x, y, z) bits: c[..., x, y, z]
        c = self.flat[(i0 @ self.strides)[..., None] + self.corners]
        c = c.reshape(*c.shape[:-1], 2, 2, 2)
        fx, fy, fz = f[..., 0, None], f[..., 1, None], f[..., 2, None]
        cz = c[..., 0] + fz[..., None] * (c[..., 1] - c[..., 0])  # (..., 2, 2): x, y
        cy = cz[..., 0] + fy * (cz[..., 1] - cz[..., 0])  # (..., 2): x
        value = cy[..., 0] + fx[..., 0] * (cy[..., 1] - cy[..., 0])
        if not gradient:
            return value
        # outside the grid the clamped lookup lands between two border layers, both equal to
        # the truncation: the gradient there is zero as it should be
        dx = cy[..., 1] - cy[..., 0]
        ddy = cz[..., 1] - cz[..., 0]  # (..., 2): x
        dy = ddy[..., 0] + fx[..., 0] * (ddy[..., 1] - ddy[..., 0])
        ddz = c[..., 1] - c[..., 0]  # (..., 2, 2)
        ddz = ddz[..., 0] + fy * (ddz[..., 1] - ddz[..., 0])
        dz = ddz[..., 0] + fx[..., 0] * (ddz[..., 1] - ddz[..., 0])
        return value, np.stack([dx, dy, dz], axis=-1) * self.inv_res

    @staticmethod
    def _to_object(xy: np.ndarray, h: np.ndarray, x: float, y: float, yaw: float) -> np.ndarray:
        c, s = math.cos(yaw), math.sin(yaw)
        dx, dy = xy[:, 0] - x, xy[:, 1] - y
        return np.column_stack([c * dx + s * dy, -s * dx + c * dy, h])

    def start_poses(self, xy: np.ndarray, viewpoint: np.ndarray) -> np.ndarray:
        """(k, 3) candidate (x, y, yaw): the centroid pushed 0, ¼ and ½ of the object's
        radius away from the ``viewpoint`` (2,) (a camera sees the near side), times yaws."""
        c = xy.mean(axis=0)
        away = c - viewpoint
        away = away / max(float(np.linalg.norm(away)), 1e-9)
        shifts = np.array([0.0, 0.25, 0.5]) * self.half_extent
        centres = c + shifts[:, None] * away
        if self.symmetry_order == 0:
            yaws = np.zeros(1)
        else:
            yaws = np.arange(self.yaw_starts) * (self.period / self.yaw_starts)
        cc = np.repeat(centres, len(yaws), axis=0)
        return np.column_stack([cc, np.tile(yaws, len(centres))])

    def batch_cost(self, xy: np.ndarray, h: np.ndarray, poses: np.ndarray) -> np.ndarray:
        """(k,) sum of squared truncated distances of the points under each pose (k, 3)."""
        c = np.cos(poses[:, 2])[:, None]
        s = np.sin(poses[:, 2])[:, None]
        dx = xy[None, :, 0] - poses[:, 0:1]
        dy = xy[None, :, 1] - poses[:, 1:2]
        p = np.stack([c * dx + s * dy, -s * dx + c * dy, np.broadcast_to(h, dx.shape)], axis=-1)
        v = self.lookup(p)
        return (v * v).sum(axis=1)

    def localize(self, xy: np.ndarray, h: np.ndarray, viewpoint: np.ndarray) -> Localization:
        """Pose of the object from its points: world ``xy`` (n, 2), heights ``h`` (n,) above
        the surface; ``viewpoint`` (2,): the camera's xy (for the starting poses)."""
        poses = self.start_poses(xy, viewpoint)
        # a hundred points rank the starting poses as well as all of them
        few = slice(None, None, max(1, len(xy) // 100))
        start = poses[int(np.argmin(self.batch_cost(xy[few], h[few], poses)))]
        sym = self.symmetry_order != 0

        def fun_jac(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            yaw = q[2] if sym else 0.0
            p = self._to_object(xy, h, q[0], q[1], yaw)
            value, g = self.lookup(p, gradient=True)
            c, s = math.cos(yaw), math.sin(yaw)
            # p_obj = R(-yaw) (q_xy - t): d/dtx = (-c, s), d/dty = (-s, -c), d/dyaw = (py, -px)
            jx = -c * g[:, 0] + s * g[:, 1]
            jy = -s * g[:, 0] - c * g[:, 1]
            if not sym:
                return value, np.column_stack([jx, jy])
            jyaw = p[:, 1] * g[:, 0] - p[:, 0] * g[:, 1]
            return value, np.column_stack([jx, jy, jyaw])

        def residuals(q: np.ndarray) -> np.ndarray:
            return fun_jac(q)[0]

        def jacobian(q: np.ndarray) -> np.ndarray:
            return fun_jac(q)[1]

        q0 = start if sym else start[:2]
        # scale: 1 cm in x, y weighs like ~0.1 rad in yaw
        scale = np.array([0.01, 0.01, 0.1]) if sym else np.array([0.01, 0.01])

        def refine(q0: np.ndarray) -> tuple[np.ndarray, np.ndarray, int]:
            if self.method == "dogleg":
                return powell_dogleg(fun_jac, q0, scale, self.max_evaluations)
            sol = least_squares(
                residuals,
                q0,
                jac=jacobian,
                method=self.method,
                x_scale=scale,
                max_nfev=self.max_evaluations,
                xtol=1e-4,
                ftol=1e-6,
            )
            return sol.x, sol.fun, int(sol.nfev)

        q, r, nfev = refine(q0)
        yaw = 0.0
        if sym:
            yaw = float((q[2] + self.period / 2) % self.period - self.period / 2)
        return Localization(
            x=float(q[0]),
            y=float(q[1]),
            yaw=yaw,
            mean_distance=float(np.mean(r)),
            cost=float(r @ r),
            evaluations=int(nfev),
        )


# --------------------------------------------------------------------------------------
# Coarse recognisers


@dataclass(frozen=True)
class CoarseRecognizer:
    """Bounds on a cluster's summary for one object type (from its model)."""

    object: str
    height: float  # model height, m
    extent: float  # largest horizontal extent (diagonal of the xy bounds), m
    hue: float  # rad, NaN when the model colour is unsaturated
    height_tolerance: float
    extent_tolerance: float
    hue_tolerance: float

    @classmethod
    def from_model(cls, model: ObjectModel, config: PerceptionConfig) -> CoarseRecognizer:
        rgb = np.array([model.color[:3]]) * 255.0
        hue, sat = hue_saturation(np.clip(rgb, 0, 255).astype(np.uint8))
        size = np.asarray(model.extents, dtype=float)
        return cls(
            object=model.name,
            height=float(size[2]),
            extent=float(np.hypot(size[0], size[1])),
            hue=float(hue[0]) if sat[0] >= config.min_saturation else math.nan,
            height_tolerance=config.height_tolerance,
            extent_tolerance=config.extent_tolerance,
            hue_tolerance=math.radians(config.hue_tolerance_deg),
        )

    def hue_distance(self, hue: float) -> float:
        if math.isnan(self.hue):
            return 0.0 if math.isnan(hue) else math.pi
        if math.isnan(hue):
            return math.pi
        return float(circular_distance(hue, self.hue))

    def fires(self, height: float, extent: float, hue: float) -> bool:
        return (
            abs(height - self.height) <= self.height_tolerance
            and extent <= self.extent + self.extent_tolerance
            and self.hue_distance(hue) <= self.hue_tolerance
        )


# --------------------------------------------------------------------------------------
# The pipeline


class Perception:
    """Detect, recognise and localize known objects in RGB-D frames (module docstring).

    models: the known object types by name. belt_direction: (2,) unit vector in the world
    xy-plane along which objects move (gives the sign of the surface direction, and is the
    direction used until the first surface is found).
    Attribute ``surface_``: the current surface estimate (None before the first).
    """

    def __init__(
        self,
        models: dict[str, ObjectModel],
        config: PerceptionConfig,
        camera: CameraModel,
        belt_direction: np.ndarray,
    ) -> None:
        self.config = config
        self.camera = camera
        d = np.asarray(belt_direction, dtype=float)[:2]
        self.belt_direction = d / np.linalg.norm(d)
        self.models = dict(models)
        # everything that depends only on the camera and the models, computed once
        self.rays = camera.rays(config.stride)  # (h', w', 3)
        self.origin = camera.origin
        self.localizers = {
            name: DistanceFieldLocalizer(
                m.sdf(),
                m.symmetry_order,
                truncation=config.truncation,
                yaw_starts=config.yaw_starts,
                method=config.method,
                max_evaluations=config.max_evaluations,
            )
            for name, m in self.models.items()
        }
        self.recognizers = [CoarseRecognizer.from_model(m, config) for m in self.models.values()]
        self.surface_: Surface | None = None
        self.log_rays = np.ascontiguousarray(self.rays[::2, ::2])
        self._coefficients: tuple | None = None

    def _surface_coefficients(self, surface: Surface) -> tuple:
        """The pixels that can see the box above ``surface`` (flat indices (r,) at the
        stride), and their float32 factors and constants that turn depth into height,
        along- and across-coordinates (linear along a ray); cached for the current surface.
        """
        cached = self._coefficients
        if cached is not None and cached[0] is surface:
            return cached[1]
        cfg = self.config
        d = surface.direction
        across = np.array([-d[1], d[0]])
        o = self.origin
        rays = self.rays.reshape(-1, 3)
        kh = rays @ surface.normal
        ka = rays[:, :2] @ d
        kc = rays[:, :2] @ across
        h0 = float(o @ surface.normal - surface.offset)
        a0 = float((o[:2] - surface.center) @ d)
        c0 = float((o[:2] - surface.center) @ across)
        half = surface.half_extents
        if h0 > cfg.above_max:
            # the camera is above the box: a ray's stretch inside the height band spans the
            # depths [l_top, l_low]; its along/across ranges there must meet the footprint
            with np.errstate(divide="ignore", invalid="ignore"):
                l_top = np.clip((cfg.above_max - h0) / kh, self.camera.near, self.camera.far)
                l_low = np.clip((cfg.above_min - h0) / kh, self.camera.near, self.camera.far)
            a1, a2 = ka * l_top + a0, ka * l_low + a0
            c1, c2 = kc * l_top + c0, kc * l_low + c0
            roi = np.flatnonzero(
                (kh < 0)
                & (np.minimum(a1, a2) < half[0])
                & (np.maximum(a1, a2) > -half[0])
                & (np.minimum(c1, c2) < half[1])
                & (np.maximum(c1, c2) > -half[1])
            )
        else:
            roi = np.arange(len(rays))
        coeffs = (
            roi,
            kh[roi].astype(np.float32),
            ka[roi].astype(np.float32),
            kc[roi].astype(np.float32),
            np.float32(h0),
            np.float32(a0),
            np.float32(c0),
        )
        self._coefficients = (surface, coeffs)
        return coeffs

    def _maybe_update_surface(self, points: np.ndarray, t: float) -> None:
        estimate = estimate_surface(points, self.config, self.belt_direction, t)
        if estimate is not None:
            self.surface_ = estimate  # one assignment: readers see the old or the new estimate

    def process(self, frame: Frame) -> PerceptionResult:
        """Detections in one frame (see the module docstring for the stages)."""
        cfg = self.config
        clock = time.perf_counter
        timings: dict[str, float] = {}
        t0 = clock()
        s = cfg.stride
        depth = np.asarray(frame.depth, dtype=np.float32)[::s, ::s]
        if depth.shape != self.rays.shape[:2]:
            raise ValueError(
                f"frame of {frame.depth.shape} does not match the camera's "
                f"{(self.camera.height, self.camera.width)}"
            )
        rgb = np.asarray(frame.rgb)[::s, ::s]
        current = self.surface_
        if current is None or frame.t - current.t >= cfg.surface_period:
            # the organised cloud is only needed to re-estimate the surface
            self._maybe_update_surface(self.origin + depth[..., None] * self.rays, frame.t)
        surface = self.surface_  # read once: a swap during this frame would not mix estimates
        t1 = clock()
        timings["surface"] = (t1 - t0) * 1e3
        log = (depth[::2, ::2], rgb[::2, ::2], self.log_rays, self.origin)
        if surface is None:
            timings["total"] = (clock() - t0) * 1e3
            return PerceptionResult(frame.t, [], [], None, timings, *log)

        # segmentation: the box above the surface, from per-pixel coefficients of the
        # depth (height, along, across are linear in it along a ray), only at the pixels
        # whose rays can pass through that box: no full cloud needed
        roi, kh, ka, kc, h0, a0, c0 = self._surface_coefficients(surface)
        droi = depth.ravel()[roi]
        hmap = droi * kh + h0
        amap = droi * ka + a0
        cmap = droi * kc + c0
        half = surface.half_extents
        keep = (  # NaN (no return) compares false everywhere
            (hmap > cfg.above_min)
            & (hmap < cfg.above_max)
            & (np.abs(cmap) < half[1] - cfg.edge_margin)
            & (np.abs(amap) < half[0])
        )
        sel = np.flatnonzero(keep)
        flat = roi[sel]
        dk = droi[sel]
        P = self.origin + dk[:, None].astype(float) * self.rays.reshape(-1, 3)[flat]
        C = rgb.reshape(-1, 3)[flat]
        h = hmap[sel].astype(float)
        along = amap[sel].astype(float)
        t3 = clock()
        timings["segment"] = (t3 - t1) * 1e3

        labels = cluster_along(along, cfg.cluster_bin, cfg.cluster_gap, cfg.cluster_min_points)
        n_clusters = int(labels.max()) + 1 if len(labels) else 0
        order = np.argsort(labels, kind="stable")
        bounds = np.searchsorted(labels[order], np.arange(n_clusters + 1))
        t4 = clock()
        timings["cluster"] = (t4 - t3) * 1e3

        detections: list[Detection] = []
        clusters: list[Cluster] = []
        t_recognize = 0.0
        t_localize = 0.0
        viewpoint = self.origin[:2]
        for k in range(n_clusters):
            ta = clock()
            idx = order[bounds[k] : bounds[k + 1]]
            Pk, hk = P[idx], h[idx]
            height = float(_order_statistics(hk, (0.99,))[0])
            xy = Pk[:, :2]
            centred = xy - xy.mean(axis=0)
            cov = centred.T @ centred / len(xy)
            evals, evecs = np.linalg.eigh(cov)
            proj = centred @ evecs[:, -1]
            lo, hi = _order_statistics(proj, (0.01, 0.99))
            extent = float(hi - lo)
            hue_k, sat_k = hue_saturation(C[idx])
            saturated = sat_k >= cfg.min_saturation
            hue = circular_mean(hue_k[saturated]) % TWO_PI if saturated.any() else math.nan
            fired = [r for r in self.recognizers if r.fires(height, extent, hue)]
            fired.sort(key=lambda r: r.hue_distance(hue))
            tb = clock()
            t_recognize += tb - ta
            best: tuple[str, Localization] | None = None
            if fired:  # otherwise: early exit, the cluster stays unknown
                sub = np.linspace(0, len(idx) - 1, min(len(idx), cfg.max_points)).astype(np.int64)
                for r in fired:
                    loc = self.localizers[r.object].localize(xy[sub], hk[sub], viewpoint)
                    if loc.mean_distance <= cfg.accept_mean_distance and (
                        best is None or loc.mean_distance < best[1].mean_distance
                    ):
                        best = (r.object, loc)
            t_localize += clock() - tb
            clusters.append(
                Cluster(
                    centroid=Pk.mean(axis=0),
                    n_points=len(idx),
                    height=height,
                    extent=extent,
                    hue=hue,
                    saturation=float(sat_k.mean()),
                    candidates=tuple(r.object for r in fired),
                    object=best[0] if best else None,
                )
            )
            if best is not None:
                name, loc = best
                loc_ = self.localizers[name]
                detections.append(
                    Detection(
                        object=name,
                        x=loc.x,
                        y=loc.y,
                        yaw=loc.yaw,
                        z=surface.z_at(loc.x, loc.y),
                        t=frame.t,
                        mean_distance=loc.mean_distance,
                        n_points=len(idx),
                        yaw_period=loc_.period,
                    )
                )
        timings["recognize"] = t_recognize * 1e3
        timings["localize"] = t_localize * 1e3
        timings["total"] = (clock() - t0) * 1e3
        return PerceptionResult(frame.t, detections, clusters, surface, timings, *log)
