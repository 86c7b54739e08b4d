"""Computing the observation table Ω(w, e) of a WRT without a simulator (paper section 4.4).

The relative-transformation insight: the nominal observation of a WRT depends only on
the offset e between the true and the estimated object pose, so one trajectory, executed
for ONE estimated pose (by default the estimated object at the world origin), is checked
against the object placed at every offset of the grid.

Geometry only, no pybullet: the hand is a cloud of surface points
(``hand.surface_points`` at the WRT's preshape, ``hand.forward_kinematics``); the object
is the distance field of the shape the hand touches (``touch_field``: the model's convex
parts, ``ObjectModel.contact_sdf()``, negative inside). At each path sample
the points are moved into the frame of the object at each offset and the field is read:

- penetration depth = max(-sdf) over the points (0 when clear), accumulated along the
  path into ``depth_profile`` (it saturates at ``depth_cap``: once an offset is that deep
  its later samples are not evaluated, the Gaussian of section 4.3 is ~0 there anyway);
- first contact = the first sample with depth > 0, refined by interpolating the clearance
  of the sample before (``first_contact_u``); the hand stops there (or at the end);
- at the stop pose each finger closes along ``hand.closing_path`` until one of its points is
  within ``contact_margin`` of the surface (or it is fully closed); ``finger_depth`` is how
  deep the whole closing sweep, as if it had not stopped, goes into the object: its deepest
  penetration or the distance its points travel while inside, whichever is more (a sweep
  through a thin handle or wall penetrates at most half its thickness, and would then
  barely count against the pose: the tactile paper's "inaccurate collision depth
  calculations for objects with thin features", section 5.2);
- a sensor touches when a point of its area (its link's points within the rectangle
  ``centre``/``normal``/``size``; in-plane axes: u1 the link axis least aligned with the
  normal, u2 = normal × u1) is within ``contact_margin``; its nominal location is that
  point and its normal the object's outward normal there (the field's gradient).

Why the SDF and not python-fcl or trimesh ray casts: the field is a trilinear lookup, one
vectorised gather for ~10⁶ points, while a mesh distance query is orders of magnitude
slower per point; its error is the field's resolution (5 mm voxels, trilinear: ~1 mm on
flat faces, more at sharp edges), below the observation noise of section 4.3 (5 mm, 1 cm).

Speed: offsets are vectorised per θ slice (all (dx, dy) at once); path samples whose hand
points are nowhere near the object's bounding cylinder (grown by the grid's reach) are
skipped; points whose distance at the centre of the active offsets exceeds those offsets'
spread plus one path step are dropped (the field is 1-Lipschitz); symmetric objects compute
only the distinct θ within one period (one θ for C∞).
"""

from __future__ import annotations

import functools
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from manipcli.tactile.grid import GridSpec
from manipcli.tactile.table import ObservationTable, is_current, table_input_hash
from manipcli.tactile.transition import _one_blas_thread
from manipcli.tactile.wrt import WRT, interpolate_path, open_joints
from manipcli.transforms import inv


def touch_field(model: Any) -> Any:
    """The distance field of the shape a hand touching ``model``'s simulated body feels:
    ``ObjectModel.contact_sdf`` (its convex parts), or ``sdf()`` for a model without one.
    The tables and the belief update both score contacts against it."""
    contact = getattr(model, "contact_sdf", None)
    return contact() if contact is not None else model.sdf()


