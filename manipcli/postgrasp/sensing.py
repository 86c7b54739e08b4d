"""Sensing capabilities: the likelihood P(z|x) by GPs and the posterior P(x|z) on a grid.

Paper section 3.1.2. With C1 = {(z_i, x_i)} the held grasps:

1. on the first half, one GP per sensor j regresses μ_j(x) (the mean reading);
2. on the second half, the squared residuals Δ²z_ij = (z_ij - μ_j(x_i))²;
3. one GP per sensor regresses σ_j²(x) on them.

Then P(z|x) = Π_j N(z_j; μ_j(x), σ_j²(x)) (sensors independent given x, as the paper's
per-sensor GPs imply) and, with the prior P(x) of ``kde``, Eq. 2 gives the posterior,
normalised on a grid over (r, θ). The GPs see x through ``state.features``, so every fitted
function respects the wrap of θ.

The grid: r from -R to R (R = the largest |r| seen plus three prior bandwidths) in ``nr``
points, θ over one period in ``nθ`` points (-π/2 + jπ/nθ); μ, σ² and the prior are
tabulated there at fit time, so a posterior is a few vectorised operations per grasp.
"""

from __future__ import annotations

import math

import numpy as np
from sklearn.base import BaseEstimator

from manipcli.postgrasp.gp import GaussianProcess, fit_gp
from manipcli.postgrasp.kde import BotevKDE
from manipcli.postgrasp.state import THETA_LO, THETA_PERIOD, canonical, features

LOG_2PI = math.log(2 * math.pi)


