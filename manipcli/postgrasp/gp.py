"""Gaussian-process regression stored as arrays: fitted with scikit-learn, predicted here.

scikit-learn finds the kernel hyperparameters (marginal likelihood, L-BFGS) on a seeded
subsample; the final solve on the whole training set and every prediction are done here
from plain arrays, so a saved model needs no pickle and predicts exactly as it did when it
was fitted. The kernel is c · exp(-½ Σ_d ((a_d - b_d) / ℓ_d)²) + w δ_ab on standardised
features, the targets are standardised too.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.linalg

FIELDS = ("X", "alpha", "chol", "length_scale", "feat_mean", "feat_scale")
SCALARS = ("constant", "noise", "y_mean", "y_std")


@dataclass(frozen=True, eq=False)
class GaussianProcess:
    """A fitted GP regression (squared-exponential ARD kernel plus white noise)."""

    X: np.ndarray  # (n, d) standardised training features
    alpha: np.ndarray  # (n,) K⁻¹ y of the standardised targets
    chol: np.ndarray  # (n, n) lower Cholesky factor of K (for predictive std), or (0, 0)
    length_scale: np.ndarray  # (d,)
    feat_mean: np.ndarray  # (d,)
    feat_scale: np.ndarray  # (d,)
    constant: float
    noise: float
    y_mean: float
    y_std: float
    #: indices (into the fitted arrays) of the training points, in X's order; not stored
    train_index: np.ndarray | None = None

    def loo_mean(self) -> np.ndarray:
        """Leave-one-out posterior means at the training points (same hyperparameters):
        y_i - α_i / [K⁻¹]_ii in standardised units (Rasmussen & Williams, Eq. 5.12).
        Needs the Cholesky factor (a freshly fitted GP has it)."""
        if self.chol.size == 0:
            raise ValueError("this GP was stored without its Cholesky factor: no LOO means")
        n = len(self.alpha)
        K_inv = scipy.linalg.cho_solve((self.chol, True), np.eye(n))
        t = self.chol @ (self.chol.T @ self.alpha)  # K α: the standardised targets
        return (t - self.alpha / np.diag(K_inv)) * self.y_std + self.y_mean

    def _k(self, F: np.ndarray) -> np.ndarray:
        A = (np.asarray(F, dtype=float) - self.feat_mean) / self.feat_scale / self.length_scale
        B = self.X / self.length_scale
        d2 = (A**2).sum(1)[:, None] + (B**2).sum(1)[None, :] - 2 * A @ B.T
        return self.constant * np.exp(-0.5 * np.maximum(d2, 0.0))

    def predict(self, F: np.ndarray, return_std: bool = False):
        """Posterior mean (m,) at raw features F (m, d); with the latent std (m,) too."""
        K = self._k(F)
        mean = K @ self.alpha * self.y_std + self.y_mean
        if not return_std:
            return mean
        if self.chol.size == 0:
            raise ValueError("this GP was stored without its Cholesky factor: no std")
        v = scipy.linalg.solve_triangular(self.chol, K.T, lower=True)
        var = np.maximum(self.constant - (v**2).sum(0), 0.0)
        return mean, np.sqrt(var) * self.y_std

    def to_arrays(self, prefix: str, with_chol: bool = False) -> dict[str, np.ndarray]:
        """The GP as named arrays; the (n, n) Cholesky factor only if asked (it is big)."""
        out = {f"{prefix}{k}": np.asarray(getattr(self, k), dtype=float) for k in FIELDS}
        if not with_chol:
            out[f"{prefix}chol"] = np.zeros((0, 0))
        out[f"{prefix}scalars"] = np.array([getattr(self, k) for k in SCALARS], dtype=float)
        return out

    @classmethod
    def from_arrays(cls, prefix: str, arrays: dict[str, np.ndarray]) -> GaussianProcess:
        scalars = arrays[f"{prefix}scalars"]
        gp = cls(
            **{k: np.asarray(arrays[f"{prefix}{k}"], dtype=float) for k in FIELDS},
            **{k: float(v) for k, v in zip(SCALARS, scalars, strict=True)},
        )
        n, d = gp.X.shape
        chol_ok = gp.chol.shape in ((n, n), (0, 0))
        if gp.alpha.shape != (n,) or not chol_ok or gp.length_scale.shape != (d,):
            raise ValueError(f"inconsistent GP arrays under '{prefix}'")
        return gp


def _lbfgs(obj_func, initial_theta, bounds):
    """scikit-learn's optimiser with a cap on iterations: the marginal likelihood is flat
    near its optimum and the last hundred iterations change nothing that matters."""
    import scipy.optimize

    res = scipy.optimize.minimize(
        obj_func,
        initial_theta,
        method="L-BFGS-B",
        jac=True,
        bounds=bounds,
        options={"maxiter": MAX_ITER},
    )
    return res.x, res.fun


MAX_ITER = 40


def fit_gp(
    F: np.ndarray,
    y: np.ndarray,
    rng: np.random.Generator,
    *,
    n_optimise: int = 300,
    max_train: int = 1500,
    length_scale: float = 1.0,
    length_bounds: tuple[float, float] = (1e-2, 1e2),
    noise_bounds: tuple[float, float] = (1e-6, 1e1),
    restarts: int = 0,
) -> GaussianProcess:
    """Fit a GP regression of y (n,) on features F (n, d).

    Hyperparameters: scikit-learn's marginal-likelihood fit on a subsample of ``n_optimise``
    points (seeded by ``rng``); then the exact solve on at most ``max_train`` points.
    ``length_bounds`` bound the length scales in units of each feature's std; ``restarts``
    more optimisations from seeded random starts guard against a poor local optimum.
    ``noise_bounds`` bound the white-noise level (standardised targets).
    """
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    F = np.asarray(F, dtype=float)
    y = np.asarray(y, dtype=float)
    n, d = F.shape
    feat_mean = F.mean(0)
    feat_scale = F.std(0)
    feat_scale[feat_scale < 1e-12] = 1.0
    S = (F - feat_mean) / feat_scale
    y_mean = float(y.mean())
    y_std = float(y.std()) or 1.0
    t = (y - y_mean) / y_std

    pick = rng.permutation(n)
    opt = pick[: min(n, n_optimise)]
    kernel = ConstantKernel(1.0, (1e-3, 1e3)) * RBF(
        np.full(d, length_scale), length_bounds
    ) + WhiteKernel(max(0.1, noise_bounds[0]), noise_bounds)
    gpr = GaussianProcessRegressor(
        kernel,
        optimizer=_lbfgs,
        normalize_y=False,
        n_restarts_optimizer=restarts,
        random_state=int(rng.integers(2**31)),
    )
    import warnings

    from sklearn.exceptions import ConvergenceWarning
    from threadpoolctl import threadpool_limits

    # Small dense matrices: BLAS threads cost far more than they give on a shared machine
    # (7x slower measured on 2 busy cores).
    with warnings.catch_warnings(), threadpool_limits(1):
        # a hyperparameter at its bound is a fine answer here (e.g. a flat direction)
        warnings.simplefilter("ignore", ConvergenceWarning)
        gpr.fit(S[opt], t[opt])
    k = gpr.kernel_
    constant = float(k.k1.k1.constant_value)
    ls = np.atleast_1d(np.asarray(k.k1.k2.length_scale, dtype=float))
    ls = np.broadcast_to(ls, (d,)).copy()
    noise = float(k.k2.noise_level)

    train = np.sort(pick[: min(n, max_train)])
    X = S[train]
    A = X / ls
    d2 = (A**2).sum(1)[:, None] + (A**2).sum(1)[None, :] - 2 * A @ A.T
    K = constant * np.exp(-0.5 * np.maximum(d2, 0.0)) + (noise + 1e-10) * np.eye(len(train))
    chol = np.linalg.cholesky(K)
    alpha = scipy.linalg.cho_solve((chol, True), t[train])
    return GaussianProcess(
        X=X,
        alpha=alpha,
        chol=chol,
        length_scale=ls,
        feat_mean=feat_mean,
        feat_scale=feat_scale,
        constant=constant,
        noise=noise,
        y_mean=y_mean,
        y_std=y_std,
        train_index=train,
    )
