"""The prior P(x): a 2-D Gaussian KDE with Botev's diffusion bandwidth (paper section 3.1.1).

The bandwidth is the improved Sheather–Jones choice of Botev, Grotowski & Kroese (2010,
"Kernel density estimation via diffusion", Ann. Statist. 38(5)), 2-D version as in their
``kde2d``: bin the data on a 2^k grid, take its spectrum, find the fixed point t* of
t = ζγ(t) (the diffusion estimator's plug-in recursion for the functionals
ψ_s = ||∂^s f||², s = |(s1, s2)| up to 5) and from t* the AMISE-optimal diagonal
bandwidth (t_x, t_y). The port keeps Botev's recursion and constants; what changes is
how the functionals are computed, so the same code serves three domains:

- a bounded axis (reflecting boundary): cosine basis cos(πk u), as in ``kde2d``;
- a periodic axis of period 1: Fourier basis e^{2πimu};
- a Möbius strip (second axis periodic, crossing it negates the first): the data are
  doubled onto the double cover (period 2 in u, the first axis mirrored), which is an
  ordinary cylinder, and the functionals are halved back to the fundamental domain.

Each ψ is Σ_kl |β_kl|² / ν_kl · ω_k^{2 s1} ω_l^{2 s2} e^{-(ω_k² + ω_l²) t}, with β the
empirical coefficients of the basis functions, ν their squared norms and ω their
frequencies, which for the cosine basis is exactly ``kde2d``'s ``psi``.

The density itself is the paper's Eq. 3, a sum of Gaussian kernels with the diagonal
bandwidth (h_r, h_θ), evaluated exactly (with the periodic images of every point) rather
than on Botev's grid.
"""

from __future__ import annotations

import math
from functools import cache

import numpy as np
import scipy.fft
import scipy.optimize
from sklearn.base import BaseEstimator

from manipcli.postgrasp.state import THETA_LO, THETA_PERIOD, check_topology, images


def _K(s: int) -> float:
    """(-1)^s (2s-1)!! / sqrt(2π): the Gaussian kernel's derivative constants."""
    return (-1) ** s * math.prod(range(1, 2 * s, 2)) / math.sqrt(2 * math.pi)


class _Functionals:
    """ψ_s(t) of one binned sample, and Botev's plug-in recursion over them."""

    def __init__(self, power: np.ndarray, wx: np.ndarray, wy: np.ndarray, n: int):
        self.power = power  # (nx, ny) |β|²/ν (times the area factor)
        self.wx2 = wx**2
        self.wy2 = wy**2
        self.n = n

    def psi(self, s: tuple[int, int], t: float) -> float:
        ex = np.exp(-self.wx2 * t) * self.wx2 ** s[0]
        ey = np.exp(-self.wy2 * t) * self.wy2 ** s[1]
        return (-1) ** (s[0] + s[1]) * float(ex @ self.power @ ey)

    def func(self, s: tuple[int, int], t: float) -> float:
        """Botev's ``func``: ψ_s at the time the next order's functionals imply."""
        order = s[0] + s[1]
        if order > 4:
            return self.psi(s, t)
        sum_func = self.func((s[0] + 1, s[1]), t) + self.func((s[0], s[1] + 1), t)
        const = (1 + 1 / 2 ** (order + 1)) / 3
        time = (-2 * const * _K(s[0]) * _K(s[1]) / self.n / sum_func) ** (1 / (2 + order))
        return self.psi(s, time)

    def evolve(self, t: float) -> float:
        """t - ζγ(t): zero at Botev's fixed point t*."""
        total = self.func((0, 2), t) + self.func((2, 0), t) + 2 * self.func((1, 1), t)
        return t - (2 * math.pi * self.n * total) ** (-1 / 3)


def _fixed_point(f: _Functionals) -> float:
    """The smallest root of t - ζγ(t), searched as ``kde2d``'s ``root`` does."""
    n = min(max(f.n, 50), 1050)
    tol = 1e-12 + 0.01 * (n - 50) / 1000
    while True:
        try:
            if f.evolve(tol) > 0 > f.evolve(0.0):
                return float(scipy.optimize.brentq(f.evolve, 0.0, tol, xtol=1e-14, rtol=1e-10))
        except (FloatingPointError, ZeroDivisionError, ValueError):
            pass
        if tol >= 0.1:
            res = scipy.optimize.minimize_scalar(
                lambda t: abs(f.evolve(t)), bounds=(0.0, 0.1), method="bounded"
            )
            return float(res.x)
        tol = min(tol * 2, 0.1)