class SensingModel(BaseEstimator):
    """P(x), P(z|x) and the posterior grid of P(x|z), fitted from (x, z) pairs.

    Parameters
    ----------
    topology : "mobius" | "cylinder"  (see ``manipcli.postgrasp.state``)
    grid : (nr, nθ) posterior grid points
    n_optimise : points per GP for the hyperparameter fit (seeded subsample)
    max_train : at most this many points per GP for the final solve
    variance_floor : σ_j² is at least this fraction of sensor j's mean squared residual
        (a GP on squared residuals can dip to zero or below between data points)
    kde_grid : bins per axis of Botev's bandwidth selector
    random_state : seed of the subsamples

    Attributes
    ----------
    prior_ : BotevKDE
    mean_gps_, var_gps_ : list of GaussianProcess, one per sensor
    r_grid_ : (nr,) float, theta_grid_ : (nθ,) float
    mu_grid_, var_grid_ : (nr, nθ, S) float, log_prior_grid_ : (nr, nθ) float
    var_floor_ : (S,) float
    n_sensors_ : int
    """

    def __init__(
        self,
        topology: str = "mobius",
        grid: tuple[int, int] = (81, 90),
        n_optimise: int = 200,
        max_train: int = 1500,
        variance_floor: float = 0.01,
        kde_grid: int = 256,
        random_state: int = 0,
    ):
        self.topology = topology
        self.grid = grid
        self.n_optimise = n_optimise
        self.max_train = max_train
        self.variance_floor = variance_floor
        self.kde_grid = kde_grid
        self.random_state = random_state

    # -- fitting ---------------------------------------------------------------------
    def fit(self, X: np.ndarray, Z: np.ndarray) -> SensingModel:
        """X (n, 2) true states (r, θ), Z (n, S) sensor readings; n ≥ 8."""
        from threadpoolctl import threadpool_limits

        # Matrices of a thousand rows: BLAS threads lose more to contention than they gain
        # (a 2,000-grasp fit: 24 s with them on the shared 2-core machine, 9 s without).
        with threadpool_limits(1):
            return self._fit(X, Z)

    def _fit(self, X: np.ndarray, Z: np.ndarray) -> SensingModel:
        X = canonical(np.asarray(X, dtype=float), self.topology)  # type: ignore[arg-type]
        Z = np.asarray(Z, dtype=float)
        if Z.ndim != 2 or len(Z) != len(X) or len(X) < 8:
            raise ValueError(
                f"need (n ≥ 8, 2) states and (n, S) readings, got {X.shape}, {Z.shape}"
            )
        rng = np.random.default_rng(self.random_state)
        n = len(X)
        half = n // 2
        F = features(X, self.topology)  # type: ignore[arg-type]
        self.n_sensors_ = Z.shape[1]
        self.prior_ = BotevKDE(topology=self.topology, grid_size=self.kde_grid).fit(X)
        kw = {"n_optimise": self.n_optimise, "max_train": self.max_train}
        self.mean_gps_ = [fit_gp(F[:half], Z[:half, j], rng, **kw) for j in range(Z.shape[1])]
        resid2 = (Z[half:] - self._mu(F[half:])) ** 2
        self.var_floor_ = self.variance_floor * resid2.mean(0)
        # Squared residuals are χ²₁-noisy: without a floor on the length scales the marginal
        # likelihood happily explains outliers by wiggles (seen: ℓ = 0.03 σ, σ off by 40%).
        self.var_gps_ = [
            fit_gp(F[half:], resid2[:, j], rng, length_bounds=(0.5, 1e2), **kw)
            for j in range(Z.shape[1])
        ]

        nr, nt = (int(v) for v in self.grid)
        reach = float(np.max(np.abs(X[:, 0]))) + 3 * float(self.prior_.bandwidth_[0])
        self.r_grid_ = np.linspace(-reach, reach, nr)
        self.theta_grid_ = THETA_LO + np.arange(nt) * (THETA_PERIOD / nt)
        self._tabulate()
        return self

    def _tabulate(self) -> None:
        rr, tt = np.meshgrid(self.r_grid_, self.theta_grid_, indexing="ij")
        G = np.stack([rr.ravel(), tt.ravel()], axis=1)
        F = features(G, self.topology)  # type: ignore[arg-type]
        shape = (len(self.r_grid_), len(self.theta_grid_), self.n_sensors_)
        self.mu_grid_ = self._mu(F).reshape(shape)
        self.var_grid_ = self._var(F).reshape(shape)
        prior = self.prior_.grid_density(self.r_grid_, self.theta_grid_)
        self.log_prior_grid_ = np.log(np.maximum(prior, 1e-300))
        self._prepare()

    def _prepare(self) -> None:
        """Derived grids used per grasp: 1/σ² and the z-independent part of log P(x|z)."""
        self._inv_var = 1.0 / self.var_grid_
        self._log_base = self.log_prior_grid_ - 0.5 * (np.log(self.var_grid_) + LOG_2PI).sum(-1)

    def _mu(self, F: np.ndarray) -> np.ndarray:
        return np.stack([gp.predict(F) for gp in self.mean_gps_], axis=1)

    def _var(self, F: np.ndarray) -> np.ndarray:
        v = np.stack([gp.predict(F) for gp in self.var_gps_], axis=1)
        return np.maximum(v, self.var_floor_)

    def _check(self) -> None:
        if not hasattr(self, "mu_grid_"):
            raise RuntimeError("SensingModel is not fitted yet; call fit(X, Z) first")

    # -- the model ----------------------------------------------------------------------
    @property
    def cell_area(self) -> float:
        """ΔA of one grid cell (m · rad)."""
        return float(
            (self.r_grid_[1] - self.r_grid_[0]) * (self.theta_grid_[1] - self.theta_grid_[0])
        )

    def likelihood_params(self, X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """μ(x), σ²(x) at states X (n, 2): two (n, S) arrays."""
        self._check()
        F = features(canonical(X, self.topology), self.topology)  # type: ignore[arg-type]
        return self._mu(F), self._var(F)

    def log_likelihood(self, Z: np.ndarray, X: np.ndarray) -> np.ndarray:
        """log P(z|x) for pairs Z (n, S), X (n, 2) → (n,)."""
        mu, var = self.likelihood_params(X)
        return -0.5 * (((Z - mu) ** 2) / var + np.log(var) + LOG_2PI).sum(-1)

    def log_posterior_grid(self, Z: np.ndarray) -> np.ndarray:
        """log of the cell masses of P(x|z) (normalised) for readings Z (S,) or (m, S).

        → (nr, nθ) or (m, nr, nθ) float; exp(...) sums to 1 over the grid.
        """
        self._check()
        Z = np.asarray(Z, dtype=float)
        one = Z.ndim == 1
        if one:  # the per-grasp path of ActionPredictor: no 4-D temporaries
            d = Z - self.mu_grid_
            d *= d
            d *= self._inv_var
            lp = self._log_base - 0.5 * d.sum(-1)
            lp -= lp.max()
            lp -= math.log(np.exp(lp).sum())
            return lp
        Zb = Z.reshape(-1, self.n_sensors_)
        d = Zb[:, None, None, :] - self.mu_grid_[None]
        lp = self._log_base[None] - 0.5 * (d**2 * self._inv_var[None]).sum(-1)
        lp -= lp.max(axis=(1, 2), keepdims=True)
        lp -= np.log(np.exp(lp).sum(axis=(1, 2), keepdims=True))
        return lp

    def posterior(self, z: np.ndarray) -> np.ndarray:
        """P(x|z) as cell masses on the grid: z (S,) → (nr, nθ) float summing to 1."""
        return np.exp(self.log_posterior_grid(z))

    def log_posterior_density(self, Z: np.ndarray, X: np.ndarray) -> np.ndarray:
        """log P(x|z) (density, per m·rad) at the true states: Z (n, S), X (n, 2) → (n,).

        Normalised by the grid's sum, so it is comparable with the grid's HDR thresholds.
        """
        self._check()
        Z = np.asarray(Z, dtype=float).reshape(-1, self.n_sensors_)
        out = np.empty(len(Z))
        point = self.log_likelihood(Z, X) + self.prior_.score_samples(
            canonical(X, self.topology)  # type: ignore[arg-type]
        )
        for i0 in range(0, len(Z), 64):
            Zi = Z[i0 : i0 + 64]
            d = Zi[:, None, None, :] - self.mu_grid_[None]
            lp = self._log_base[None] - 0.5 * (d**2 * self._inv_var[None]).sum(-1)
            m = lp.max(axis=(1, 2))
            log_norm = m + np.log(np.exp(lp - m[:, None, None]).sum(axis=(1, 2)))
            out[i0 : i0 + 64] = point[i0 : i0 + 64] - log_norm - math.log(self.cell_area)
        return out

    def hdr_contains(
        self, Z: np.ndarray, X: np.ndarray, levels: tuple[float, ...] = (0.5, 0.9)
    ) -> np.ndarray:
        """Whether each true state lies in the posterior's highest-density regions.

        The region of level α is the set of grid cells of highest posterior density whose
        masses add up to α; x is inside when its density is at least the density of the
        cell where that sum crosses α. Z (n, S), X (n, 2) → (n, len(levels)) bool.
        """
        return self._hdr(Z, X, levels)[0]

    def _hdr(self, Z, X, levels) -> tuple[np.ndarray, np.ndarray]:
        """(inside (n, L) bool, cells (n, L) int: how many grid cells each region has)."""
        Z = np.asarray(Z, dtype=float).reshape(-1, self.n_sensors_)
        log_density = self.log_posterior_density(Z, X)
        inside = np.zeros((len(Z), len(levels)), dtype=bool)
        cells = np.zeros((len(Z), len(levels)), dtype=int)
        for i in range(len(Z)):
            masses = np.sort(self.posterior(Z[i]).ravel())[::-1]
            cum = np.cumsum(masses)
            for k, level in enumerate(levels):
                j = min(int(np.searchsorted(cum, level)), len(masses) - 1)
                inside[i, k] = log_density[i] >= math.log(masses[j] / self.cell_area)
                cells[i, k] = j + 1
        return inside, cells

    def map_state(self, z: np.ndarray) -> np.ndarray:
        """The grid cell of highest posterior: z (S,) → (2,) (r, θ)."""
        i, j = np.unravel_index(int(np.argmax(self.log_posterior_grid(z))), self.mu_grid_.shape[:2])
        return np.array([self.r_grid_[i], self.theta_grid_[j]])

    # -- storage (see io) ---------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        self._check()
        out = {
            "prior_X": self.prior_.X_fit_,
            "prior_bandwidth": self.prior_.bandwidth_,
            "r_grid": self.r_grid_,
            "theta_grid": self.theta_grid_,
            "mu_grid": self.mu_grid_,
            "var_grid": self.var_grid_,
            "log_prior_grid": self.log_prior_grid_,
            "var_floor": self.var_floor_,
        }
        for j, gp in enumerate(self.mean_gps_):
            out.update(gp.to_arrays(f"mean{j}_"))
        for j, gp in enumerate(self.var_gps_):
            out.update(gp.to_arrays(f"var{j}_"))
        return out

    @classmethod
    def from_arrays(cls, params: dict, arrays: dict[str, np.ndarray]) -> SensingModel:
        model = cls(**params)
        n_sensors = int(np.asarray(arrays["var_floor"]).shape[0])
        model.n_sensors_ = n_sensors
        model.prior_ = BotevKDE(
            topology=model.topology, bandwidth=tuple(np.asarray(arrays["prior_bandwidth"]))
        ).fit(np.asarray(arrays["prior_X"], dtype=float))
        model.mean_gps_ = [
            GaussianProcess.from_arrays(f"mean{j}_", arrays) for j in range(n_sensors)
        ]
        model.var_gps_ = [GaussianProcess.from_arrays(f"var{j}_", arrays) for j in range(n_sensors)]
        model.var_floor_ = np.asarray(arrays["var_floor"], dtype=float)
        model.r_grid_ = np.asarray(arrays["r_grid"], dtype=float)
        model.theta_grid_ = np.asarray(arrays["theta_grid"], dtype=float)
        shape = (len(model.r_grid_), len(model.theta_grid_))
        for name, want in (
            ("mu_grid", (*shape, n_sensors)),
            ("var_grid", (*shape, n_sensors)),
            ("log_prior_grid", shape),
        ):
            a = np.asarray(arrays[name], dtype=float)
            if a.shape != want:
                raise ValueError(f"array '{name}' has shape {a.shape}, expected {want}")
            setattr(model, f"{name}_", a)
        if np.any(model.var_grid_ <= 0):
            raise ValueError("array 'var_grid' has non-positive variances")
        model._prepare()
        return model


def evaluate(model: SensingModel, X: np.ndarray, Z: np.ndarray) -> dict:
    """Held-out figures: mean log P(z|x), mean log P(x|z), HDR coverage, MAP error.

    X (n, 2) true states, Z (n, S) readings. Coverage: how often x falls in the posterior's
    50% and 90% highest-density regions (a calibrated model: about 0.5 and 0.9).
    ``cells50``: the median number of grid cells of the 50% region (a handful means the
    grid is too coarse for the posterior and the coverage is quantised). ``per_grasp``
    holds the arrays behind the means.
    """
    from manipcli.postgrasp.state import difference

    X = canonical(np.asarray(X, dtype=float), model.topology)  # type: ignore[arg-type]
    Z = np.asarray(Z, dtype=float)
    inside, cells = model._hdr(Z, X, (0.5, 0.9))
    maps = np.array([model.map_state(z) for z in Z])
    err = np.abs(difference(maps, X, model.topology))  # type: ignore[arg-type]
    loglik = model.log_likelihood(Z, X)
    logpost = model.log_posterior_density(Z, X)
    return {
        "n": int(len(X)),
        "loglik": float(np.mean(loglik)),
        "log_posterior": float(np.mean(logpost)),
        "coverage50": float(inside[:, 0].mean()),
        "coverage90": float(inside[:, 1].mean()),
        "cells50": float(np.median(cells[:, 0])),
        "map_error_r": float(np.median(err[:, 0])),
        "map_error_theta": float(np.median(err[:, 1])),
        "per_grasp": {
            "loglik": loglik,
            "log_posterior": logpost,
            "inside": inside,
            "x_map": maps,
        },
    }
