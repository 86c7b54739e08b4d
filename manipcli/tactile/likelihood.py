"""The observation model Pr(o | s′, a) of section 4.3, for every cell of a belief at once.

The nominal observation of a WRT depends only on the offset of the true pose from the
estimated pose it was executed for (section 4.4), so each cell s′ reads its nominal
observation from the WRT's table Ω at the table cell nearest to its offset
e(s′) = est⁻¹ ∘ s′ (offsets beyond the table are clipped onto its edge). Observed contact
readings are compared with the object itself through its signed distance field.

Gaussians are used unnormalised (G(x; 0, σ) = exp(-x²/2σ²), peak 1): the scale cancels in
the normalisation of the belief update, and every factor is then at most 1, which the
pruning below relies on.
"""

from __future__ import annotations

import math
import weakref
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.ndimage import zoom

from manipcli.tactile.grid import planar_from_T, relative

if TYPE_CHECKING:
    from manipcli.tactile.belief import Belief


def _default_sigma_position() -> dict[str, float]:
    return {"fingertip": 0.005, "pad": 0.01}  # section 4.3.1


def _default_sigma_angle() -> dict[str, float]:
    return {"fingertip": math.radians(30.0), "pad": math.radians(90.0)}


@dataclass(frozen=True)
class ObservationParams:
    """Parameters of the observation model.

    sigma_depth: σ_d (m) of the swept-path and finger-sweep collision depths.
    sigma_position / sigma_angle: σ of a reading's distance to the nearest face (m) and of
    the angle between its normal and the face's normal (rad), per sensor kind.
    trim_u: the "short segment" (in path parameter u) cut off the end of the swept path of
    a move that stopped on contact, so that the contact itself is not a collision.
    sensor_finger: sensor name -> finger index; a finger none of whose sensors reports a
    reading closed fully without contact (empty: the finger term is skipped).
    prune_nats, tolerance: the reading terms are evaluated only for the x-y columns with a
    cell whose prior times the table terms is within ``prune_nats`` of the best cell,
    provided the mass so ignored is at most ``tolerance`` of the posterior normaliser
    (otherwise every cell is evaluated). A sparse belief then costs little.
    """

    sigma_depth: float = 0.005
    sigma_position: Mapping[str, float] = field(default_factory=_default_sigma_position)
    sigma_angle: Mapping[str, float] = field(default_factory=_default_sigma_angle)
    trim_u: float = 0.05
    sensor_finger: Mapping[str, int] = field(default_factory=dict)
    prune_nats: float = 30.0
    tolerance: float = 1e-9