@cache
def _basis(kind: str, n: int, length: float) -> tuple[np.ndarray, np.ndarray]:
    """Frequencies ω (n,) and squared norms ν (n,) of one axis' basis on n bins."""
    if kind == "cosine":  # cos(πku) on [0, 1]
        k = np.arange(n, dtype=float)
        nu = np.where(k == 0, 1.0, 0.5)
        return math.pi * k, nu
    m = np.fft.fftfreq(n, 1.0 / n)  # e^{2πimu/L} on [0, L)
    return 2 * math.pi * m / length, np.full(n, length)


def _spectrum(u: np.ndarray, v: np.ndarray, kinds: tuple[str, str], lengths, n: int):
    """Binned empirical coefficients → power |β|²/ν (n, n) and the two frequency vectors."""
    bins = []
    for c, kind, length in zip((u, v), kinds, lengths, strict=True):
        b = np.floor(c / length * n).astype(np.int64)
        bins.append(np.mod(b, n) if kind == "periodic" else np.clip(b, 0, n - 1))
    hist = np.zeros((n, n))
    np.add.at(hist, (bins[0], bins[1]), 1.0)
    hist /= len(u)
    coef: np.ndarray = hist
    for axis, kind in enumerate(kinds):
        if kind == "cosine":
            # scipy's unnormalised DCT-II is 2 Σ h_b cos(πk(b + ½)/n): β_k is half of it
            coef = scipy.fft.dct(coef, type=2, axis=axis) / 2
        else:
            coef = scipy.fft.fft(coef, axis=axis)
    (wx, nux), (wy, nuy) = (_basis(k, n, L) for k, L in zip(kinds, lengths, strict=True))
    power = np.abs(coef) ** 2 / np.outer(nux, nuy)
    return power, wx, wy


def _largest_gap(y: np.ndarray, period: float) -> tuple[float, float]:
    """The widest empty arc of the circle y mod period: its width and its middle."""
    ys = np.sort(np.mod(y, period))
    gaps = np.diff(np.concatenate([ys, ys[:1] + period]))
    i = int(np.argmax(gaps))
    return float(gaps[i]), float(ys[i] + gaps[i] / 2)


def botev_bandwidth_2d(
    data: np.ndarray,
    *,
    period: float | None = None,
    flip_on_wrap: bool = False,
    grid_size: int = 256,
    lo: float | None = None,
    margin: float = 0.5,
) -> tuple[np.ndarray, float]:
    """Botev's diffusion bandwidth of a 2-D sample.

    data : (n, 2) float. The first axis is unbounded (binned on its range widened by
        ``margin`` of the range each side, reflecting boundaries as in ``kde2d``); the
        second is too unless ``period`` is given, in which case it is periodic from ``lo``
        (default: the data's minimum) and, with ``flip_on_wrap``, crossing it negates
        the first coordinate (a Möbius strip). Periodic data that leave half the circle
        empty are cut there and treated as an interval.
    Returns (bandwidth (2,) float, standard deviations of the Gaussian kernel per axis,
    t* the fixed point in scaled units).
    """
    data = np.asarray(data, dtype=float)
    if data.ndim != 2 or data.shape[1] != 2 or len(data) < 2:
        raise ValueError(f"data must be (n >= 2, 2), not {data.shape}")
    n_grid = 2 ** math.ceil(math.log2(grid_size))
    x, y = data[:, 0], data[:, 1]
    if flip_on_wrap and period is None:
        raise ValueError("flip_on_wrap needs a period")

    if period is None:
        span = float(np.ptp(x)) or 1.0
        x_lo, x_scale = float(x.min()) - margin * span, span * (1 + 2 * margin)
        u = (x - x_lo) / x_scale
        span = float(np.ptp(y)) or 1.0
        y_lo, y_scale = float(y.min()) - margin * span, span * (1 + 2 * margin)
        v = (y - y_lo) / y_scale
        kinds, lengths, area = ("cosine", "cosine"), (1.0, 1.0), 1.0
        n_points = len(u)
    elif _largest_gap(y, period)[0] >= period / 2:
        # The data leave half the circle empty: cut it there and treat θ as an interval.
        # Botev's pilot diffusion is isotropic in scaled units, so a θ axis scaled by its
        # period while the data fill a small part of it would bias the bandwidths.
        cut = _largest_gap(y, period)[1]
        k = np.floor((y - cut) / period)
        y_cut = y - k * period
        x_cut = np.where(np.mod(k, 2) == 1, -x, x) if flip_on_wrap else x
        span = float(np.ptp(x_cut)) or 1.0
        x_lo, x_scale = float(x_cut.min()) - margin * span, span * (1 + 2 * margin)
        u = (x_cut - x_lo) / x_scale
        span = float(np.ptp(y_cut)) or 1.0
        y_lo, y_scale = float(y_cut.min()) - margin * span, span * (1 + 2 * margin)
        v = (y_cut - y_lo) / y_scale
        kinds, lengths, area = ("cosine", "cosine"), (1.0, 1.0), 1.0
        n_points = len(u)
    else:
        y_lo = float(y.min()) if lo is None else lo
        y_scale = float(period)
        v = np.mod((y - y_lo) / y_scale, 1.0)
        # Botev's pilot diffusion is isotropic in scaled units; on an interval both axes get
        # comparable scaled spreads from being scaled by their ranges, but θ is scaled by its
        # period here. So scale r until the optimal bandwidths are equal in scaled units
        # (a fixed point reached in a few rounds), as far as the data still fit in r's
        # domain with a 10% margin each side.
        if flip_on_wrap:
            smallest = 2.2 * float(np.max(np.abs(x))) or 1.0
        else:
            smallest = 1.2 * float(np.ptp(x)) or 1.0
        x_scale = smallest
        for _ in range(4):
            x_lo = -x_scale / 2 if flip_on_wrap else float(x.min() + x.max()) / 2 - x_scale / 2
            u = (x - x_lo) / x_scale
            if flip_on_wrap:
                # the double cover: each point also sits one period on, mirrored in r
                uu, vv = np.concatenate([u, 1.0 - u]), np.concatenate([v, v + 1.0])
                kinds, lengths, area = ("cosine", "periodic"), (1.0, 2.0), 2.0
            else:
                uu, vv = u, v
                kinds, lengths, area = ("cosine", "periodic"), (1.0, 1.0), 1.0
            t_x, t_y, t_star = _select(uu, vv, kinds, lengths, area, len(x), n_grid)
            wanted = max(smallest, x_scale * math.sqrt(t_x / t_y))
            if abs(wanted / x_scale - 1) < 0.02:
                break
            x_scale = wanted
        return np.sqrt([t_x, t_y]) * np.array([x_scale, y_scale]), t_star
    t_x, t_y, t_star = _select(u, v, kinds, lengths, area, n_points, n_grid)
    return np.sqrt([t_x, t_y]) * np.array([x_scale, y_scale]), t_star


