"""Task requirements φ(ε) = P(a_p = 1 | x), ε = p - x (paper section 3.2, Eq. 4).

From perturbed trials C2 = {(ε_i, y_i)} (ε uniform in [-Δr, Δr] × [-Δθ, Δθ], y the
outcome), a GP regresses the Bernoulli parameter φ on ε, as the paper does: the GP's mean
is clipped to [0, 1], its latent standard deviation averaged over the perturbation box is
the paper's convergence measure and stopping criterion (Fig. 4, bottom row), computed
against the number of trials by re-solving the GP on the first n trials with the
hyperparameters of the full fit.

Outside the sampled box φ is taken to be 0, the paper's premise in choosing the box
("large enough where we expect failure for anything outside of that range").
"""

from __future__ import annotations

import numpy as np
import scipy.linalg
from sklearn.base import BaseEstimator

from manipcli.postgrasp.gp import GaussianProcess, fit_gp


class TaskModel(BaseEstimator):
    """φ(ε) by GP regression of the Bernoulli parameter.

    Parameters
    ----------
    n_optimise : trials for the hyperparameter fit (seeded subsample)
    max_train : at most this many trials for the final solve
    std_grid : points per axis of the grid over the box that averages the predictive std
    restarts : extra hyperparameter optimisations from seeded random starts
    random_state : seed of the subsamples

    Attributes
    ----------
    gp_ : GaussianProcess on ε (standardised inside)
    extent_ : (2,) float, the half-widths (Δr, Δθ) of the perturbation box
    mean_std_ : float, the average predictive std of φ over the box
    n_trials_ : int
    success_rate_ : float
    """

    def __init__(
        self,
        n_optimise: int = 600,
        max_train: int = 1500,
        std_grid: int = 21,
        restarts: int = 2,
        random_state: int = 0,
    ):
        self.n_optimise = n_optimise
        self.max_train = max_train
        self.std_grid = std_grid
        self.restarts = restarts
        self.random_state = random_state

    def fit(self, eps: np.ndarray, success: np.ndarray) -> TaskModel:
        """eps (n, 2) perturbations p - x, success (n,) bool; n ≥ 4."""
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1):  # see SensingModel.fit
            return self._fit(eps, success)

    def _fit(self, eps: np.ndarray, success: np.ndarray) -> TaskModel:
        eps = np.asarray(eps, dtype=float)
        y = np.asarray(success, dtype=float)
        if eps.ndim != 2 or eps.shape[1] != 2 or len(eps) != len(y) or len(y) < 4:
            raise ValueError(f"need (n ≥ 4, 2) perturbations and (n,) outcomes, got {eps.shape}")
        rng = np.random.default_rng(self.random_state)
        # Binary outcomes leave the marginal likelihood with poor local optima (seen: a flat
        # φ along r, ℓ_r = 70 std, φ(0) half the truth): two more seeded starts.
        self.gp_ = fit_gp(
            eps,
            y,
            rng,
            n_optimise=self.n_optimise,
            max_train=self.max_train,
            length_scale=0.5,
            restarts=self.restarts,
        )
        self.extent_ = np.abs(eps).max(axis=0)
        self.n_trials_ = int(len(y))
        self.success_rate_ = float(y.mean())
        self.mean_std_ = float(self.predict_std(self.box_grid()).mean())
        return self

    def _check(self) -> None:
        if not hasattr(self, "gp_"):
            raise RuntimeError("TaskModel is not fitted yet; call fit(eps, success) first")

    def box_grid(self) -> np.ndarray:
        """(std_grid², 2) ε points spanning the perturbation box."""
        self._check()
        a = np.linspace(-self.extent_[0], self.extent_[0], self.std_grid)
        b = np.linspace(-self.extent_[1], self.extent_[1], self.std_grid)
        aa, bb = np.meshgrid(a, b, indexing="ij")
        return np.stack([aa.ravel(), bb.ravel()], axis=1)

    def inside(self, eps: np.ndarray) -> np.ndarray:
        """Whether ε (n, 2) lies in the sampled box → (n,) bool."""
        self._check()
        return np.all(np.abs(np.asarray(eps, dtype=float)) <= self.extent_ * (1 + 1e-9), axis=-1)

    def predict(self, eps: np.ndarray) -> np.ndarray:
        """φ(ε) for ε (n, 2) → (n,) in [0, 1] (0 outside the sampled box)."""
        self._check()
        eps = np.asarray(eps, dtype=float).reshape(-1, 2)
        phi = np.clip(self.gp_.predict(eps), 0.0, 1.0)
        return np.where(self.inside(eps), phi, 0.0)

    def predict_std(self, eps: np.ndarray) -> np.ndarray:
        """The GP's latent predictive std of φ at ε (n, 2) → (n,)."""
        self._check()
        return self.gp_.predict(np.asarray(eps, dtype=float).reshape(-1, 2), return_std=True)[1]

    def std_versus_trials(
        self, eps: np.ndarray, success: np.ndarray, counts: list[int]
    ) -> list[dict]:
        """Average predictive std over the box after the first n trials, for n in counts.

        The paper's stopping criterion (Fig. 4, bottom). Each point re-solves the GP on the
        first n trials (in the order given) with this fit's hyperparameters.
        """
        self._check()
        eps = np.asarray(eps, dtype=float)
        y = np.asarray(success, dtype=float)
        gp = self.gp_
        Q = (self.box_grid() - gp.feat_mean) / gp.feat_scale / gp.length_scale
        out = []
        for n in counts:
            n = int(min(n, len(y)))
            if n < 2:
                continue
            S = (eps[:n] - gp.feat_mean) / gp.feat_scale / gp.length_scale
            d2 = (S**2).sum(1)[:, None] + (S**2).sum(1)[None, :] - 2 * S @ S.T
            K = gp.constant * np.exp(-0.5 * np.maximum(d2, 0)) + (gp.noise + 1e-10) * np.eye(n)
            L = np.linalg.cholesky(K)
            d2q = (Q**2).sum(1)[:, None] + (S**2).sum(1)[None, :] - 2 * Q @ S.T
            Kq = gp.constant * np.exp(-0.5 * np.maximum(d2q, 0))
            v = scipy.linalg.solve_triangular(L, Kq.T, lower=True)
            std = np.sqrt(np.maximum(gp.constant - (v**2).sum(0), 0)) * gp.y_std
            mean = Kq @ scipy.linalg.cho_solve((L, True), (y[:n] - gp.y_mean) / gp.y_std)
            out.append(
                {
                    "trials": n,
                    "mean_std": float(std.mean()),
                    "mean_phi": float(np.clip(mean * gp.y_std + gp.y_mean, 0, 1).mean()),
                }
            )
        return out

    # -- storage (see io) ---------------------------------------------------------------
    def to_arrays(self) -> dict[str, np.ndarray]:
        self._check()
        out = self.gp_.to_arrays("phi_")
        out["extent"] = self.extent_
        out["summary"] = np.array([self.n_trials_, self.success_rate_, self.mean_std_], float)
        return out

    @classmethod
    def from_arrays(cls, params: dict, arrays: dict[str, np.ndarray], meta=None) -> TaskModel:
        model = cls(**params)
        model.gp_ = GaussianProcess.from_arrays("phi_", arrays)
        if model.gp_.X.shape[1] != 2:
            raise ValueError("the φ GP must take 2-D perturbations")
        model.extent_ = np.asarray(arrays["extent"], dtype=float).reshape(2)
        n, rate, std = np.asarray(arrays["summary"], dtype=float).reshape(3)
        model.n_trials_, model.success_rate_, model.mean_std_ = int(n), float(rate), float(std)
        return model