class SdfSampler:
    """Values and outward normals of a ``SignedDistanceField`` for many points at once.

    Holds the field as (nx, ny, nz, 4) channels: the value and its central-difference
    gradient (one-sided at the border), so one gather of a corner fetches all four
    (``__call__``: trilinear, done directly in numpy with precomputed strides).

    The belief update uses ``plane``: a reading's height in the object frame is the same
    for every planar pose, so all cells query one horizontal plane, resampled once to a
    fine x-y grid (``FINE_SPACING``) and then read by nearest-cell gathers.
    """

    def __init__(self, sdf: Any) -> None:
        values = np.asarray(sdf.values, dtype=np.float64)
        if values.ndim != 3 or min(values.shape) < 2:
            raise ValueError("the distance field needs at least 2 points per axis")
        self.resolution = float(sdf.resolution)
        self.origin = np.asarray(sdf.origin, dtype=float)
        self.shape = np.array(values.shape, dtype=np.int64)
        grads = np.gradient(values, self.resolution)
        self.channels = np.ascontiguousarray(np.stack([values, *grads], axis=-1))
        self._rows = self.channels.reshape(-1, 4)
        self._strides = np.array([values.shape[1] * values.shape[2], values.shape[2], 1])
        corners = np.array([(i, j, k) for i in (0, 1) for j in (0, 1) for k in (0, 1)])
        self._corners = corners @ self._strides  # (8,) order 000 001 010 011 100 … 111
        self._weights_bits = corners.astype(bool)
        self._fine_cache: tuple[np.ndarray, float, tuple[int, int]] | None = None

    def __call__(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(m, 3) float object-frame points -> signed distance (m,) and unit normal (m, 3).

        Outside the grid: the value at the nearest grid point plus the distance to the grid
        box (as ``SignedDistanceField``), and the normal points away from the box.
        """
        u = (np.asarray(points, dtype=float).reshape(-1, 3) - self.origin) / self.resolution
        hi = self.shape - 1
        uc = np.clip(u, 0.0, hi)
        i0 = np.minimum(uc.astype(np.int64), hi - 1)  # uc >= 0: truncation is floor
        f = uc - i0
        rows = self._rows.take((i0 @ self._strides)[:, None] + self._corners, axis=0)
        w = np.ones((len(u), 8))
        for k in range(8):
            for a in range(3):
                w[:, k] *= f[:, a] if self._weights_bits[k, a] else 1.0 - f[:, a]
        mix = np.einsum("mk,mkc->mc", w, rows)
        away = u - uc
        out = np.sqrt((away * away).sum(axis=1))
        grad = np.where((out > 0)[:, None], away, mix[:, 1:])
        return mix[:, 0] + out * self.resolution, _unit(grad)

    def plane(self, z: float) -> Plane:
        """The field on the horizontal plane at height z (object frame), for ``Plane.lookup``.

        x and y are resampled (trilinearly, once per sampler) to ``FINE_SPACING``, so that a
        lookup is a nearest-cell gather instead of a bilinear mix: at most half a fine cell
        (0.7 mm diagonally) of position error, far below the sensors' σ.
        """
        fine, spacing, shape = self._fine()
        w = (z - self.origin[2]) / self.resolution
        wc = min(max(w, 0.0), float(self.shape[2] - 1))
        k0 = min(int(wc), int(self.shape[2]) - 2)
        t = wc - k0
        # the value is interpolated between the two z-layers; the normal is the nearer
        # layer's (a unit vector as it is: faces change direction over a few mm in z at
        # most, well inside the sensors' 30° and 90°)
        t32 = np.float32(t)
        value = fine[k0, 0] if t == 0 else (1 - t32) * fine[k0, 0] + t32 * fine[k0 + 1, 0]
        if w != wc:
            value = value + np.float32(abs(w - wc) * self.resolution)
        near = fine[k0 if t < 0.5 else k0 + 1]
        return Plane(self.origin[:2].copy(), spacing, shape, value, near[1], near[2], near[3])

    def _fine(self) -> tuple[np.ndarray, float, tuple[int, int]]:
        """(nz, 4, hx·hy) value and unit-normal layers resampled in x, y to about
        ``FINE_SPACING`` (cached), the fine spacing and (hx, hy)."""
        if self._fine_cache is None:
            nx, ny, nz = (int(v) for v in self.shape)
            f = max(1, math.ceil(self.resolution / FINE_SPACING))
            while f > 1 and ((nx - 1) * f + 1) * ((ny - 1) * f + 1) * nz > MAX_FINE:
                f -= 1
            hx, hy = (nx - 1) * f + 1, (ny - 1) * f + 1
            fine = np.empty((4, hx, hy, nz), dtype=np.float32)
            for c in range(4):
                # grid_mode=False maps the first and last samples onto each other
                fine[c] = zoom(
                    self.channels[..., c], (hx / nx, hy / ny, 1.0), order=1, grid_mode=False
                )
            fine[1:] /= np.maximum(np.sqrt((fine[1:] ** 2).sum(axis=0)), 1e-12)
            # float32: the planes are gathered from, so their size is the cost
            layers = np.ascontiguousarray(fine.transpose(3, 0, 1, 2).reshape(nz, 4, hx * hy))
            self._fine_cache = (layers, self.resolution / f, (hx, hy))
        return self._fine_cache


@dataclass(frozen=True, eq=False)
class Plane:
    """A horizontal plane of a distance field on a fine x-y grid (``SdfSampler.plane``).

    value, nx, ny, nz: (hx·hy,) float32, the signed distance and its unit gradient (the
    outward normal of the nearest face) at ``origin + spacing · (i, j)``.
    """

    origin: np.ndarray
    spacing: float
    shape: tuple[int, int]
    value: np.ndarray
    nx: np.ndarray
    ny: np.ndarray
    nz: np.ndarray

    def lookup(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, ...]:
        """(value, nx, ny, nz), each (m,), at the fine cells nearest to (x, y) (m,) each.

        Beyond the plane's box the value grows by the distance to the box.
        """
        hx, hy = self.shape
        u = (x - self.origin[0]) * (1.0 / self.spacing)
        v = (y - self.origin[1]) * (1.0 / self.spacing)
        uc = np.clip(u, 0.0, hx - 1.0)
        vc = np.clip(v, 0.0, hy - 1.0)
        idx = (uc + 0.5).astype(np.int64) * hy + (vc + 0.5).astype(np.int64)
        du, dv = u - uc, v - vc
        out = np.sqrt(du * du + dv * dv) * self.spacing
        return (self.value.take(idx) + out, self.nx.take(idx), self.ny.take(idx), self.nz.take(idx))


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt((v * v).sum(axis=-1, keepdims=True))
    return v / np.where(n > 0, n, 1.0)


#: target x-y spacing (m) of the planes of a sampler, and the cap on its resampled values
FINE_SPACING = 0.001
MAX_FINE = 4_000_000

_SAMPLERS: weakref.WeakKeyDictionary[Any, SdfSampler] = weakref.WeakKeyDictionary()


def sdf_sampler(sdf: Any) -> SdfSampler:
    """The (cached) ``SdfSampler`` of a distance field; a sampler is returned as is."""
    if isinstance(sdf, SdfSampler):
        return sdf
    try:
        sampler = _SAMPLERS.get(sdf)
    except TypeError:  # not weak-referenceable: no cache
        return SdfSampler(sdf)
    if sampler is None:
        sampler = SdfSampler(sdf)
        _SAMPLERS[sdf] = sampler
    return sampler


@dataclass(frozen=True, eq=False)
class CellGeometry:
    """Every belief cell's offset e(s′) = est⁻¹ ∘ (origin ∘ c) from the executed estimate.

    The offsets of a grid are separable: x, y depend on the cell's (i, j) only and θ on
    its k only, so they are kept as dx, dy (nx·ny,) and dθ (nθ,); a flat belief index
    f = (i·ny + j)·nθ + k. ``table_index`` (N,) is the flat index of each cell's nearest
    cell of the table's grid (clipped onto it).
    """

    dx: np.ndarray
    dy: np.ndarray
    dtheta: np.ndarray
    table_index: np.ndarray

    def offsets(self, cells: np.ndarray) -> np.ndarray:  # for inspection and tests
        """(m, 3) float offsets of the flat belief indices ``cells``."""
        nt = len(self.dtheta)
        ij, k = np.divmod(cells, nt)
        return np.stack([self.dx[ij], self.dy[ij], self.dtheta[k]], axis=-1)


def cell_geometry(belief: Belief, observation: Any, table: Any) -> CellGeometry:
    """The ``CellGeometry`` of a belief for an observation's estimate and a table."""
    g, tg = belief.grid, table.grid
    est = planar_from_T(observation.T_world_obj_est)
    q = relative(est, belief.origin)  # the belief's origin in the estimate's frame
    cq, sq = math.cos(q[2]), math.sin(q[2])
    X, Y = g.axis(0)[:, None], g.axis(1)[None, :]
    dx = (q[0] + cq * X - sq * Y).ravel()
    dy = (q[1] + sq * X + cq * Y).ravel()
    dtheta = q[2] + g.axis(2)
    txy, _ = tg.nearest_index(np.stack([dx, dy, np.zeros_like(dx)], axis=-1))
    tt, _ = tg.nearest_index(np.stack([0 * dtheta, 0 * dtheta, dtheta], axis=-1))
    flat = ((txy[:, 0] * tg.n[1] + txy[:, 1]) * tg.n[2])[:, None] + tt[None, :, 2]
    return CellGeometry(dx, dy, dtheta, flat.ravel())


def _depth_at(table: Any, flat: np.ndarray, u: float) -> np.ndarray:
    """(N,) the table's swept-path depth of the prefix [0, u] for the given table cells."""
    path_u = np.asarray(table.path_u, dtype=float)
    K = len(path_u)
    dp = np.ascontiguousarray(table.depth_profile).reshape(-1)  # a view for a stored table
    j = int(np.searchsorted(path_u, u, side="right")) - 1
    if j < 0:
        return np.zeros(len(flat))
    at = flat * K
    if j >= K - 1:
        return dp.take(at + (K - 1)).astype(float)
    t = (u - path_u[j]) / (path_u[j + 1] - path_u[j])
    return (1.0 - t) * dp.take(at + j) + t * dp.take(at + j + 1)


def reading_log_terms(
    geometry: CellGeometry,
    columns: np.ndarray,
    observation: Any,
    sdf: Any,
    params: ObservationParams,
) -> np.ndarray:
    """(m, nθ) Σ_i log[G(d_f(l_i, f*); 0, σ_pos) · G(d_n(n_i, f*); 0, σ_ang)] per cell.

    columns: (m,) flat x-y indices i·ny + j of the belief cells to evaluate, each with all
    its θ cells (per-θ quantities then broadcast instead of being gathered). Each reading
    (l_i, n_i) is moved into the object frame at the cell's offset e: R(-θ_e)(l_i - t_e)
    (z is shared by the estimate's and the object's frames, so every cell queries the same
    horizontal plane of the field). The nearest face f* is the field's zero set:
    d_f = |SDF(l_i)|; its normal is the SDF's gradient there, and d_n the angle between
    n_i and that normal.
    """
    readings = tuple(observation.contacts)
    nt = len(geometry.dtheta)
    if not readings or len(columns) == 0:
        return np.zeros((len(columns), nt))
    sampler = sdf_sampler(sdf)
    _, fs, (hx, hy) = sampler._fine()
    f32 = np.float32
    T_est_world = np.linalg.inv(np.asarray(observation.T_world_obj_est, dtype=float))
    ct, st = np.cos(geometry.dtheta), np.sin(geometry.dtheta)
    # R(-θ)(l - t) = R(-θ) l - R(-θ) t: the second part is shared by all readings, and
    # everything is computed in fine-plane cells (float32: half the memory traffic)
    dx = (geometry.dx.take(columns) / fs)[:, None]
    dy = (geometry.dy.take(columns) / fs)[:, None]
    tu = (ct * dx + st * dy).astype(f32)  # (m, nθ)
    tv = (-st * dx + ct * dy).astype(f32)
    total = np.zeros((len(columns), nt))
    for r in readings:
        pos = T_est_world[:3, :3] @ np.asarray(r.position, dtype=float) + T_est_world[:3, 3]
        nrm = T_est_world[:3, :3] @ np.asarray(r.normal, dtype=float)
        nrm = nrm / max(float(np.linalg.norm(nrm)), 1e-12)
        plane = sampler.plane(float(pos[2]))
        # per θ cell: the reading in fine-cell units, +0.5 so that truncation rounds to
        # the nearest fine cell; its normal rotated into the object frame
        lu = ((ct * pos[0] + st * pos[1] - plane.origin[0]) / fs + 0.5).astype(f32)
        lv = ((-st * pos[0] + ct * pos[1] - plane.origin[1]) / fs + 0.5).astype(f32)
        u = lu - tu
        v = lv - tv
        out = None
        if not (u.min() >= 0 and v.min() >= 0 and u.max() < hx and v.max() < hy):
            uc, vc = np.clip(u, 0.5, hx - 0.5), np.clip(v, 0.5, hy - 0.5)
            out = np.sqrt((u - uc) ** 2 + (v - vc) ** 2) * fs
            u, v = uc, vc
        idx = u.astype(np.int32) * hy + v.astype(np.int32)
        value = plane.value.take(idx)
        if out is not None:
            value = value + out
        fx, fy, fz = plane.nx.take(idx), plane.ny.take(idx), plane.nz.take(idx)
        nx = (ct * nrm[0] + st * nrm[1]).astype(f32)
        ny = (-st * nrm[0] + ct * nrm[1]).astype(f32)
        cos = nx * fx + ny * fy + f32(nrm[2]) * fz
        angle = np.arccos(np.clip(cos, f32(-1.0), f32(1.0)))
        sp, sa = params.sigma_position[r.kind], params.sigma_angle[r.kind]
        total -= (0.5 / sp**2) * value * value + (0.5 / sa**2) * angle * angle
    return total


def log_likelihood(
    belief: Belief,
    action: Any,
    observation: Any,
    table: Any,
    model_sdf: Any,
    params: ObservationParams | None = None,
) -> np.ndarray:
    """log Pr(o | s′, a) for every cell s′ of ``belief`` (its shape), up to a constant.

    No contact (the guarded move completed)::

        Pr(o | s′, a) = G(d*(ψ, e(s′)); 0, σ_d)

    with d* the depth of the whole swept path at offset e(s′), ``depth_profile[..., -1]``.
    Contact (the move stopped at u = stop_u)::

        Pr(o | s′, a) = G(d*(⌊ψ⌋, e(s′)); 0, σ_d) · Π_i G(d_f(l_i, f*); 0, σ_pos)
                        · G(d_n(n_i, f*); 0, σ_ang)

    ⌊ψ⌋ the path prefix [0, stop_u - trim_u], the product over the readings (l_i, n_i) with
    σ by sensor kind (``reading_log_terms``). Readings after a completed move (the fingers
    closed on the object) enter the same product. Each finger that closed fully without a
    reading contributes G(finger_depth_f(e(s′)); 0, σ_d).

    Cells whose prior ``belief.p`` times the table terms is negligible (see
    ``ObservationParams``) get -inf: their posterior is 0 to within ``tolerance``.
    action: the WRT (unused by this model beyond its table, kept for the one argument order).
    """
    del action  # the table is the action's model
    params = params or ObservationParams()
    geometry = cell_geometry(belief, observation, table)
    flat = geometry.table_index
    sd2 = params.sigma_depth**2
    if observation.arm_contact:
        depth = _depth_at(table, flat, float(observation.stop_u) - params.trim_u)
    else:
        depth = _depth_at(table, flat, float(np.inf))
    logl = -0.5 * depth**2 / sd2
    readings = tuple(observation.contacts)
    if params.sensor_finger:
        touched = {
            params.sensor_finger[r.sensor] for r in readings if r.sensor in params.sensor_finger
        }
        n_f = table.finger_depth.shape[-1]
        fd = np.ascontiguousarray(table.finger_depth).reshape(-1)
        for f in range(n_f):
            if f not in touched:
                logl -= 0.5 * fd.take(flat * n_f + f).astype(float) ** 2 / sd2
    if not readings:
        return logl.reshape(belief.grid.shape)
    with np.errstate(divide="ignore"):
        a = np.log(belief.p.ravel()) + logl  # an upper bound of each cell's posterior mass
    top = float(np.max(a))
    if not np.isfinite(top):
        return logl.reshape(belief.grid.shape)
    # prune whole x-y columns (all θ of one position): per-θ terms then broadcast
    nt = belief.grid.n[2]
    a2, logl2 = a.reshape(-1, nt), logl.reshape(-1, nt)
    active = (a2 >= top - params.prune_nats).any(axis=1)
    out = np.full(a2.shape, -np.inf)
    cols = np.flatnonzero(active)
    if len(cols) == len(active):  # nothing pruned: no gathers
        out = logl2 + reading_log_terms(geometry, cols, observation, model_sdf, params)
        return out.reshape(belief.grid.shape)
    out[cols] = logl2[cols] + reading_log_terms(geometry, cols, observation, model_sdf, params)
    rest = ~active & np.isfinite(a2).any(axis=1)
    if rest.any():
        z = np.exp(a2[cols] - top + (out[cols] - logl2[cols])).sum()
        if np.exp(a2[rest] - top).sum() > params.tolerance * z:
            cols = np.flatnonzero(rest)
            out[cols] = logl2[cols] + reading_log_terms(
                geometry, cols, observation, model_sdf, params
            )
    return out.reshape(belief.grid.shape)