def _select(u, v, kinds, lengths, area: float, n_points: int, n_grid: int):
    """Botev's (t_x, t_y, t*) of scaled coordinates u, v (each (m,) float)."""
    power, wx, wy = _spectrum(u, v, kinds, lengths, n_grid)
    f = _Functionals(power * area, wx, wy, n_points)
    t_star = _fixed_point(f)
    p02, p20, p11 = f.func((0, 2), t_star), f.func((2, 0), t_star), f.func((1, 1), t_star)
    denom = 4 * math.pi * n_points * (p11 + math.sqrt(p20 * p02))
    # AMISE(t_x, t_y) = ¼(t_x² ψ_40 + 2 t_x t_y ψ_22 + t_y² ψ_04) + 1 / (4πN √(t_x t_y)), with
    # p20 = ψ_40 = ||∂²f/∂x²||² here; its minimum has t_x/t_y = (ψ_04/ψ_40)^½. (kde2d's
    # lines read with x and y the other way round: its psi pairs s(1) with the rows of its
    # transposed histogram.)
    t_x = (p02 ** (3 / 4) / (denom * p20 ** (3 / 4))) ** (1 / 3)
    t_y = (p20 ** (3 / 4) / (denom * p02 ** (3 / 4))) ** (1 / 3)
    return t_x, t_y, t_star


