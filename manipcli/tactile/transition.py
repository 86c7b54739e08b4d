"""The transition model Pr(s′ | s, a) of section 4.5, as the prediction Σ_s Pr(s′ | s, a) b(s).

Every mode of the model is "move each cell's pose by a function m, then blur with a
Gaussian on the pose metric d_p":

    Σ_s G(d_p(s′, m(s)); 0, σ) b(s)

which is computed sparsely (the paper: "the transition distribution is very sparse"): the
mass of each cell is pushed to m(s) (split linearly between the surrounding cells; for the
bump a per-column θ shift and a constant x-y shift), then the grid is blurred by a
separable discrete Gaussian (θ around the circle when the θ axis tiles the period). The metric
weighs 1 cm of position like ``metric_rad_per_m`` × 1 cm of rotation,
d_p² = dx² + dy² + (dθ / w)², so the blur has σ_xy = σ and σ_θ = σ · w.
Mass pushed or blurred off the grid is dropped and the rest renormalised: the grid spans the
region the belief is meant to cover, and a pose beyond it has no cell to live in.

The object's frame origin is the projection of its centre of mass (docs: objects/model.py),
so rotations "about the object's centre" only change θ.
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING, Any

import numpy as np

from manipcli.tactile.grid import GridSpec, compose, relative

if TYPE_CHECKING:
    from manipcli.tactile.belief import Belief


@dataclass(frozen=True)
class TransitionParams:
    """Parameters of the transition model (the paper gives none; these are ours).

    p_bump: probability that a contact moved the object (the bump mode's weight).
    sigma_stay, sigma_bump: σ (m, on the pose metric) of the stay and bump modes.
    metric_rad_per_m: rotation (rad) that counts like 1 m of translation in d_p; the
    paper: 1 cm of position weighs the same as 0.1 rad, i.e. 10 rad per m.
    shift_per_force: translation (m) per unit of net contact force (each contact pushes
    with a unit force along its -normal); turn_per_torque: rotation (rad) per unit of net
    torque (N·m) about the vertical through the object's centre of mass.
    reorient_weights: (failed, exact, in between) weights of a reorientation's outcome;
    reorient_between: the fraction of the commanded angle of the "in between" mode;
    sigma_reorient: σ (m, on the pose metric) per mode, wider than the others.
    recentre: a reorientation moves the belief's origin to where it commands the origin.
    min_mass: cells below this probability are not pushed (the belief is sparse).
    """

    p_bump: float = 0.2
    sigma_stay: float = 0.002
    sigma_bump: float = 0.01
    metric_rad_per_m: float = 10.0
    shift_per_force: float = 0.01
    turn_per_torque: float = 1.0
    reorient_weights: tuple[float, float, float] = (0.2, 0.6, 0.2)
    reorient_between: float = 0.5
    sigma_reorient: tuple[float, float, float] = (0.005, 0.01, 0.02)
    recentre: bool = True
    min_mass: float = 1e-14

    def pose_sigma(self, sigma: float) -> tuple[float, float, float]:
        """(σx m, σy m, σθ rad) of an isotropic Gaussian of σ on the pose metric."""
        return (sigma, sigma, sigma * self.metric_rad_per_m)


def blur(p: np.ndarray, grid: GridSpec, sigma: tuple[float, float, float]) -> np.ndarray:
    """p convolved with the discrete Gaussian N(0, diag(σ²)) on the grid, off-grid mass dropped.

    (nx, ny, nθ) -> same shape. Separable: out = K_x ⊗ K_y ⊗ K_θ · p with one (n, n) matrix
    per axis, K[i, j] = G(i - j) / Σ_d G(d) (the sum over the infinite lattice, so a column
    loses exactly the mass that lands beyond the grid); on a θ axis that tiles its period
    the distance i - j is taken around the circle (all images summed) and nothing is lost.
    Three small matrix products (BLAS) cost less than a direct filter for wide kernels.
    """
    sc = grid.sigma_cells(sigma)
    if max(sc) < 1e-3:
        return p.copy()
    kx, ky, kt = (
        _kernel(grid.n[a], round(sc[a], 9), a == 2 and grid.theta_wraps) for a in range(3)
    )
    nx, ny, nt = grid.shape
    with _one_blas_thread():
        q = (kx @ p.reshape(nx, -1)).reshape(nx, ny, nt)  # x: one product over (x, y·θ)
        q = np.matmul(ky, q)  # y: a batch of (y, y) @ (y, θ) products
        return (q.reshape(-1, nt) @ kt.T).reshape(nx, ny, nt)  # θ


_BLAS: list[Any] = []
_BLAS_DEPTH = [0]  # nesting depth of _one_blas_thread: only the outermost one limits


@contextlib.contextmanager
def _one_blas_thread() -> Iterator[None]:
    """BLAS limited to one thread for these tiny products (threadpoolctl, when installed).

    On a busy two-core machine OpenBLAS's worker threads made a 0.15 ms blur take 2-15 ms
    (they spin waiting for cores); one thread is never slower at this size. Nested uses
    cost nothing: only the outermost sets (and restores) the limit.
    """
    if not _BLAS:
        try:
            from threadpoolctl import ThreadpoolController

            _BLAS.append(ThreadpoolController())
        except ImportError:  # pragma: no cover - threadpoolctl comes with scikit-learn
            _BLAS.append(None)
    ctl = _BLAS[0]
    outer = _BLAS_DEPTH[0] == 0
    _BLAS_DEPTH[0] += 1
    try:
        if outer and ctl is not None:
            with ctl.limit(limits=1, user_api="blas"):
                yield
        else:
            yield
    finally:
        _BLAS_DEPTH[0] -= 1


@lru_cache(maxsize=128)
def _kernel(n: int, sigma: float, wrap: bool) -> np.ndarray:
    """(n, n) float: the discrete Gaussian of σ cells from cell j to cell i (see ``blur``)."""
    if sigma < 1e-3 or n == 1:
        return np.eye(n)
    reach = int(math.ceil(8.0 * sigma))
    d = np.arange(-reach - n, reach + n + 1)
    g = np.exp(-0.5 * (d / sigma) ** 2)
    g /= g.sum()
    i = np.arange(n)
    diff = i[:, None] - i[None, :]
    if not wrap:
        return g[diff + reach + n]
    k = np.zeros((n, n))
    for m in range(-(reach // n) - 1, reach // n + 2):  # every image within reach
        shifted = diff + m * n
        ok = np.abs(shifted) <= reach + n
        k[ok] += g[shifted[ok] + reach + n]
    return k


def push(
    p: np.ndarray,
    grid: GridSpec,
    origin: np.ndarray,
    move: Callable[[np.ndarray], np.ndarray],
    new_origin: np.ndarray | None = None,
    min_mass: float = 0.0,
) -> np.ndarray:
    """The push-forward of p through a pose map: q(s′) = Σ_s [s′ ≈ move(s)] p(s).

    p: (nx, ny, nθ) masses of the cells origin ∘ c; move: (m, 3) world poses -> (m, 3);
    the image is expressed on the grid around ``new_origin`` (default ``origin``) and each
    cell's mass split trilinearly between the 8 cells around its image; mass falling off
    the grid (x, y, or a θ axis that does not wrap) is dropped.
    """
    new_origin = origin if new_origin is None else np.asarray(new_origin, dtype=float)
    flat = np.flatnonzero(p.ravel() > min_mass)
    mass = p.ravel()[flat]
    cells = grid.centres().reshape(-1, 3)[flat]
    world = move(compose(origin, cells))
    ci = grid.continuous_index(relative(new_origin, world))
    n = np.array(grid.n)
    if grid.n[2] == 1:
        ci[:, 2] = 0.0
    i0 = np.floor(ci).astype(np.int64)
    f = ci - i0
    out = np.zeros(grid.size)
    for dx in (0, 1):
        wx = f[:, 0] if dx else 1.0 - f[:, 0]
        for dy in (0, 1):
            wy = f[:, 1] if dy else 1.0 - f[:, 1]
            for dt in (0, 1) if grid.n[2] > 1 else (0,):
                wt = (f[:, 2] if dt else 1.0 - f[:, 2]) if grid.n[2] > 1 else 1.0
                ix, iy, it = i0[:, 0] + dx, i0[:, 1] + dy, i0[:, 2] + dt
                if grid.theta_wraps:
                    it = it % n[2]
                ok = (ix >= 0) & (ix < n[0]) & (iy >= 0) & (iy < n[1]) & (it >= 0) & (it < n[2])
                w = (mass * wx * wy * wt)[ok]
                idx = (ix[ok] * n[1] + iy[ok]) * n[2] + it[ok]
                out += np.bincount(idx, weights=w, minlength=grid.size)
    return out.reshape(grid.shape)


def contact_wrench(observation: Any) -> tuple[np.ndarray, float]:
    """Net planar force F (2,) and torque τ₀ (about the world origin) of the readings.

    Each reading pushes with a unit force f_i = -n_i (horizontal part) at l_i:
    F = Σ f_i, τ₀ = Σ (l_i × f_i)_z; about a point o the torque is τ₀ - (o × F)_z.
    """
    F = np.zeros(2)
    tau0 = 0.0
    for r in observation.contacts:
        f = -np.asarray(r.normal, dtype=float)[:2]
        lpos = np.asarray(r.position, dtype=float)
        F += f
        tau0 += float(lpos[0] * f[1] - lpos[1] * f[0])
    return F, tau0


def bump(poses: np.ndarray, observation: Any, params: TransitionParams) -> np.ndarray:
    """bump(s, o): the most likely pose after the observed contacts shoved the object.

    poses: (m, 3) world poses s. The object translates by ``shift_per_force`` · F and turns
    by ``turn_per_torque`` · τ(s) about its centre, τ(s) = τ₀ - (o(s) × F)_z the net torque
    about the centre o(s) of the object at s (``contact_wrench``).
    """
    F, tau0 = contact_wrench(observation)
    out = np.array(poses, dtype=float, copy=True)
    tau = tau0 - (out[:, 0] * F[1] - out[:, 1] * F[0])
    out[:, :2] += params.shift_per_force * F
    out[:, 2] += params.turn_per_torque * tau
    return out


def shift_axis(p: np.ndarray, axis: int, shift: float, wrap: bool) -> np.ndarray:
    """p moved by ``shift`` cells along ``axis``, split linearly between two cells.

    out[i] = (1 - f) p[i - n] + f p[i - n - 1] with n = ⌊shift⌋, f = shift - n; cells
    moved beyond the ends are dropped, or come back at the other end when ``wrap``.
    """
    n = math.floor(shift)
    f = shift - n
    return (1.0 - f) * _roll(p, axis, n, wrap) + f * _roll(p, axis, n + 1, wrap)


def _roll(p: np.ndarray, axis: int, n: int, wrap: bool) -> np.ndarray:
    if wrap:
        return np.roll(p, n, axis=axis)
    out = np.zeros_like(p)
    size = p.shape[axis]
    if abs(n) >= size:
        return out
    src = [slice(None)] * p.ndim
    dst = [slice(None)] * p.ndim
    src[axis] = slice(max(-n, 0), size - max(n, 0))
    dst[axis] = slice(max(n, 0), size - max(-n, 0))
    out[tuple(dst)] = p[tuple(src)]
    return out


def shift_theta_columns(p: np.ndarray, shift: np.ndarray, wrap: bool) -> np.ndarray:
    """Each (i, j) column of p moved by its own ``shift[i, j]`` cells along θ (linear split).

    p: (nx, ny, nθ); shift: (nx, ny) float; off-grid mass dropped unless ``wrap``.
    out[i, j, k] = (1 - f) p[i, j, k - n] + f p[i, j, k - n - 1], n = ⌊shift[i, j]⌋.
    """
    nx, ny, nt = p.shape
    fl = np.floor(shift).reshape(-1, 1)
    f = shift.reshape(-1, 1) - fl
    # one gather of nθ + 1 source cells per column serves both lags: g[:, k + 1] is the
    # source of lag n at k and g[:, k] that of lag n + 1
    src = np.arange(-1, nt)[None, :] - fl.astype(np.int64)  # (nx·ny, nθ + 1)
    if wrap:
        src %= nt
        g = p.reshape(-1, nt).take(src + (np.arange(nx * ny) * nt)[:, None])
    else:
        # a zero column on either side: sources off the grid read it
        ext = np.zeros((nx * ny, nt + 2))
        ext[:, 1:-1] = p.reshape(-1, nt)
        np.clip(src, -1, nt, out=src)
        src += 1 + (np.arange(nx * ny) * (nt + 2))[:, None]
        g = ext.take(src)
    out = g[:, 1:] * (1.0 - f)
    out += g[:, :-1] * f
    return out.reshape(nx, ny, nt)


def shift_matrix(n: int, shift: float, wrap: bool) -> np.ndarray:
    """(n, n) float: the linear map of ``shift_axis`` along one axis of n cells (S @ v)."""
    lo = math.floor(shift)
    f = shift - lo
    if wrap:  # S[i, j] = 1 where i ≡ j + lag (mod n)
        eye = np.eye(n)
        return (1.0 - f) * np.roll(eye, lo, axis=0) + f * np.roll(eye, lo + 1, axis=0)
    # S[i, j] = 1 where i = j + lag: np.eye's diagonal k = -lag (none when |lag| >= n)
    return (1.0 - f) * np.eye(n, k=-lo) + f * np.eye(n, k=-lo - 1)


def bump_grid(
    p: np.ndarray, grid: GridSpec, origin: np.ndarray, observation: Any, params: TransitionParams
) -> np.ndarray:
    """The push-forward of p through ``bump`` on the grid, without leaving grid coordinates.

    In the grid's frame the bump is a constant translation R(-θ₀) · shift_per_force · F and
    a turn by turn_per_torque · τ(o(c)) that depends on the cell's position only, so it is a
    per-column θ shift followed by a constant x-y shift (the same map as ``bump``).
    """
    F, tau0 = contact_wrench(observation)
    X, Y = grid.axis(0)[:, None], grid.axis(1)[None, :]
    c0, s0 = math.cos(origin[2]), math.sin(origin[2])
    ox = origin[0] + c0 * X - s0 * Y  # world centre of each column's object
    oy = origin[1] + s0 * X + c0 * Y
    turn = params.turn_per_torque * (tau0 - (ox * F[1] - oy * F[0]))  # (nx, ny) rad
    out = p
    if grid.n[2] > 1:
        out = shift_theta_columns(out, turn / grid.step[2], grid.theta_wraps)
    d = params.shift_per_force * F
    local = (c0 * d[0] + s0 * d[1], -s0 * d[0] + c0 * d[1])
    for a in (0, 1):
        if local[a] != 0:
            out = shift_axis(out, a, local[a] / grid.step[a], wrap=False)
    return out


def transition(
    belief: Belief, action: Any, observation: Any, params: TransitionParams | None = None
) -> Belief:
    """The prediction b̄(s′) = Σ_s Pr(s′ | s, a) b(s), normalised (section 4.5).

    - no contact (no readings, the move completed): Pr(s′ | s, a) = [s′ = s], b̄ = b;
    - contact: Pr(s′ | s, a) ∝ (1 - p_b) G(d_p(s′, s); 0, σ_stay)
      + p_b G(d_p(s′, bump(s, o)); 0, σ_bump);
    - reorientation WRT (``action.kind == "reorient"``, commanded yaw α = ``action.rotate``):
      Pr(s′ | s, a) ∝ Σ_m w_m G(d_p(s′, rot(s, α_m)); 0, σ_m) with α_m = 0 (failed),
      α (exact), ``reorient_between`` · α (in between), rot turning the object about its
      centre. With ``recentre`` the result lives on the grid around rot(origin, α).
    """
    params = params or TransitionParams()
    g = belief.grid
    if getattr(action, "kind", None) == "reorient":
        alpha = float(getattr(action, "rotate", 0.0))
        origin = belief.origin
        new_origin = origin + np.array([0.0, 0.0, alpha]) if params.recentre else origin
        out = np.zeros(g.shape)
        fractions = (0.0, 1.0, params.reorient_between)
        modes = zip(params.reorient_weights, fractions, params.sigma_reorient, strict=True)
        for w, frac, sigma in modes:
            if w <= 0:
                continue
            turn = np.array([0.0, 0.0, frac * alpha])
            moved = push(belief.p, g, origin, lambda s, t=turn: s + t, new_origin, params.min_mass)
            out += w * blur(moved, g, params.pose_sigma(sigma))
        return belief.with_p(out, new_origin)
    if not observation.contacts and not observation.arm_contact:
        return belief
    if params.p_bump <= 0:
        return belief.with_p(blur(belief.p, g, params.pose_sigma(params.sigma_stay)))
    return belief.with_p(_stay_or_bump(belief.p, g, belief.origin, observation, params))


def _stay_or_bump(
    p: np.ndarray, grid: GridSpec, origin: np.ndarray, observation: Any, params: TransitionParams
) -> np.ndarray:
    """(1 - p_b) blur(p, σ_stay) + p_b blur(bump_grid(p), σ_bump), unnormalised, fused.

    The same linear maps as those functions, composed differently: the bump's constant x-y
    shift (``shift_axis``) is folded into the bump blur's x and y matrices (K S instead of
    K then S), the passes run θ, y, x, and the last (x) pass of both modes is one product
    of the stacked matrices [(1 - p_b) K_x^stay | p_b K_x^bump S_x] with the stacked
    intermediates, which also sums the mixture.
    """
    nx, ny, nt = grid.shape
    F, tau0 = contact_wrench(observation)
    X, Y = grid.axis(0)[:, None], grid.axis(1)[None, :]
    c0, s0 = math.cos(origin[2]), math.sin(origin[2])
    moved = p
    if nt > 1:
        ox = origin[0] + c0 * X - s0 * Y  # world centre of each column's object
        oy = origin[1] + s0 * X + c0 * Y
        turn = params.turn_per_torque * (tau0 - (ox * F[1] - oy * F[0]))  # (nx, ny) rad
        moved = shift_theta_columns(p, turn / grid.step[2], grid.theta_wraps)
    d = params.shift_per_force * F
    local = (c0 * d[0] + s0 * d[1], -s0 * d[0] + c0 * d[1])
    wraps = (False, False, grid.theta_wraps)
    ks, kb = [], []
    for sig, out in ((params.sigma_stay, ks), (params.sigma_bump, kb)):
        sc = grid.sigma_cells(params.pose_sigma(sig))
        out.extend(_kernel(grid.n[a], round(sc[a], 9), wraps[a]) for a in range(3))
    for a in (0, 1):
        if local[a] != 0:
            kb[a] = kb[a] @ shift_matrix(grid.n[a], local[a] / grid.step[a], wrap=False)
    pb = params.p_bump
    with _one_blas_thread():
        stacked = np.empty((2 * nx, ny, nt))
        for half, (k, q) in enumerate(((ks, p), (kb, moved))):
            r = q.reshape(-1, nt) @ k[2].T if nt > 1 else q.reshape(-1, nt)  # θ
            np.matmul(k[1], r.reshape(nx, ny, nt), out=stacked[half * nx : (half + 1) * nx])  # y
        kx = np.hstack([(1.0 - pb) * ks[0], pb * kb[0]])  # x, and the mixture
        return (kx @ stacked.reshape(2 * nx, -1)).reshape(nx, ny, nt)


__all__ = [
    "TransitionParams",
    "blur",
    "bump",
    "bump_grid",
    "contact_wrench",
    "push",
    "shift_axis",
    "shift_matrix",
    "shift_theta_columns",
    "transition",
]