class _Field:
    """Fast reads of a ``SignedDistanceField``.

    ``__call__`` (the bulk queries) reads the nearest value of a copy of the field resampled
    (trilinearly) at a third of the voxel size (a half or the original one for big fields):
    one gather per point instead of eight; against the trilinear field the error is at most
    its change over half a fine voxel's diagonal (measured: 2.7 mm at a half of 5 mm voxels
    near edges, far less on faces).
    Outside the grid it gives the nearest boundary value, a lower bound of the distance
    there (the grid extends beyond the object by the model's padding, 3 cm by default), which
    is all the contact tests need. ``exact`` and ``normal`` interpolate trilinearly.
    """

    #: the resampled copy stays below this many voxels (else it keeps the original voxels)
    MAX_FINE = 8_000_000

    def __init__(self, sdf: Any) -> None:
        self.sdf = sdf
        v = np.ascontiguousarray(sdf.values, dtype=np.float32)
        factor = next((k for k in (3, 2) if v.size * k**3 <= self.MAX_FINE), 1)
        res = float(sdf.resolution) / factor
        shape = (np.array(v.shape) - 1) * factor + 1
        if factor > 1:
            axes = [sdf.origin[a] + res * np.arange(shape[a]) for a in range(3)]
            grid = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
            v = sdf(grid).astype(np.float32).reshape(tuple(shape))
        self.flat = v.ravel()
        self.origin = np.asarray(sdf.origin, dtype=np.float32)
        self.inv_res = np.float32(1.0 / res)
        self.res = res
        self.hi = (np.array(v.shape) - 1).astype(np.int32)
        # int32 indices: the resampled grid stays below MAX_FINE voxels
        self.strides = np.array([v.shape[1] * v.shape[2], v.shape[2], 1], dtype=np.int32)

    def __call__(self, p: np.ndarray) -> np.ndarray:
        """(..., 3) points, object frame -> (...) float32 signed distance (nearest value)."""
        u = (np.asarray(p, dtype=np.float32) - self.origin) * self.inv_res + np.float32(0.5)
        i = np.clip(u.astype(np.int32), 0, self.hi)  # u < 0 truncates to 0: clipped anyway
        return self.flat[i @ self.strides]

    def shifted(self, q: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Distances of points ``q - (d, 0)``: q (m, 3), d (n, 2) -> (n, m) float32.

        The same nearest-value read as ``__call__`` for every point at every shift, with
        the z index computed once per point (it does not depend on the shift).
        """
        q = np.asarray(q, dtype=np.float32)
        d = np.asarray(d, dtype=np.float32)
        inv, half = self.inv_res, np.float32(0.5)
        iz = np.clip(((q[:, 2] - self.origin[2]) * inv + half).astype(np.int32), 0, self.hi[2])
        flat = None
        for a in (0, 1):
            qa = (q[:, a] - self.origin[a]) * inv + half
            ia = (qa[None, :] - (d[:, a] * inv)[:, None]).astype(np.int32)
            np.maximum(ia, 0, out=ia)
            np.minimum(ia, self.hi[a], out=ia)
            ia *= self.strides[a]
            if flat is None:
                flat = ia
            else:
                flat += ia
        flat += iz[None, :] * self.strides[2]
        return self.flat[flat]

    def affine(self, A: np.ndarray, b: np.ndarray, pts: np.ndarray) -> np.ndarray:
        """Distances of ``A[i] @ p + b[i]`` for every pose i and point p -> (n, m) float32.

        A (n, 3, 3), b (n, 3): hand frame -> object frame per pose; pts (m, 3), hand frame.
        The three coordinates of every pose and point come out of one product
        (3n, 4) @ (4, m) with the scale to voxels and the origin folded in.
        """
        pts = np.asarray(pts, dtype=np.float32)
        n, m = len(A), len(pts)
        M = np.empty((3, n, 4), np.float32)
        M[:, :, :3] = np.transpose(A, (1, 0, 2))
        M[:, :, 3] = (np.asarray(b, dtype=np.float32) - self.origin).T
        M *= self.inv_res
        M[:, :, 3] += np.float32(0.5)
        ph = np.empty((4, m), np.float32)
        ph[:3] = pts.T
        ph[3] = 1.0
        u = (M.reshape(3 * n, 4) @ ph).reshape(3, n, m)
        i = u.astype(np.int32)  # u < 0 truncates toward 0: clipped to 0 anyway
        np.clip(i, 0, self.hi[:, None, None], out=i)
        flat = i[0] * self.strides[0]
        flat += i[1] * self.strides[1]
        flat += i[2]
        return self.flat[flat]

    def lattice(self, span: float) -> _Lattice:
        """The field padded in x and y for ``_Lattice.min_reads`` of offsets spanning up to
        ``span`` (m) per axis in one call (the last one is cached)."""
        p = int(math.ceil(max(span, 0.0) / self.res)) + 3
        pad = (p, p, 0)
        cache = self.__dict__.setdefault("_lattices", {})
        if pad not in cache:
            cache.clear()  # one at a time: they can be large
            cache[pad] = _Lattice(self, pad)
        return cache[pad]

    def exact(self, p: np.ndarray) -> np.ndarray:
        """(n, 3) -> (n,) trilinear signed distance (``SignedDistanceField.__call__``)."""
        return self.sdf(np.asarray(p, dtype=float))

    def normal(self, p: np.ndarray) -> np.ndarray:
        """(n, 3) points -> (n, 3) unit outward normals (central differences)."""
        p = np.asarray(p, dtype=float).reshape(-1, 3)
        h = 0.5 * float(self.sdf.resolution)
        g = np.stack([self.exact(p + h * e) - self.exact(p - h * e) for e in np.eye(3)], -1)
        norm = np.linalg.norm(g, axis=-1, keepdims=True)
        return (g / np.maximum(norm, 1e-12)).astype(np.float32)


class _Lattice:
    """Nearest reads of a ``_Field`` at many points, each shifted by many x-y offsets.

    The field is padded in x and y with its edge values (so reads within the padding equal
    the field's clipped reads; the padding need only span the offsets of one call, see
    ``min_reads``) and an offset d is split once into whole voxels and a fraction
    rounded to 1/Q voxel, so that the flat index of point p shifted by -d is
    ``base[class(d), p] - whole(d)``: one table of Q² rows per set of points, one row copy
    and one subtraction per (offset, point) instead of per-axis arithmetic. The read is
    then that of ``_Field.shifted`` for an offset moved by at most 1/(2Q) voxel per axis
    (0.1 mm at 1.7 mm voxels), far below the field's own error.
    """

    Q = 8

    def __init__(self, field: _Field, pad: tuple[int, int, int]) -> None:
        n = field.hi + 1
        v = field.flat.reshape(tuple(int(x) for x in n))
        self.values = np.pad(v, [(p, p) for p in pad], mode="edge").ravel()
        self.pad = np.array(pad, dtype=np.int64)
        shape = n + 2 * self.pad
        self.hi = shape - 1
        if self.values.size >= 2**31:
            raise ValueError("the padded field is too large for int32 indices")
        self.strides = np.array([shape[1] * shape[2], shape[2], 1], dtype=np.int64)
        self.field = field

    def offsets(self, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(n, 2) x-y offsets -> whole-voxel part (n, 2) int, its flat index (n,) int32 and
        the fraction class (n,) int of each (see the class docstring)."""
        # float32 as ``_Field.shifted``, so that reads on a voxel boundary round alike
        u = (np.asarray(d, dtype=np.float32) * self.field.inv_res).astype(np.float64)
        whole = np.floor(u)
        c = np.rint((u - whole) * self.Q).astype(np.int64)
        whole = whole.astype(np.int64) + c // self.Q  # a fraction rounded up to 1
        c %= self.Q
        flat = (whole[:, 0] * self.strides[0] + whole[:, 1] * self.strides[1]).astype(np.int32)
        return whole, flat, c[:, 0] * self.Q + c[:, 1]

    def min_reads(
        self, q: np.ndarray, offsets: tuple[np.ndarray, np.ndarray, np.ndarray]
    ) -> np.ndarray | None:
        """min over the points q (m, 3) of the reads at q - (d, 0), for each of the offsets
        (``offsets(d)``, n of them) -> (n,) float32; None when the offsets span more than
        the padding (the caller then uses ``_Field.shifted``)."""
        whole, dflat, cls = offsets
        Q = self.Q
        f = self.field  # float32 as ``_Field.shifted``
        u = (np.asarray(q, dtype=np.float32) - f.origin) * f.inv_res + np.float32(0.5)
        iq = np.floor(u)
        frac = u - iq
        iq = iq.astype(np.int64) + self.pad
        # z is not shifted: clipped as the field clips
        np.clip(iq[:, 2], 0, self.hi[2], out=iq[:, 2])
        # every x-y read is at iq - whole - {0, 1}. A point all of whose reads along an
        # axis fall beyond one face of the field's box reads that face's values whatever
        # its distance: it is moved to the nearest index doing the same, so the padding
        # only has to span the offsets
        wmin, wmax = whole.min(axis=0), whole.max(axis=0)
        for a in (0, 1):
            first, last = self.pad[a], self.pad[a] + self.field.hi[a]  # the box's faces
            np.minimum(iq[:, a], last + wmax[a] + 1, out=iq[:, a])
            np.maximum(iq[:, a], first + wmin[a], out=iq[:, a])
        lo = iq[:, :2].min(axis=0) - wmax - 1
        hi = iq[:, :2].max(axis=0) - wmin
        if (lo < 0).any() or (hi > self.hi[:2]).any():
            return None  # offsets wider than the padding
        base = (iq @ self.strides).astype(np.int32)  # (m,)
        steps = np.arange(Q) / Q
        # floor(u - whole - c/Q) = iq - whole - [frac < c/Q], per axis
        bx = (frac[None, :, 0] < steps[:, None]) * np.int32(self.strides[0])  # (Q, m)
        by = (frac[None, :, 1] < steps[:, None]) * np.int32(self.strides[1])
        table = (base[None, None, :] - bx[:, None, :] - by[None, :, :]).reshape(Q * Q, -1)
        idx = table.take(cls, axis=0)
        idx -= dflat[:, None]
        return self.values.take(idx).min(axis=1)


@functools.lru_cache(maxsize=4)
def _field_of(sdf: Any) -> _Field:
    """The resampled field of ``sdf`` (kept for the next WRT of the same object)."""
    return _Field(sdf)


def _path_params(poses: np.ndarray, per_segment: int, max_step: float) -> np.ndarray:
    """(K,) path parameters: at least ``per_segment`` per segment, ≤ ``max_step`` apart."""
    us = []
    for i in range(len(poses) - 1):
        length = float(np.linalg.norm(poses[i + 1, :3, 3] - poses[i, :3, 3]))
        n = max(per_segment, int(math.ceil(length / max_step)))
        us.append(i + np.arange(n) / n)
    us.append(np.array([float(len(poses) - 1)]))
    return np.concatenate(us)


def _sensor_masks(hand: Any, points: dict[str, np.ndarray], spacing: float) -> list[np.ndarray]:
    """Per sensor, the indices of its link's points that lie on the sensor's area."""
    out = []
    for s in hand.sensors:
        p = points[s.link]
        c = np.asarray(s.centre, dtype=float)
        n = np.asarray(s.normal, dtype=float)
        n = n / np.linalg.norm(n)
        axis = int(np.argmin(np.abs(n)))
        e = np.eye(3)[axis]
        u1 = e - (e @ n) * n
        u1 /= np.linalg.norm(u1)
        u2 = np.cross(n, u1)
        d = p - c
        slab = np.abs(d @ n) <= 0.75 * spacing + 0.001
        size = np.asarray(s.size, dtype=float)
        mask = np.zeros(len(p), dtype=bool)
        for s1, s2 in ((size[0], size[1]), (size[1], size[0])):
            mask = (
                slab
                & (np.abs(d @ u1) <= 0.5 * s1 + 0.5 * spacing)
                & (np.abs(d @ u2) <= 0.5 * s2 + 0.5 * spacing)
            )
            if mask.any():
                break
        idx = np.nonzero(mask)[0]
        if len(idx) == 0:  # a sensor smaller than the point spacing: its nearest point
            idx = np.array([int(np.argmin(np.linalg.norm(d, axis=1)))])
        out.append(idx)
    return out


@dataclass
class _Hand:
    """The hand prepared for one WRT: point groups (palm, one per finger) and sensors."""

    groups: list[list[str]]  # links per group: [non-finger links, finger 0 links, ...]
    link_pts: dict[str, np.ndarray]  # link frame points
    sensor_group: list[int]
    sensor_cols: list[np.ndarray]  # columns into the group's concatenated points


def _prepare_hand(hand: Any, q_pre: np.ndarray, spacing: float) -> _Hand:
    names = list(hand.joint_names)
    fk0 = hand.forward_kinematics(q_pre)
    finger_links: list[list[str]] = []
    for f in range(len(hand.finger_chains)):
        q1 = q_pre.copy()
        last = np.asarray(hand.closing_path(f, 2), dtype=float)[-1]
        for j in hand.finger_chains[f]:
            q1[names.index(j)] = last[names.index(j)]
        fk1 = hand.forward_kinematics(q1)
        finger_links.append(sorted(k for k in fk0 if not np.allclose(fk0[k], fk1[k], atol=1e-9)))
    link_pts = {k: np.asarray(v, dtype=float) for k, v in hand.surface_points(spacing).items()}
    moving = {k for links in finger_links for k in links}
    palm = sorted(k for k in link_pts if k not in moving)
    groups = [palm] + [[k for k in links if k in link_pts] for links in finger_links]
    masks = _sensor_masks(hand, link_pts, spacing)
    sensor_group, sensor_cols = [], []
    for s, mask in zip(hand.sensors, masks, strict=True):
        g = next(i for i, links in enumerate(groups) if s.link in links)
        start = 0
        for k in groups[g]:
            if k == s.link:
                break
            start += len(link_pts[k])
        sensor_group.append(g)
        sensor_cols.append(start + mask)
    return _Hand(groups, link_pts, sensor_group, sensor_cols)


def _group_points(prep: _Hand, fk: dict[str, np.ndarray], g: int) -> np.ndarray:
    """(m, 3) points of group ``g`` in the hand frame for link poses ``fk``."""
    parts = [prep.link_pts[k] @ fk[k][:3, :3].T + fk[k][:3, 3] for k in prep.groups[g]]
    return np.concatenate(parts) if parts else np.zeros((0, 3))


def compute_table(
    model: Any,
    hand: Any,
    wrt: WRT,
    grid: GridSpec,
    *,
    samples_per_segment: int = 8,
    max_step: float = 0.005,
    point_spacing: float = 0.008,
    closing_samples: int = 64,
    contact_margin: float = 0.003,
    depth_cap: float = 0.025,
    T_world_obj_est: np.ndarray | None = None,
    input_hash: str | None = None,
) -> ObservationTable:
    """The observation table of ``wrt`` over the offsets of ``grid`` (module docstring).

    ``samples_per_segment``/``max_step`` (m): path sampling (at least that many samples
    per segment, at most that far apart); ``point_spacing`` (m): hand surface points;
    ``closing_samples``: joint vectors per finger closing; ``contact_margin`` (m): a point
    this close to the surface touches; ``depth_cap`` (m): where the depth profile
    saturates; ``T_world_obj_est`` (4, 4): the estimated pose the path is computed for
    (default identity). ``input_hash``: default ``table_input_hash`` of the inputs.
    """
    t_start = time.perf_counter()
    T_est = np.eye(4) if T_world_obj_est is None else np.asarray(T_world_obj_est, dtype=float)
    params = table_params(
        samples_per_segment=samples_per_segment,
        max_step=max_step,
        point_spacing=point_spacing,
        closing_samples=closing_samples,
        contact_margin=contact_margin,
        depth_cap=depth_cap,
        T_world_obj_est=T_world_obj_est,
    )
    if input_hash is None:
        input_hash = table_input_hash(model, hand, wrt, grid, params)
    field = _field_of(touch_field(model))
    names = list(hand.joint_names)
    q_pre = open_joints(hand, wrt.preshape)
    prep = _prepare_hand(hand, q_pre, point_spacing)
    fk_pre = hand.forward_kinematics(q_pre)
    P_hand = np.concatenate([_group_points(prep, fk_pre, g) for g in range(len(prep.groups))])

    # the path in the estimated object's frame
    poses = inv(T_est) @ wrt.world_path(T_est)
    path_u = _path_params(poses, samples_per_segment, max_step)
    T_path = interpolate_path(poses, path_u)
    P_path = (np.einsum("kij,mj->kmi", T_path[:, :3, :3], P_hand) + T_path[:, None, :3, 3]).astype(
        np.float32
    )
    disp = np.zeros(len(path_u))
    disp[1:] = np.linalg.norm(P_path[1:] - P_path[:-1], axis=2).max(axis=1)

    # closing: per finger, the joint vectors of its sweep
    n_close = closing_samples if wrt.close else 1
    closing: list[list[dict[str, np.ndarray]]] = []
    for f in range(len(hand.finger_chains)):
        rows = np.asarray(hand.closing_path(f, n_close), dtype=float) if wrt.close else None
        fks = []
        for k in range(n_close):
            q = q_pre.copy()
            if rows is not None:
                for j in hand.finger_chains[f]:
                    q[names.index(j)] = rows[k, names.index(j)]
            fks.append(hand.forward_kinematics(q))
        closing.append(fks)
    finger_pts = [
        np.stack([_group_points(prep, fk, f + 1) for fk in closing[f]]).astype(np.float32)
        for f in range(len(closing))
    ]  # (n_close, m_f, 3) per finger, hand frame
    palm_pts = _group_points(prep, fk_pre, 0).astype(np.float32)
    # how far a finger point moves from one closing sample to the next (0 before the first)
    fdisp = [
        np.concatenate([[0.0], np.linalg.norm(np.diff(fp, axis=0), axis=2).max(axis=1)])
        for fp in finger_pts
    ]

    # offsets and the distinct θ
    nx, ny, nt = grid.n
    xs, ys, ts = grid.axis(0), grid.axis(1), grid.axis(2)
    D = np.stack(np.meshgrid(xs, ys, indexing="ij"), -1).reshape(-1, 2).astype(np.float32)
    if model.symmetry_order == 0:
        wrapped = np.zeros_like(ts)
    else:
        period = 2.0 * math.pi / model.symmetry_order
        wrapped = (ts + 0.5 * period) % period - 0.5 * period
    uniq, inverse = np.unique(np.round(wrapped, 9), return_inverse=True)

    verts = np.asarray(model.mesh().vertices, dtype=float)
    rho = float(np.linalg.norm(verts[:, :2], axis=1).max())
    zlo, zhi = float(verts[:, 2].min()), float(verts[:, 2].max())
    reach = float(np.linalg.norm(D, axis=1).max())
    tol = contact_margin + max_step
    # points farther than ``pad`` from the cylinder that holds the object at every offset
    # are "not near": at least pad from the object wherever it is
    pad = 0.04
    near_xy = rho + reach + pad

    K, S, F = len(path_u), len(hand.sensors), len(closing)
    n = len(D)
    out = {
        "first": np.full((len(uniq), n), np.inf, np.float32),
        "depth": np.zeros((len(uniq), n, K), np.float32),
        "touch": np.zeros((len(uniq), n, S), bool),
        "points": np.full((len(uniq), n, S, 3), np.nan, np.float32),
        "normals": np.full((len(uniq), n, S, 3), np.nan, np.float32),
        "fdepth": np.zeros((len(uniq), n, F), np.float32),
    }
    # blocks of offsets (about 4 cm across) share one point-pruning query per path sample
    ix, iy = np.meshgrid(np.arange(nx), np.arange(ny), indexing="ij")
    bx = np.clip(int(math.ceil((nx - 1) * grid.step[0] / 0.04)), 1, 4)
    by = np.clip(int(math.ceil((ny - 1) * grid.step[1] / 0.04)), 1, 4)
    label = ((ix * bx) // nx * by + (iy * by) // ny).ravel()
    blocks = []
    for b in np.unique(label):
        members = np.nonzero(label == b)[0]
        dc = 0.5 * (D[members].min(0) + D[members].max(0))
        blocks.append((dc, float(np.linalg.norm(D[members] - dc, axis=1).max()), b))
    # the lattice reads of the path: one block's offsets at a time, rotated by θ
    lattice = field.lattice(2.0 * max(r for _, r, _ in blocks))
    # small products: BLAS threads would only wait for cores here
    with _one_blas_thread():
        for ti, theta in enumerate(uniq):
            c, s = math.cos(theta), math.sin(theta)
            # est frame -> true object frame: R(-θ) (p - d)
            R_inv = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]], np.float32)

            def to_obj(p: np.ndarray, d: np.ndarray, R_inv: np.ndarray = R_inv) -> np.ndarray:
                shape = np.broadcast_shapes(p.shape[:-1], d.shape[:-1])
                q = np.empty((*shape, 3), np.float32)
                q[..., :2] = p[..., :2] - d
                q[..., 2] = p[..., 2]
                return q @ R_inv.T

            Dr = D @ R_inv[:2, :2].T  # the offsets in the same rotated frame
            lattice_offsets = lattice.offsets(Dr)
            mins = np.full((n, K), np.inf, np.float32)
            running = np.zeros(n, np.float32)
            active = np.ones(n, bool)
            # lower bound of each offset's clearance at the previous sample (sphere tracing:
            # the field is 1-Lipschitz and no hand point moves more than disp[j] per sample)
            bound = np.full(n, pad, np.float32)
            for j in range(K):
                P = P_path[j]
                near = (
                    (np.hypot(P[:, 0], P[:, 1]) <= near_xy)
                    & (P[:, 2] >= zlo - pad)
                    & (P[:, 2] <= zhi + pad)
                )
                if not near.any():
                    bound[:] = pad
                    continue
                bound -= disp[j]
                idx = np.nonzero(active & (bound <= contact_margin))[0]
                mins[:, j] = np.maximum(bound, 0.0)
                if len(idx) == 0:
                    continue
                Pr = P[near] @ R_inv.T  # rotated into the object's orientation; shifts follow
                limit = max(tol + 2.0 * disp[min(j + 1, K - 1)], 0.02)
                idx_label = label[idx]
                for dc, r, lab in blocks:
                    sel = idx[idx_label == lab] if len(blocks) > 1 else idx
                    if len(sel) == 0:
                        continue
                    s0 = field.shifted(Pr, (R_inv[:2, :2] @ dc)[None])[0]
                    # points farther than ``limit`` from every offset's object in the block are
                    # left out, so the clearance is only known up to it (and up to tol for the
                    # points not near)
                    keep = s0 - r <= limit
                    if not keep.any():
                        mins[sel, j] = bound[sel] = min(max(float(s0.min()) - r, 0.0), limit, pad)
                        continue
                    sd = None
                    if len(sel) >= _Lattice.Q**2 // 2:  # else the table costs more than it saves
                        sd = lattice.min_reads(Pr[keep], tuple(o[sel] for o in lattice_offsets))
                    if sd is None:
                        sd = field.shifted(Pr[keep], Dr[sel]).min(axis=1)
                    mins[sel, j] = sd
                    bound[sel] = np.minimum(sd, min(limit, pad))
                    running[sel] = np.maximum(running[sel], -sd)
                    capped = sel[running[sel] >= depth_cap]
                    active[capped] = False
                    mins[capped, j + 1 :] = -depth_cap
            depth = np.minimum(np.maximum.accumulate(np.maximum(-mins, 0.0), axis=1), depth_cap)
            out["depth"][ti] = depth

            # first contact and the stop pose
            hit = mins < 0
            has = hit.any(axis=1)
            jc = np.argmax(hit, axis=1)
            u_stop = np.full(n, float(path_u[-1]))
            e = np.nonzero(has)[0]
            if len(e):
                j1 = jc[e]
                j0 = np.maximum(j1 - 1, 0)
                clear = np.clip(mins[e, j0], 0.0, disp[j1])
                pen = -mins[e, j1]
                frac = np.where(j1 > 0, clear / np.maximum(clear + pen, 1e-12), 0.0)
                u_stop[e] = path_u[j0] + frac * (path_u[j1] - path_u[j0])
                out["first"][ti, e] = u_stop[e]
            T_stop = interpolate_path(poses, u_stop)
            # hand frame -> true object frame at each offset's stop pose: A p + b
            A = np.matmul(R_inv[None], T_stop[:, :3, :3].astype(np.float32))
            b = to_obj(T_stop[:, :3, 3].astype(np.float32), D)

            # at the stop pose: the palm, then each finger's closing sweep; per group the
            # distances of its points at the sample where it stopped (and which sample)
            everyone = np.arange(n)
            group_sd: list[np.ndarray] = [field.affine(A, b, palm_pts)]
            group_k: list[np.ndarray] = [np.zeros(n, np.int64)]
            group_src: list[np.ndarray] = [palm_pts[None]]
            for f in range(F):
                m_f = finger_pts[f].shape[1]
                stop_sd = np.full((n, m_f), np.inf, np.float32)
                stop_k = np.zeros(n, np.int64)
                stopped = np.zeros(n, bool)
                fdepth = np.zeros(n, np.float32)
                ftravel = np.zeros(n, np.float32)
                fbound = np.full(n, -np.inf, np.float32)
                for k in range(n_close):
                    fbound -= fdisp[f][k]
                    want = np.where(stopped, fdepth < depth_cap, True) & (fbound <= contact_margin)
                    todo = everyone[want]
                    if len(todo) == 0:
                        continue
                    sd = field.affine(A[todo], b[todo], finger_pts[f][k])
                    mn = sd.min(axis=1)
                    fbound[todo] = mn
                    # the sweep's depth: how deep it goes, or how far it travels inside the
                    # object, whichever is more (a finger through a thin handle or wall
                    # goes no deeper than half its thickness, but travels through all of it)
                    inside = mn < 0
                    fdepth[todo] = np.maximum(fdepth[todo], -mn)
                    ftravel[todo[inside]] += np.float32(fdisp[f][k])
                    fdepth[todo] = np.maximum(fdepth[todo], ftravel[todo])
                    new = (~stopped[todo]) & (mn <= contact_margin)
                    sel = todo[new]
                    stop_sd[sel] = sd[new]
                    stop_k[sel] = k
                    stopped[sel] = True
                out["fdepth"][ti, :, f] = np.minimum(fdepth, depth_cap)
                group_sd.append(stop_sd)
                group_k.append(stop_k)
                group_src.append(finger_pts[f])

            # sensors
            R_fwd = R_inv.T  # object frame -> est frame rotation
            for si in range(S):
                g, cols = prep.sensor_group[si], prep.sensor_cols[si]
                sd = group_sd[g][:, cols]
                best = np.argmin(sd, axis=1)
                val = sd[everyone, best]
                touch = val <= contact_margin
                out["touch"][ti, :, si] = touch
                w = np.nonzero(touch)[0]
                if len(w):
                    p_hand = group_src[g][group_k[g][w], cols[best[w]]]  # (w, 3)
                    p_obj = np.einsum("wij,wj->wi", A[w], p_hand) + b[w]
                    p = p_obj @ R_fwd.T
                    p[:, :2] += D[w]
                    out["points"][ti, w, si] = p
                    out["normals"][ti, w, si] = field.normal(p_obj) @ R_fwd.T

    def full(a: np.ndarray) -> np.ndarray:
        """(len(uniq), nx*ny, ...) -> (nx, ny, nθ, ...) on the grid's θ axis."""
        a = a[inverse]  # (nt, n, ...)
        a = a.reshape(nt, nx, ny, *a.shape[2:])
        return np.ascontiguousarray(np.moveaxis(a, 0, 2))

    seconds = time.perf_counter() - t_start
    return ObservationTable(
        wrt=wrt.name,
        grid=grid,
        input_hash=input_hash,
        path_u=path_u.astype(np.float64),
        first_contact_u=full(out["first"]),
        depth_profile=full(out["depth"]),
        sensor_touch=full(out["touch"]),
        sensor_points=full(out["points"]),
        sensor_normals=full(out["normals"]),
        finger_depth=full(out["fdepth"]),
        sensors=tuple(s.name for s in hand.sensors),
        info={
            "params": params,
            "seconds": round(seconds, 4),
            "theta_slices": int(len(uniq)),
            "hand": hand.name,
            "object": model.name,
        },
    )