class BotevKDE(BaseEstimator):
    """Gaussian product-kernel density of in-hand states, bandwidth by Botev's method.

    Parameters
    ----------
    topology : "mobius" | "cylinder" | "plane"
        "mobius"/"cylinder": θ (second coordinate) has period π (see
        ``manipcli.postgrasp.state``); "plane": both axes unbounded.
    grid_size : int
        Bins per axis of the bandwidth selector (rounded up to a power of 2).
    bandwidth : (2,) float or None
        Fixed bandwidth; None chooses it by Botev's method at fit.
    adaptive : bool
        Sample-point adaptive kernels (Abramson 1982): kernel i has the bandwidth times
        λ_i = (f̃(x_i) / g)^(-1/2), f̃ the fixed-bandwidth estimate (the pilot) and g the
        geometric mean of f̃ over the sample. False: the paper's fixed kernels.

    Attributes
    ----------
    bandwidth_ : (2,) float, kernel standard deviations (m, rad); the global one when adaptive
    lambda_ : (n,) float, each kernel's bandwidth factor (ones when not adaptive)
    t_star_ : float, Botev's fixed point (scaled units; nan if the bandwidth was given)
    X_fit_ : (n, 2) float, the sample
    """

    def __init__(
        self,
        topology: str = "mobius",
        grid_size: int = 256,
        bandwidth: tuple[float, float] | None = None,
        adaptive: bool = False,
    ):
        self.topology = topology
        self.grid_size = grid_size
        self.bandwidth = bandwidth
        self.adaptive = adaptive

    def fit(self, X: np.ndarray, y: None = None) -> BotevKDE:
        X = np.asarray(X, dtype=float)
        if X.ndim != 2 or X.shape[1] != 2 or len(X) < 2:
            raise ValueError(f"X must be (n >= 2, 2) states, not {np.shape(X)}")
        periodic = self.topology != "plane"
        if periodic:
            check_topology(self.topology)
        if self.bandwidth is None:
            self.bandwidth_, self.t_star_ = botev_bandwidth_2d(
                X,
                period=THETA_PERIOD if periodic else None,
                flip_on_wrap=self.topology == "mobius",
                grid_size=self.grid_size,
                lo=THETA_LO if periodic else None,
            )
        else:
            self.bandwidth_ = np.asarray(self.bandwidth, dtype=float).reshape(2)
            self.t_star_ = float("nan")
        self.X_fit_ = X.copy()
        self.lambda_ = np.ones(len(X))
        if self.adaptive:
            pilot = np.maximum(self.density(X), 1e-300)
            g = math.exp(float(np.mean(np.log(pilot))))
            self.lambda_ = np.sqrt(g / pilot)
        return self

    def set_lambda(self, lam: np.ndarray) -> BotevKDE:
        """Use stored bandwidth factors (a loaded model) instead of recomputing them."""
        lam = np.asarray(lam, dtype=float).reshape(-1)
        if lam.shape != (len(self.X_fit_),) or np.any(lam <= 0):
            raise ValueError("bandwidth factors must be (n,) positive")
        self.lambda_ = lam
        return self

    def _centres(self) -> np.ndarray:
        """Kernel centres: the sample and, on a periodic θ, its images within reach."""
        if not hasattr(self, "X_fit_"):
            raise RuntimeError("BotevKDE is not fitted yet; call fit(X) first")
        return self._centres_and_widths()[0]

    def _centres_and_widths(self) -> tuple[np.ndarray, np.ndarray]:
        """Kernel centres (m, 2) and their bandwidth factors λ (m,)."""
        if not hasattr(self, "X_fit_"):
            raise RuntimeError("BotevKDE is not fitted yet; call fit(X) first")
        lam = getattr(self, "lambda_", None)
        if lam is None:
            lam = np.ones(len(self.X_fit_))
        if self.topology == "plane":
            return self.X_fit_, lam
        shifts = 1 + int(math.ceil(5 * self.bandwidth_[1] * float(lam.max()) / THETA_PERIOD))
        c = images(self.X_fit_, shifts, self.topology)  # type: ignore[arg-type]
        return c, np.tile(lam, len(c) // len(lam))

    def density(self, X: np.ndarray) -> np.ndarray:
        """P(x) at states X (n, 2) → (n,) float, normalised over one period of θ."""
        X = np.asarray(X, dtype=float).reshape(-1, 2)
        c, lam = self._centres_and_widths()
        h = self.bandwidth_
        w = 1.0 / lam**2  # each kernel's normalisation relative to the global one
        out = np.empty(len(X))
        for i in range(0, len(X), 512):  # bounded memory: 512 × (3n) at a time
            d = (X[i : i + 512, None, :] - c[None, :, :]) / (h * lam[:, None])
            out[i : i + 512] = np.exp(-0.5 * (d**2).sum(-1)) @ w
        return out / (len(self.X_fit_) * 2 * math.pi * h[0] * h[1])

    def score_samples(self, X: np.ndarray) -> np.ndarray:
        """log P(x) at X (n, 2) → (n,) float (scikit-learn's name; ≥ log 1e-300, finite)."""
        return np.log(np.maximum(self.density(X), 1e-300))

    def grid_density(self, r: np.ndarray, theta: np.ndarray) -> np.ndarray:
        """P(x) on the grid r (nr,) × θ (nθ,) → (nr, nθ) float, by one matrix product."""
        c, lam = self._centres_and_widths()
        h = self.bandwidth_
        kr = np.exp(-0.5 * ((np.asarray(r)[:, None] - c[None, :, 0]) / (h[0] * lam)) ** 2)
        kt = np.exp(-0.5 * ((np.asarray(theta)[:, None] - c[None, :, 1]) / (h[1] * lam)) ** 2)
        return ((kr / lam**2) @ kt.T) / (len(self.X_fit_) * 2 * math.pi * h[0] * h[1])
