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
NU_BOUNDS = (0.5, 1000.0)
#: fewest grasps for which fit chooses the likelihood's power (two folds of 20)
MIN_POWER_FIT = 16


def _t_log_const(nu: float, dim: int) -> float:
    """log Γ((ν+S)/2) - log Γ(ν/2) - (S/2) log(νπ): the S-variate Student-t's constant."""
    from scipy.special import gammaln

    return float(gammaln((nu + dim) / 2) - gammaln(nu / 2) - 0.5 * dim * math.log(nu * math.pi))


def fit_multivariate_t(U: np.ndarray, iterations: int = 200) -> tuple[float, np.ndarray]:
    """(ν, Σ) of a zero-mean S-variate Student-t fitted to the rows of U (n, S) by maximum
    likelihood (ECME: Σ by the EM update, ν by a 1-D search; Liu & Rubin 1995)."""
    from scipy.optimize import minimize_scalar

    U = np.asarray(U, dtype=float)
    n, dim = U.shape
    sigma = np.cov(U.T, bias=True).reshape(dim, dim) + 1e-9 * np.eye(dim)
    nu = 5.0

    def loglik(nu_: float, q: np.ndarray, logdet: float) -> float:
        return float(
            n * (_t_log_const(nu_, dim) - 0.5 * logdet)
            - 0.5 * (nu_ + dim) * np.log1p(q / nu_).sum()
        )

    def loglik_neg(nu_: float, q: np.ndarray, logdet: float) -> float:
        return -loglik(nu_, q, logdet)

    last = -np.inf
    for _ in range(iterations):
        q = np.einsum("ni,ij,nj->n", U, np.linalg.inv(sigma), U)
        w = (nu + dim) / (nu + q)
        sigma = (U * w[:, None]).T @ U / n + 1e-12 * np.eye(dim)
        q = np.einsum("ni,ij,nj->n", U, np.linalg.inv(sigma), U)
        logdet = float(np.linalg.slogdet(sigma)[1])
        res = minimize_scalar(loglik_neg, args=(q, logdet), bounds=NU_BOUNDS, method="bounded")
        nu = float(res.x)
        ll = -float(res.fun)
        if ll - last < 1e-8 * n:
            break
        last = ll
    return nu, sigma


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
    adaptive_prior : the prior's kernels widen where the sample is sparse (Abramson's
        square-root law on Botev's bandwidth, ``BotevKDE(adaptive=True)``); False: the
        paper's fixed kernels
    likelihood : "student-t" | "gaussian". The paper's P(z|x) is Π_j N(z_j; μ_j(x), σ_j²(x));
        "student-t" keeps the GPs' μ(x) and σ²(x) and gives the standardised residuals
        u_j = (z_j - μ_j(x)) / σ_j(x) of all sensors together a zero-mean multivariate
        Student-t (ν_, shape_), fitted by maximum likelihood to the leave-one-out
        standardised residuals of the σ² half: heavy tails, and sensors that err together
        (a hidden cause such as where along its axis the object is held moves every
        encoder) are not counted as independent evidence (docs/post-grasp-statistics.md)
    power : "auto" | float in (0, 1]. The posterior is P(z|x)^τ P(x) normalised; τ = 1 is
        Bayes' rule (Eq. 2). "auto" chooses τ by two-fold cross-validation of the log
        posterior density of the true states (``_choose_power``): a power likelihood for
        a P(z|x) that leaves out what else moves the sensors (the object's axial position,
        its height in the hand), which makes the posterior overconfident
    random_state : seed of the subsamples

    Attributes
    ----------
    prior_ : BotevKDE
    mean_gps_, var_gps_ : list of GaussianProcess, one per sensor
    r_grid_ : (nr,) float, theta_grid_ : (nθ,) float
    mu_grid_, var_grid_ : (nr, nθ, S) float, log_prior_grid_ : (nr, nθ) float
    var_floor_ : (S,) float
    nu_ : float, degrees of freedom of the standardised residuals' joint Student-t
        (inf: the Gaussian)
    shape_ : (S, S) float, their scale matrix (identity for the paper's independent
        Gaussians)
    power_ : float, the likelihood's power τ in the posterior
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
        adaptive_prior: bool = True,
        likelihood: str = "student-t",
        power: float | str = "auto",
        random_state: int = 0,
    ):
        self.topology = topology
        self.grid = grid
        self.n_optimise = n_optimise
        self.max_train = max_train
        self.variance_floor = variance_floor
        self.kde_grid = kde_grid
        self.adaptive_prior = adaptive_prior
        self.likelihood = likelihood
        self.power = power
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
        self.prior_ = BotevKDE(
            topology=self.topology, grid_size=self.kde_grid, adaptive=self.adaptive_prior
        ).fit(X)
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
        self._fit_shape(F[half:], Z[half:] - self._mu(F[half:]))

        nr, nt = (int(v) for v in self.grid)
        reach = float(
            np.max(np.abs(X[:, 0]) + 3 * float(self.prior_.bandwidth_[0]) * self.prior_.lambda_)
        )
        self.r_grid_ = np.linspace(-reach, reach, nr)
        self.theta_grid_ = THETA_LO + np.arange(nt) * (THETA_PERIOD / nt)
        self.power_ = 1.0
        self._tabulate()
        if self.power == "auto":
            self.power_ = self._choose_power(X, Z)
        else:
            self.power_ = float(self.power)
            if not 0 < self.power_ <= 1:
                raise ValueError(f"power must be 'auto' or in (0, 1], not {self.power!r}")
        self._prepare()
        return self

    def _choose_power(self, X: np.ndarray, Z: np.ndarray) -> float:
        """τ maximising the held-out log posterior density of the true states, Σ_i log
        P_τ(x_i | z_i), over a seeded two-fold split: each fold's model (τ = 1) is fitted
        on the other fold, so μ, σ², the residuals' shape and the prior all meet states
        they were not fitted on. Fewer than ``MIN_POWER_FIT`` grasps: τ = 1."""
        from scipy.optimize import minimize_scalar

        n = len(X)
        if n < MIN_POWER_FIT:
            return 1.0
        order = np.random.default_rng(self.random_state).permutation(n)
        folds = [np.sort(order[: n // 2]), np.sort(order[n // 2 :])]
        params = self.get_params() | {"power": 1.0}
        terms = []
        for k in (0, 1):
            test, train = folds[k], folds[1 - k]
            m = SensingModel(**params).fit(X[train], Z[train])
            Xt, Zt = X[test], Z[test]
            ll_true = m.log_likelihood(Zt, Xt)
            prior_true = m.prior_.score_samples(canonical(Xt, self.topology))  # type: ignore[arg-type]
            base = m._log_const - 0.5 * np.log(m.var_grid_).sum(-1)
            grid_ll = np.stack([base - m._penalty((z - m.mu_grid_) * m._inv_sd) for z in Zt])
            terms.append((ll_true, prior_true, grid_ll, m.log_prior_grid_, math.log(m.cell_area)))

        def neg(tau: float) -> float:
            total = 0.0
            for ll_true, prior_true, grid_ll, log_prior, log_area in terms:
                lp = tau * grid_ll + log_prior[None]
                mx = lp.max(axis=(1, 2))
                log_norm = mx + np.log(np.exp(lp - mx[:, None, None]).sum(axis=(1, 2)))
                total += float(np.sum(tau * ll_true + prior_true - log_norm - log_area))
            return -total

        res = minimize_scalar(neg, bounds=(0.02, 1.0), method="bounded", options={"xatol": 1e-3})
        return float(res.x)

    def _fit_shape(self, F: np.ndarray, resid: np.ndarray) -> None:
        """ν_, shape_: the joint Student-t of the standardised residuals, by maximum
        likelihood on the σ² half, each residual divided by the σ of the σ² GP fitted
        without it (leave-one-out; the in-sample σ² would understate the tails)."""
        S = self.n_sensors_
        self.nu_ = math.inf
        self.shape_ = np.eye(S)
        if self.likelihood == "gaussian":
            return
        if self.likelihood != "student-t":
            raise ValueError(
                f"likelihood must be 'student-t' or 'gaussian', not {self.likelihood!r}"
            )
        U = np.empty_like(resid)
        for j, gp in enumerate(self.var_gps_):
            var = np.maximum(gp.predict(F), self.var_floor_[j])
            var[gp.train_index] = np.maximum(gp.loo_mean(), self.var_floor_[j])
            U[:, j] = resid[:, j] / np.sqrt(var)
        self.nu_, self.shape_ = fit_multivariate_t(U)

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
        """Derived grids used per grasp: 1/σ, the whitening of the residuals and the
        z-independent part of log P(x|z)."""
        S = self.n_sensors_
        self._gauss = not math.isfinite(self.nu_)
        self._whiten = np.linalg.cholesky(np.linalg.inv(self.shape_))  # Σ⁻¹ = A Aᵀ
        self._identity = bool(np.allclose(self.shape_, np.eye(S), rtol=0, atol=0))
        logdet = float(np.linalg.slogdet(self.shape_)[1])
        if self._gauss:
            self._log_const = -0.5 * S * LOG_2PI - 0.5 * logdet
        else:
            self._log_const = _t_log_const(self.nu_, S) - 0.5 * logdet
        self._inv_sd = 1.0 / np.sqrt(self.var_grid_)
        tau = getattr(self, "power_", 1.0)
        self._log_base = self.log_prior_grid_ + tau * (
            self._log_const - 0.5 * np.log(self.var_grid_).sum(-1)
        )

    def _posterior_penalty(self, d: np.ndarray) -> np.ndarray:
        """τ × ``_penalty``: the z-dependent part of -log P(z|x)^τ."""
        return self.power_ * self._penalty(d)

    def _penalty(self, d: np.ndarray) -> np.ndarray:
        """-log of the z-dependent factor of P(z|x) from the standardised residuals
        d = (z - μ) / σ (..., S) → (...)."""
        q = (d * d).sum(-1) if self._identity else ((d @ self._whiten) ** 2).sum(-1)
        if self._gauss:
            return 0.5 * q
        return 0.5 * (self.nu_ + self.n_sensors_) * np.log1p(q / self.nu_)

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
        d = (np.asarray(Z, dtype=float) - mu) / np.sqrt(var)
        return self._log_const - 0.5 * np.log(var).sum(-1) - self._penalty(d)

    def log_posterior_grid(self, Z: np.ndarray) -> np.ndarray:
        """log of the cell masses of P(x|z) (normalised) for readings Z (S,) or (m, S).

        → (nr, nθ) or (m, nr, nθ) float; exp(...) sums to 1 over the grid.
        """
        self._check()
        Z = np.asarray(Z, dtype=float)
        one = Z.ndim == 1
        if one:  # the per-grasp path of ActionPredictor: no 4-D temporaries
            d = Z - self.mu_grid_
            d *= self._inv_sd
            lp = self._log_base - self._posterior_penalty(d)
            lp -= lp.max()
            lp -= math.log(np.exp(lp).sum())
            return lp
        Zb = Z.reshape(-1, self.n_sensors_)
        d = Zb[:, None, None, :] - self.mu_grid_[None]
        lp = self._log_base[None] - self._posterior_penalty(d * self._inv_sd[None])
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
        point = self.power_ * self.log_likelihood(Z, X) + self.prior_.score_samples(
            canonical(X, self.topology)  # type: ignore[arg-type]
        )
        for i0 in range(0, len(Z), 64):
            Zi = Z[i0 : i0 + 64]
            d = Zi[:, None, None, :] - self.mu_grid_[None]
            lp = self._log_base[None] - self._posterior_penalty(d * self._inv_sd[None])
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
            "prior_lambda": self.prior_.lambda_,
            "r_grid": self.r_grid_,
            "theta_grid": self.theta_grid_,
            "mu_grid": self.mu_grid_,
            "var_grid": self.var_grid_,
            "log_prior_grid": self.log_prior_grid_,
            "var_floor": self.var_floor_,
            "nu": np.array([self.nu_]),
            "shape": self.shape_,
            "power": np.array([self.power_]),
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
        if "prior_lambda" in arrays:  # else a model from before adaptive priors: fixed kernels
            model.prior_.set_lambda(arrays["prior_lambda"])
        model.mean_gps_ = [
            GaussianProcess.from_arrays(f"mean{j}_", arrays) for j in range(n_sensors)
        ]
        model.var_gps_ = [GaussianProcess.from_arrays(f"var{j}_", arrays) for j in range(n_sensors)]
        model.var_floor_ = np.asarray(arrays["var_floor"], dtype=float)
        if "nu" in arrays:
            model.nu_ = float(np.asarray(arrays["nu"], dtype=float).reshape(1)[0])
            model.shape_ = np.asarray(arrays["shape"], dtype=float).reshape(n_sensors, n_sensors)
        else:  # a model fitted before the Student-t option: the paper's Gaussians
            model.nu_, model.shape_ = math.inf, np.eye(n_sensors)
        model.power_ = float(np.asarray(arrays.get("power", [1.0]), dtype=float).reshape(1)[0])
        if not 0 < model.power_ <= 1:
            raise ValueError("array 'power' must be in (0, 1]")
        if not model.nu_ > 0 or not np.all(np.linalg.eigvalsh(model.shape_) > 0):
            raise ValueError("array 'nu' must be positive and 'shape' positive definite")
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