def table_path(out_dir: Path | str, wrt_name: str) -> Path:
    """Where ``precompute_all`` writes the table of a WRT: ``<out_dir>/<wrt>.npz``."""
    safe = "".join(ch if ch.isalnum() or ch in "+-._" else "_" for ch in wrt_name)
    return Path(out_dir) / f"{safe}.npz"


def precompute_all(
    model: Any,
    hand: Any,
    wrts: Sequence[WRT],
    grid: GridSpec,
    out_dir: Path | str,
    progress_callback: Callable[[int, int, str], None] | None = None,
    *,
    force: bool = False,
    executor: Any | None = None,
    **params: Any,
) -> list[tuple[str, float, Path]]:
    """Compute and save the table of every WRT; [(wrt name, seconds, table path)].

    A table already on disk with the same input hash is kept (0 seconds) unless ``force``.
    ``progress_callback(i, total, wrt_name)`` is called before each WRT and once at the end
    with i == total (with an executor: as each table is done, in completion order).
    ``executor``: an ``Executor`` (``manipcli.extension_points``) that computes the tables
    in its workers, one WRT per item (a table depends only on its inputs, so the results
    do not depend on the workers); None computes them here, one after another.
    ``params`` go to ``compute_table``.
    """
    total = len(wrts)
    jobs = []
    for wrt in wrts:
        path = table_path(out_dir, wrt.name)
        key = _hash_for(model, hand, wrt, grid, params)
        current = not force and is_current(path, key)
        jobs.append(None if current else (model, hand, wrt, grid, str(path), key, params))
    results: list[tuple[str, float, Path]] = [
        (w.name, 0.0, table_path(out_dir, w.name)) for w in wrts
    ]
    todo = [i for i, job in enumerate(jobs) if job is not None]
    if executor is None or len(todo) < 2:
        for i, (wrt, job) in enumerate(zip(wrts, jobs, strict=True)):
            if progress_callback is not None:
                progress_callback(i, total, wrt.name)
            if job is not None:
                results[i] = _table_job(job)
    else:
        done = total - len(todo)
        if progress_callback is not None:
            progress_callback(done, total, wrts[todo[0]].name)
        for k, result in executor.map_unordered(_table_job, [jobs[i] for i in todo]):
            results[todo[k]] = result
            done += 1
            if progress_callback is not None and done < total:
                progress_callback(done, total, result[0])
    if progress_callback is not None:
        progress_callback(total, total, "")
    return results


