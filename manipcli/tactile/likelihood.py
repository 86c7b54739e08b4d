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
    finger_closed, closed_tol: per finger, (index into the encoders, closed value) of its
    joints; a finger without a reading whose encoders are more than ``closed_tol`` (rad)
    short of closed was stopped by a part without sensors, so its sweep (computed as if
    nothing stopped it) is not held against any pose (empty: every such finger counts).
    prune_nats, tolerance: the reading terms are evaluated only for the x-y columns with a
    cell whose prior times the table terms is within ``prune_nats`` of the best cell,
    provided the mass so ignored is at most ``tolerance`` of the posterior normaliser
    (otherwise every cell is evaluated). A sparse belief then costs little.
    floor_z: object-frame height below which a reading is read as if at it (None: as
    read). The object's base rests on the table and is never touched, but a reading near
    the table has height noise (σ 5 mm) that puts it below the base, where the field's
    nearest face is the base itself, with a downward normal: the reading then counts
    against every pose that is right (a 5–10 mm error read as 30–110° off). Read at
    ``base + READING_FLOOR`` the nearest face is the side the sensor touched (the paper
    scores a reading against the face that explains it, section 4.3.1).
    pad_spacing: a pad senses contact, not where on it (section 4.3.1), and the paper
    scores it at its centre with a σ of 1 cm; a pad touched near one end of its 4.5 cm
    then reads 1–2 cm off the surface at the true pose, every time, which biases the
    belief (the tea cup's rim: a distal pad's centre 12 mm from the field on average over
    84 readings, fingertips 1–2 mm). With a spacing the pad is scored over points
    spanning its rectangle (``pad_points``, this far apart; how: ``pad_marginal``; None:
    the centre, as the paper). A deviation from the paper (docs/tactile.md).
    pad_marginal: a pad's term is −log of the mean of exp(−term) over its points (the
    contact anywhere on the pad, uniformly), not the best point's: measured at high
    uncertainty (rrg-info, 0.97, 100 trials) against the best point and the paper's centre,
    the cooler 94 / 77 / 95, the drill 96 / 95 / 91, the box 93 / 93 / 95, and the tea cup
    at low uncertainty 59 / 63 / 66. The best point let a pad on the cooler's carry handle
    fit poses all along the pad.
    unsigned_normals: score the angle between the reading's normal and the face's as a
    line's, min(d_n, π − d_n). pybullet resolves a fingertip that sinks more than half-way
    into a thin convex part (a 6 mm wall, against 5 mm of position noise) from the far
    side, and at an edge from either face, so the reading's normal is reversed while its
    position is on the surface: at the true pose 15 % of the pitcher's fingertip readings,
    16 % of the mug's, 11 % of the tea cup's and 9 % of the box's are more than 90° off
    the nearest face's normal, each then ruling the true pose out by 5–13 nats. The sign
    adds little where positions (σ 5 mm) already tell faces apart. A deviation from the
    paper (docs/tactile.md).
    reading_offset: a reading's expected signed distance from the object's surface (m),
    subtracted before scoring. pybullet reports a contact on an object's collision shape,
    which is its mesh grown by a collision margin: a sphere held 1 mm off the box's face
    reports distance 0 and its point 1 mm outside the face. Measured at the true pose, the
    fingertip readings sit 1.5–2.8 mm outside the field on average for every object (the
    margin, and noise carried round convex edges); scored as if centred on the surface
    they pull the estimate outwards from each touched face, and on a wall pinched from both
    sides (the tea cup's rim) both pulls point the same way. A deviation from the paper
    (docs/tactile.md).
    stop_match_u: a finger that closed without a reading counts against a cell (its
    ``finger_depth``) only where the cell's own stop (``first_contact_u``) is within
    this much path parameter of the observed one (a move that completed stopped at the
    path's end): the sweep was computed from the cell's stop pose and says nothing about a
    hand that stopped elsewhere, which the readings explain (a fingertip on a rim that the
    model's fingertip passes by 2 mm would otherwise rule out the right pose by 20 nats).
    A cell whose model stops just short of the end matches a move that completed: the tea
    cup's goal grasp comes down beside its wall and its model stops 0.02 before the end,
    so a grasp that closed on nothing 10 cm away had left its own MAP in place.
    """

    sigma_depth: float = 0.005
    sigma_position: Mapping[str, float] = field(default_factory=_default_sigma_position)
    sigma_angle: Mapping[str, float] = field(default_factory=_default_sigma_angle)
    trim_u: float = 0.05
    sensor_finger: Mapping[str, int] = field(default_factory=dict)
    finger_closed: Mapping[int, tuple[tuple[int, float], ...]] = field(default_factory=dict)
    closed_tol: float = 0.05
    prune_nats: float = 30.0
    tolerance: float = 1e-9
    floor_z: float | None = None
    stop_match_u: float = 0.1
    pad_spacing: float | None = 0.015
    unsigned_normals: bool = True
    pad_marginal: bool = True
    reading_offset: float = 0.001


#: at most this many points per pad axis (``pad_points``): corners, mid-sides and centre.
#: The points multiply a pad's share of the update (``belief_update`` with the Barrett's
#: palm pad: 2.5 ms as the paper's centre, 6.2 ms with 3 × 3 points, 25 ms with 5 × 5)
PAD_POINTS_MAX = 3


def pad_points(half_axes: np.ndarray, spacing: float) -> np.ndarray:
    """(k, 3) offsets from a pad's centre spanning its rectangle (``half_axes`` (2, 3)):
    a grid with the corners and at most ``spacing`` between neighbours along each side
    (at most ``PAD_POINTS_MAX`` per side)."""
    steps = []
    for a in half_axes:
        n = int(math.ceil(2.0 * float(np.linalg.norm(a)) / spacing)) + 1
        steps.append(np.linspace(-1.0, 1.0, min(max(n, 1), PAD_POINTS_MAX)))
    uu, vv = np.meshgrid(*steps, indexing="ij")
    return uu.reshape(-1, 1) * half_axes[0] + vv.reshape(-1, 1) * half_axes[1]


def _reading_points(readings, params: ObservationParams):
    """The points each reading is scored at: positions (P, 3), outward normals (P, 3),
    σ_pos and σ_ang (P,), and the reading each point belongs to (P,). A fingertip (or a
    pad without ``half_axes``, or ``pad_spacing`` None) is one point; a pad is its
    rectangle (``pad_points``), scored by the mean likelihood of its points or the best
    (``pad_marginal``), and its normal is reversed (``manipcli.tactile.observation``'s
    conventions)."""
    pos, nrm, owner, sp, sa = [], [], [], [], []
    for i, r in enumerate(readings):
        p = np.asarray(r.position, dtype=float)[None]
        n = np.asarray(r.normal, dtype=float)
        if r.kind == "pad":
            # a pad's normal points out of the pad, into what it touches; the field's
            # points out of the object (a fingertip's reading is that one)
            n = -n
            axes = getattr(r, "half_axes", None)
            if axes is not None and params.pad_spacing:
                p = p + pad_points(np.asarray(axes, dtype=float), params.pad_spacing)
        pos.append(p)
        nrm.append(np.broadcast_to(n, p.shape))
        owner += [i] * len(p)
        sp += [params.sigma_position[r.kind]] * len(p)
        sa += [params.sigma_angle[r.kind]] * len(p)
    return (np.concatenate(pos), np.concatenate(nrm), np.array(sp), np.array(sa),
            np.array(owner))  # fmt: skip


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
        self._zrows: RowPlanes | None = None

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

    def rows(self, z: np.ndarray) -> tuple[RowPlanes, np.ndarray, np.ndarray]:
        """The fine x-y planes nearest to heights z, for one gather per reading and cell.

        z: (R,) float. Returns the ``RowPlanes`` (layers built on first use), each z's
        plane index (R,) int, and the distance (R,) float from each z to the field's z
        range (to be added to the value, as ``plane`` does). A plane is the field's value
        interpolated linearly in z between two voxel layers and its renormalised gradient,
        at the fine spacing of x and y also in z, so the nearest plane is at most half a
        fine step away; beyond the field's x-y box it is extended by ``ROW_PAD`` with
        ``Plane.lookup``'s values (the nearest cell's, plus the distance to the box).
        """
        fine, spacing, (hx, hy) = self._fine()
        nz = int(self.shape[2])
        if self._zrows is None:
            self._zrows = RowPlanes.empty(self, fine, spacing, (hx, hy))
        planes = self._zrows
        w = (np.asarray(z, dtype=float).reshape(-1) - self.origin[2]) / self.resolution
        wc = np.clip(w, 0.0, nz - 1.0)
        layer = np.rint(wc * planes.fz).astype(np.int64)
        for li in np.unique(layer):
            planes.build(int(li), fine)
        return planes, layer, np.abs(w - wc) * self.resolution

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


@dataclass(eq=False)
class RowPlanes:
    """Horizontal planes of a distance field at the fine spacing in x, y and z, padded.

    data: (L, Hx·Hy, 4) float32, per plane and cell (value, unit normal) interleaved (one
    gather fetches all four); cell (i, j) of a plane sits at ``origin + spacing · (i, j)``
    (the fine grid of ``SdfSampler.plane`` moved out by ``pad`` cells). Plane l is at
    height field origin + l · spacing_z, ``fz`` planes per voxel layer. ``np.empty``
    backs ``data``: the memory of a plane is touched when it is first built.
    """

    data: np.ndarray
    built: np.ndarray
    origin: np.ndarray
    spacing: float
    shape: tuple[int, int]
    pad: int
    fz: int

    @classmethod
    def empty(
        cls, sampler: SdfSampler, fine: np.ndarray, spacing: float, shape: tuple[int, int]
    ) -> RowPlanes:
        fz = max(1, round(sampler.resolution / spacing))  # z steps like x and y
        n_layers = (int(sampler.shape[2]) - 1) * fz + 1
        pad = int(math.ceil(ROW_PAD / spacing))
        Hx, Hy = shape[0] + 2 * pad, shape[1] + 2 * pad
        return cls(
            data=np.empty((n_layers, Hx * Hy, 4), dtype=np.float32),
            built=np.zeros(n_layers, dtype=bool),
            origin=sampler.origin[:2] - pad * spacing,
            spacing=spacing,
            shape=(Hx, Hy),
            pad=pad,
            fz=fz,
        )

    def build(self, li: int, fine: np.ndarray) -> None:
        """Fill plane ``li`` from the (nz, 4, hx·hy) layers of ``SdfSampler._fine``."""
        if self.built[li]:
            return
        nz = fine.shape[0]
        k0 = min(li // self.fz, nz - 2)
        t = np.float32((li - k0 * self.fz) / self.fz)
        mix = (1 - t) * fine[k0] + t * fine[k0 + 1]  # (4, hx·hy)
        mix[1:] /= np.maximum(np.sqrt((mix[1:] ** 2).sum(axis=0)), 1e-12)
        P, (Hx, Hy) = self.pad, self.shape
        hx, hy = Hx - 2 * P, Hy - 2 * P
        grid = np.pad(mix.reshape(4, hx, hy), ((0, 0), (P, P), (P, P)), mode="edge")
        du = np.maximum(np.maximum(P - np.arange(Hx), np.arange(Hx) - (P + hx - 1)), 0)
        dv = np.maximum(np.maximum(P - np.arange(Hy), np.arange(Hy) - (P + hy - 1)), 0)
        grid[0] += (np.hypot(du[:, None], dv[None, :]) * self.spacing).astype(np.float32)
        self.data[li] = grid.reshape(4, -1).T
        self.built[li] = True


def _unit(v: np.ndarray) -> np.ndarray:
    n = np.sqrt((v * v).sum(axis=-1, keepdims=True))
    return v / np.where(n > 0, n, 1.0)


#: how far above the object's base (m) ``ObservationParams.floor_z`` is put: twice the
#: fingertips' σ, so that the base is never the nearest face of a reading on the side
READING_FLOOR = 0.01

#: target x-y spacing (m) of the planes of a sampler, and the cap on its resampled values
FINE_SPACING = 0.001
MAX_FINE = 4_000_000
#: how far (m) ``SdfSampler.rows`` extends the planes beyond the field's x-y box
ROW_PAD = 0.03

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

    A geometry depends only on the two grids and the estimate relative to the belief's
    origin, so ``cell_geometry`` keeps the last few; derived per-cell quantities are
    cached on it (``_cache``).
    """

    dx: np.ndarray
    dy: np.ndarray
    dtheta: np.ndarray
    table_index: np.ndarray
    _cache: dict[Any, Any] = field(default_factory=dict, repr=False)

    def offsets(self, cells: np.ndarray) -> np.ndarray:  # for inspection and tests
        """(m, 3) float offsets of the flat belief indices ``cells``."""
        nt = len(self.dtheta)
        ij, k = np.divmod(cells, nt)
        return np.stack([self.dx[ij], self.dy[ij], self.dtheta[k]], axis=-1)

    def translation_cells(self, spacing: float) -> tuple[np.ndarray, np.ndarray]:
        """R(-dθ) (dx, dy) in units of ``spacing``: two (nθ, nx·ny) float32 arrays (cached).

        The part of a reading's object-frame position R(-θ)(l - t) shared by all readings.
        """
        key = ("t", spacing)
        if key not in self._cache:
            ct, st = np.cos(self.dtheta)[:, None], np.sin(self.dtheta)[:, None]
            dx, dy = self.dx[None, :] / spacing, self.dy[None, :] / spacing
            tu = (ct * dx + st * dy).astype(np.float32)
            tv = (-st * dx + ct * dy).astype(np.float32)
            self._cache[key] = (tu, tv)
        return self._cache[key]

    def translation_index(self, spacing: float, row: int) -> tuple[np.ndarray, ...]:
        """``translation_cells`` rounded to whole cells (cached): iu, iv (nθ, nx·ny) int32,
        the flat index iu·row + iv of the same shape, and per θ the (min, max) of iu and iv
        (four (nθ,) arrays)."""
        key = ("ti", spacing, row)
        if key not in self._cache:
            tu, tv = self.translation_cells(spacing)
            iu, iv = np.rint(tu).astype(np.int32), np.rint(tv).astype(np.int32)
            bounds = (iu.min(axis=1), iu.max(axis=1), iv.min(axis=1), iv.max(axis=1))
            self._cache[key] = (iu, iv, iu * np.int32(row) + iv, *bounds)
        return self._cache[key]


_GEOMETRIES: dict[Any, CellGeometry] = {}
_GEOMETRY_CACHE_SIZE = 32


def cell_geometry(belief: Belief, observation: Any, table: Any) -> CellGeometry:
    """The ``CellGeometry`` of a belief for an observation's estimate and a table."""
    g, tg = belief.grid, table.grid
    est = planar_from_T(observation.T_world_obj_est)
    q = relative(est, belief.origin)  # the belief's origin in the estimate's frame
    key = (g, tg, q.tobytes())
    hit = _GEOMETRIES.get(key)
    if hit is not None:
        return hit
    cq, sq = math.cos(q[2]), math.sin(q[2])
    X, Y = g.axis(0)[:, None], g.axis(1)[None, :]
    dx = (q[0] + cq * X - sq * Y).ravel()
    dy = (q[1] + sq * X + cq * Y).ravel()
    dtheta = q[2] + g.axis(2)
    txy, _ = tg.nearest_index(np.stack([dx, dy, np.zeros_like(dx)], axis=-1))
    tt, _ = tg.nearest_index(np.stack([0 * dtheta, 0 * dtheta, dtheta], axis=-1))
    flat = ((txy[:, 0] * tg.n[1] + txy[:, 1]) * tg.n[2])[:, None] + tt[None, :, 2]
    geometry = CellGeometry(dx, dy, dtheta, flat.ravel())
    if len(_GEOMETRIES) >= _GEOMETRY_CACHE_SIZE:
        _GEOMETRIES.pop(next(iter(_GEOMETRIES)))  # the oldest
    _GEOMETRIES[key] = geometry
    return geometry


def _depth_at(table: Any, flat: np.ndarray, u: float) -> np.ndarray:
    """(N,) the table's swept-path depth of the prefix [0, u] for the given table cells."""
    return _table_depth(table, u).take(flat).astype(float)


def _table_depth(table: Any, u: float) -> np.ndarray:
    """(table cells,) float32: the swept-path depth of the prefix [0, u] of every table cell.

    Linear in u between the profile's samples, 0 before the first and the last after it.
    """
    path_u = np.asarray(table.path_u, dtype=float)
    K = len(path_u)
    dp = _profile_by_u(table)  # (K, table cells), or None: then (table cells, K) slices
    if dp is None:
        dp = np.asarray(table.depth_profile).reshape(-1, K).T  # a strided view
    j = int(np.searchsorted(path_u, u, side="right")) - 1
    if j < 0:
        return np.zeros(dp.shape[1], np.float32)
    if j >= K - 1:
        return dp[K - 1]
    t = np.float32((u - path_u[j]) / (path_u[j + 1] - path_u[j]))
    out = dp[j] * (1 - t)
    out += t * dp[j + 1]
    return out


_PROFILES: weakref.WeakKeyDictionary[Any, np.ndarray] = weakref.WeakKeyDictionary()


def _profile_by_u(table: Any) -> np.ndarray | None:
    """(K, table cells) float32: the table's depth profile with u outermost, so that the
    profile at one u is contiguous, cached per table object; None for a table that cannot
    be weakly referenced (a stand-in: copying the whole profile per update costs more than
    reading two strided slices). An ``ObservationTable``'s arrays are not modified in place.
    """
    try:
        hit = _PROFILES.get(table)
    except TypeError:  # not weak-referenceable
        return None
    K = len(table.path_u)
    if hit is None or hit.shape[0] != K:
        dp = np.asarray(table.depth_profile, dtype=np.float32).reshape(-1, K)
        hit = np.ascontiguousarray(dp.T)
        _PROFILES[table] = hit
    return hit


def _closed_fully(finger: int, q: np.ndarray, params: ObservationParams) -> bool:
    """Whether the encoders ``q`` say ``finger`` closed all the way (``finger_closed``;
    True when the hand's closed joint values are not given)."""
    closed = params.finger_closed.get(finger)
    if not closed or len(q) == 0:
        return True
    return all(abs(float(q[j]) - v) <= params.closed_tol for j, v in closed)


def _table_log_terms(table: Any, observation: Any, params: ObservationParams) -> np.ndarray:
    """(table cells,) float32: the swept-path and free-finger log terms on the table's grid.

    -d*²/2σ_d² of the (prefix of the) swept path, minus the same of each finger's closing
    sweep for the fingers that closed without a reading (see ``log_likelihood``).
    """
    if observation.arm_contact:
        depth = _table_depth(table, float(observation.stop_u) - params.trim_u)
    else:
        depth = _table_depth(table, float(np.inf))
    c = np.float32(-0.5 / params.sigma_depth**2)
    out = depth * depth
    out *= c
    if params.sensor_finger:
        touched = {
            params.sensor_finger[r.sensor]
            for r in observation.contacts
            if r.sensor in params.sensor_finger
        }
        fd = np.asarray(table.finger_depth)
        fd = fd.reshape(-1, fd.shape[-1])
        # A finger's sweep was computed from the cell's own stop; it says nothing about a
        # hand that stopped elsewhere (a fingertip on a rim the model's passes by 2 mm)
        # (a move that completed stopped at the path's end: a cell whose model stops just
        # short of it ends where the hand did, and its sweep holds)
        u_end = np.float32(np.asarray(table.path_u, dtype=float)[-1])
        fc = np.minimum(np.asarray(table.first_contact_u, dtype=np.float32).reshape(-1), u_end)
        u_obs = np.float32(observation.stop_u) if observation.arm_contact else u_end
        same = np.abs(fc - u_obs) <= params.stop_match_u
        q = np.asarray(observation.joints, dtype=float).reshape(-1)
        for f in range(fd.shape[1]):
            if f in touched or not _closed_fully(f, q, params):
                continue
            out += np.where(same, c * fd[:, f] ** 2, np.float32(0))
    return out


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
    d_f = SDF(l_i) − ``reading_offset`` (signed: a reading is expected that far outside
    the surface); f*'s normal is the SDF's gradient there, and d_n the angle between
    n_i and that normal (as lines with ``unsigned_normals``).

    The field is read at a sample of ``SdfSampler.rows`` (1 mm apart): the one at
    round(R(-θ) l_i) - round(R(-θ) t_e), in fine cells, so that the second part is
    computed once for all readings and the index of a reading and cell is one subtraction;
    the sample is at most one cell (1 mm) per axis in x, y and half a cell in z from the
    reading, well inside the sensors' σ (5 mm, 1 cm). All readings at once: one gather of
    (value, normal) per cell and reading, and one batched product gives both the scaled
    value and cos d_n.
    """
    readings = tuple(observation.contacts)
    nt = len(geometry.dtheta)
    m = len(columns)
    if not readings or m == 0:
        return np.zeros((m, nt))
    sampler = sdf_sampler(sdf)
    T_est_world = np.linalg.inv(np.asarray(observation.T_world_obj_est, dtype=float))
    # (R, 3) one row per scored point: a pad's rectangle is several (``_reading_points``)
    pos, nrm, sp, sa, owner = _reading_points(readings, params)
    pos = pos @ T_est_world[:3, :3].T + T_est_world[:3, 3]
    nrm = nrm @ T_est_world[:3, :3].T
    nrm /= np.maximum(np.linalg.norm(nrm, axis=1, keepdims=True), 1e-12)
    if params.floor_z is not None:
        pos[:, 2] = np.maximum(pos[:, 2], params.floor_z)
    planes, layer, z_out = sampler.rows(pos[:, 2])
    fs, (Hx, Hy) = planes.spacing, planes.shape
    R = len(pos)
    ct, st = np.cos(geometry.dtheta), np.sin(geometry.dtheta)  # (nθ,)
    org = planes.origin
    # per reading and θ: the reading rotated into the object frame, in whole fine cells
    lu = np.rint((ct * pos[:, :1] + st * pos[:, 1:2] - org[0]) / fs).astype(np.int32)  # (R, nθ)
    lv = np.rint((-st * pos[:, :1] + ct * pos[:, 1:2] - org[1]) / fs).astype(np.int32)
    iu, iv, tflat, umin, umax, vmin, vmax = geometry.translation_index(fs, Hy)
    if m != tflat.shape[1] or not np.array_equal(columns, np.arange(m)):
        iu, iv, tflat = iu[:, columns], iv[:, columns], tflat[:, columns]
        umin, umax, vmin, vmax = iu.min(axis=1), iu.max(axis=1), iv.min(axis=1), iv.max(axis=1)
    base = lu * np.int32(Hy) + lv + (layer.astype(np.int32) * np.int32(Hx * Hy))[:, None]
    idx = base[:, :, None] - tflat[None]  # (R, nθ, m)
    # readings some of whose cells fall off the padded planes: clipped onto the field's
    # box, and the distance to it added to the value (as ``Plane.lookup``)
    off = (lu - umax < 0) | (lu - umin >= Hx) | (lv - vmax < 0) | (lv - vmin >= Hy)
    extra = {}
    P = planes.pad
    for r in np.flatnonzero(off.any(axis=1)):
        u, v = lu[r][:, None] - iu, lv[r][:, None] - iv
        uc, vc = np.clip(u, P, Hx - 1 - P), np.clip(v, P, Hy - 1 - P)
        extra[r] = (np.hypot(u - uc, v - vc) * fs).astype(np.float32)
        idx[r] = uc * Hy + vc + layer[r] * (Hx * Hy)
    cells = planes.data.reshape(-1, 4).take(idx, axis=0)  # (R, nθ, m, 4)
    # per reading and θ, the reading's normal in the object frame: cos d_n = cells @ w,
    # shrunk by 1e-6 so that float32 unit vectors never give |cos| > 1 (arccos's domain;
    # the angle then errs by at most 1.5e-3 rad, next to σ of 30° and 90°)
    f32 = np.float32
    w = np.empty((R, nt, 4, 1), f32)
    w[:, :, 0, 0] = 0.0
    w[:, :, 1, 0] = ct * nrm[:, :1] + st * nrm[:, 1:2]
    w[:, :, 2, 0] = -st * nrm[:, :1] + ct * nrm[:, 1:2]
    w[:, :, 3, 0] = nrm[:, 2:3]
    w *= f32(1.0 - 1e-6)
    angle = np.matmul(cells, w)[..., 0]  # (R, nθ, m): a batch of small products
    if params.unsigned_normals:
        np.abs(angle, out=angle)
    np.arccos(angle, out=angle)
    np.multiply(angle, angle, out=angle)
    value = cells[..., 0]  # (R, nθ, m) signed distance, a strided view
    for r in range(R):
        if z_out[r] != 0:
            extra[r] = extra.get(r, f32(0)) + f32(z_out[r])
    if extra:
        value = value.copy()
        for r, e in extra.items():
            value[r] += e
    if params.reading_offset:
        value = value - f32(params.reading_offset)
    d2 = np.multiply(value, value)
    if len(pos) == len(readings):  # one point per reading
        # Σ_r d_f²/2σ_pos,r² + d_n²/2σ_ang,r²: two products over the readings
        total = (0.5 / sp**2).astype(f32) @ d2.reshape(R, -1)
        total += (0.5 / sa**2).astype(f32) @ angle.reshape(R, -1)
        return -total.reshape(nt, m).T.astype(np.float64)
    # a pad's points, one run per reading (owner is sorted): their mean, or the best
    terms = (0.5 / sp**2).astype(f32)[:, None] * d2.reshape(R, -1)
    terms += (0.5 / sa**2).astype(f32)[:, None] * angle.reshape(R, -1)
    starts = np.flatnonzero(np.r_[True, owner[1:] != owner[:-1]])
    sizes = np.diff(np.r_[starts, len(terms)])
    # per reading: a fingertip's row as it is; a pad's run reduced alone (numpy's reduceat
    # over all the rows costs 5 times as much, for the same numbers)
    best = np.empty((len(starts), terms.shape[1]), f32)
    for i, (a, n) in enumerate(zip(starts, sizes, strict=True)):
        if n == 1:
            best[i] = terms[a]
            continue
        run = terms[a : a + n]
        b = run.min(axis=0)
        if params.pad_marginal:
            # the contact anywhere on the pad, uniformly: −log mean_k exp(−t_k)
            mean = np.add.reduceat(np.exp(b - run), [0], axis=0)[0] / f32(n)
            b = b - np.log(mean)
        best[i] = b
    return -best.sum(axis=0).reshape(nt, m).T.astype(np.float64)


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
    logl, _ = _evaluate(belief, observation, table, model_sdf, params or ObservationParams())
    return logl.reshape(belief.grid.shape)


def _evaluate(
    belief: Belief,
    observation: Any,
    table: Any,
    model_sdf: Any,
    params: ObservationParams,
    posterior: bool = False,
) -> tuple[np.ndarray, np.ndarray | None]:
    """log Pr(o | s′, a) as ``log_likelihood`` (nx·ny, nθ) and, if ``posterior``, the
    unnormalised posterior b(s′) Pr(o | s′, a) / c (same shape; None if it underflowed).

    The table terms are evaluated on the table's grid and gathered once; the pruning bound
    b(s′) · G(table terms) is computed in linear space (every Gaussian is at most 1), so
    it is also the first factor of the posterior.
    """
    geometry = cell_geometry(belief, observation, table)
    nt = belief.grid.n[2]
    logl = _table_log_terms(table, observation, params).take(geometry.table_index)
    logl = logl.astype(np.float64).reshape(-1, nt)
    readings = tuple(observation.contacts)
    p = belief.p.reshape(-1, nt)
    if not readings:
        return logl, (p * np.exp(logl) if posterior else None)
    # a = b(s′) · G(table terms) bounds each cell's posterior mass (the reading terms are
    # at most 1). Every cell is within prune_nats of the best when even the least prior
    # times the least table factor is: then nothing is pruned, and a is not needed apart
    # from the posterior itself (one exponential)
    p_min, p_max = float(p.min()), float(p.max())
    if p_min > 0 and math.log(p_min) + float(logl.min()) >= math.log(p_max) - params.prune_nats:
        terms = reading_log_terms(geometry, np.arange(len(p)), observation, model_sdf, params)
        logl += terms
        return logl, (p * np.exp(logl) if posterior else None)
    a = p * np.exp(logl)
    top = float(a.max())
    if top > 1e-250 and float(a.min()) >= top * math.exp(-params.prune_nats):
        # every cell is within prune_nats of the best: nothing to prune
        terms = reading_log_terms(geometry, np.arange(len(a)), observation, model_sdf, params)
        logl += terms
        return logl, (a * np.exp(terms) if posterior else None)
    col = a.max(axis=1)
    if not top > 1e-250:  # (nearly) everything underflowed: bound in log space
        with np.errstate(divide="ignore"):
            la = np.log(p) + logl
        lt = float(np.max(la))
        if not np.isfinite(lt):
            return logl, None
        a = np.exp(la - lt)
        col = a.max(axis=1)
        top = 1.0
    # prune whole x-y columns (all θ of one position): per-θ terms then broadcast
    active = col >= top * math.exp(-params.prune_nats)
    cols = np.flatnonzero(active)
    if len(cols) == len(active):  # nothing pruned
        terms = reading_log_terms(geometry, cols, observation, model_sdf, params)
        logl += terms
        return logl, (a * np.exp(terms) if posterior else None)
    out = np.full(logl.shape, -np.inf)
    post = np.zeros(logl.shape) if posterior else None
    terms = reading_log_terms(geometry, cols, observation, model_sdf, params)
    out[cols] = logl[cols] + terms
    rest = ~active & (p > 0).any(axis=1)
    z = float((a[cols] * np.exp(terms)).sum())
    if post is not None:
        post[cols] = a[cols] * np.exp(terms)
    if rest.any() and a[rest].sum() > params.tolerance * z:
        cols = np.flatnonzero(rest)
        terms = reading_log_terms(geometry, cols, observation, model_sdf, params)
        out[cols] = logl[cols] + terms
        if post is not None:
            post[cols] = a[cols] * np.exp(terms)
    return out, post