#: the model of the last table job in this process, by (folder, input hash): a worker
#: sent several WRTs of one object gets a fresh copy of the model with each, and reusing
#: the first keeps its fields loaded and resampled once (``_field_of`` caches by object)
_LAST_MODEL: dict[tuple[str, str], Any] = {}


def _same_model(model: Any) -> Any:
    """``model``, or the equal one (same folder and input hash) the last job used."""
    key = (str(getattr(model, "root", "")), str(getattr(model, "input_hash", "")))
    if not key[1]:
        return model
    if key not in _LAST_MODEL:
        _LAST_MODEL.clear()
        _LAST_MODEL[key] = model
    return _LAST_MODEL[key]


def _table_job(job: tuple[Any, ...]) -> tuple[str, float, Path]:
    """Compute and save one table (``precompute_all``'s unit of work, picklable)."""
    model, hand, wrt, grid, path, key, params = job
    model = _same_model(model)
    t = time.perf_counter()
    compute_table(model, hand, wrt, grid, input_hash=key, **params).save(path)
    return wrt.name, time.perf_counter() - t, Path(path)


def table_params(**params: Any) -> dict[str, Any]:
    """``compute_table``'s keyword parameters (defaults filled in) as JSON-ready values.

    These, with the model, hand, WRT and grid, are what a table's input hash covers.
    """
    import inspect

    sig = inspect.signature(compute_table).parameters
    unknown = set(params) - {k for k, v in sig.items() if v.kind is inspect.Parameter.KEYWORD_ONLY}
    if unknown:
        raise TypeError(f"unknown compute_table parameters: {sorted(unknown)}")
    merged = {k: v.default for k, v in sig.items() if v.kind is inspect.Parameter.KEYWORD_ONLY}
    merged.update(params)
    T = merged["T_world_obj_est"]
    T = np.eye(4) if T is None else np.asarray(T, dtype=float)
    return {
        "samples_per_segment": int(merged["samples_per_segment"]),
        "max_step": float(merged["max_step"]),
        "point_spacing": float(merged["point_spacing"]),
        "closing_samples": int(merged["closing_samples"]),
        "contact_margin": float(merged["contact_margin"]),
        "depth_cap": float(merged["depth_cap"]),
        "T_world_obj_est": T.tolist(),
    }


def _hash_for(model: Any, hand: Any, wrt: WRT, grid: GridSpec, params: dict[str, Any]) -> str:
    """The input hash ``compute_table`` would use with these keyword arguments."""
    return table_input_hash(model, hand, wrt, grid, table_params(**params))
