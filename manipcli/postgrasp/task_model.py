"""Task requirements φ(ε) = P(a_p = 1 | x), ε = p - x (paper section 3.2, Eq. 4).

From perturbed trials C2 = {(ε_i, y_i)} (ε uniform in [-Δr, Δr] × [-Δθ, Δθ], y the
outcome), a GP regresses the Bernoulli parameter φ on ε, as the paper does: the GP's mean
is clipped to [0, 1], its latent standard deviation averaged over the perturbation box is
the paper's convergence measure and stopping criterion (Fig. 4, bottom row), computed
against the number of trials by re-solving the GP on the first n trials with the
hyperparameters of the full fit.

Outside the sampled box φ is taken to be 0, the paper's premise in choosing the box
("large enough where we expect failure for anything outside of that range").

``condition="readings"`` (the default of `manip fit-task`, a deviation from the paper): φ(ε; z) =
P(a_p = 1 | ε, z), one GP over (ε, z) with z the grasp's sensor readings. The paper's φ(ε)
assumes that success depends on the grasp only through ε = p - x; in the simulation it
does not (executing the true state, ε ≈ 0, succeeds for some grasps nearly always and for
others almost never, and the finger encoders tell them apart), so a φ averaged over all
grasps caps every prediction at that average's φ(0) while the grasps the sensors single
out succeed far more often (docs/post-grasp.md, *Calibration*). Because ε is drawn
independently of the grasp, the perturbed trials identify P(success | ε, z) directly;
``condition="none"`` is the paper's φ(ε).

``axes="auto"`` (the default, a deviation from the paper): the GP's ε features are ε in the
principal axes of the successful trials' (standardised) perturbations, when the pooled φ
predicts the held-out outcomes better so (leave-one-out); otherwise the paper's (ε_r, ε_θ).
The kernel's length scales are per feature (ARD), so on the paper's axes a narrow band of
success lying across them can only be fitted by short length scales in both, which the
data cannot support, and the GP flattens its peak: drop succeeds along ε_r ≈ -ℓ ε_θ (an
offset and a tilt of the marker cancel at its lower end, ℓ its reach below the hand), and
on the paper's axes its φ(ε; z) stopped at 0.55 for grasps that succeed 86% of the time
(docs/post-grasp.md, *Calibration*). ``eps_basis_`` holds the map, ε features = ε @ basis.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.linalg
from sklearn.base import BaseEstimator

from manipcli.postgrasp.calibration import Recalibration
from manipcli.postgrasp.gp import GaussianProcess, fit_gp

CONDITIONS = ("none", "readings")
AXES = ("auto", "paper")
#: fewest training readings over which the predictive std and φ(0) of a model conditioned
#: on the readings are averaged (seeded subsample, stored with the model)
STD_READINGS = 12
#: a conditioned φ's white noise is at least this (standardised outcomes): binary outcomes
#: are noisy, and in five dimensions the marginal likelihood otherwise interpolates them
#: (seen: noise 1e-6, length scales of a few mm on insert)
CONDITIONED_NOISE_FLOOR = 0.1


def _loo_loglik(gp: GaussianProcess, y: np.ndarray) -> float:
    """Mean leave-one-out Bernoulli log-likelihood of the outcomes at the GP's training
    points, its means clipped to [0.001, 0.999]."""
    p = np.clip(gp.loo_mean(), 1e-3, 1 - 1e-3)
    t = np.asarray(y, dtype=float)[gp.train_index]
    return float(np.mean(t * np.log(p) + (1 - t) * np.log(1 - p)))


def principal_axes(eps: np.ndarray, success: np.ndarray) -> np.ndarray | None:
    """(2, 2) map of ε to its coordinates along the principal axes of the successful
    trials' perturbations, each axis of ε first scaled by its std over all trials; None
    when fewer than 3 trials succeeded or failed (nothing to orient by).

    The columns are the eigenvectors of the successes' second moment about ε = 0 (where
    an action meant for the true state lands), ordered by eigenvalue; each is signed so
    that its largest entry is positive (a deterministic choice)."""
    eps = np.asarray(eps, dtype=float)
    ok = np.asarray(success, dtype=bool)
    if ok.sum() < 3 or (~ok).sum() < 3:
        return None
    scale = eps.std(axis=0)
    if np.any(scale < 1e-12):
        return None
    e = eps[ok] / scale
    _, vec = np.linalg.eigh(e.T @ e / len(e))
    vec = vec * np.where(vec[np.argmax(np.abs(vec), axis=0), [0, 1]] < 0, -1.0, 1.0)
    return np.diag(1.0 / scale) @ vec


class TaskModel(BaseEstimator):
    """φ(ε) by GP regression of the Bernoulli parameter.

    Parameters
    ----------
    n_optimise : trials for the hyperparameter fit (seeded subsample)
    max_train : at most this many trials for the final solve
    std_grid : points per axis of the grid over the box that averages the predictive std
    restarts : extra hyperparameter optimisations from seeded random starts
    condition : "readings" | "none": φ(ε; z) over (ε, the sensor readings z), or the
        paper's φ(ε) (module docstring)
    axes : "auto" | "paper": the ε features in the principal axes of the successes when
        that predicts better (leave-one-out), or always the paper's (module docstring)
    random_state : seed of the subsamples

    Attributes
    ----------
    gp_ : GaussianProcess on ε, or on (ε, z) when conditioned (standardised inside); its ε
        features are ε @ eps_basis_
    eps_basis_ : (2, 2) float, the map of ε to the GP's ε features (the identity on the
        paper's axes)
    uses_readings_ : bool, whether φ(ε; z) was kept (``conditioned``)
    loo_loglik_ : (2,) float, leave-one-out log-likelihood of φ(ε) and of φ(ε; z) (nan if
        not fitted)
    n_readings_ : int, S (0: not conditioned)
    std_z_ : (k, S) float, the training readings that average std and φ(0) ((0, 0) if not
        conditioned)
    extent_ : (2,) float, the half-widths (Δr, Δθ) of the perturbation box
    mean_std_ : float, the average predictive std of φ over the box
    calibration_ : Recalibration | None, the map of the predicted P(a_p = 1 | z) learnt by
        `manip fit-task --calibrate` from predicted trials (None: the predictions as Eq. 6
        gives them); it belongs to this model with one sensing model, whose arrays' sha256
        the model folder records (``ActionPredictor.load`` checks it)
    n_trials_ : int
    success_rate_ : float
    """

    def __init__(
        self,
        n_optimise: int = 600,
        max_train: int = 1500,
        std_grid: int = 21,
        restarts: int = 2,
        condition: str = "none",
        axes: str = "auto",
        random_state: int = 0,
    ):
        self.n_optimise = n_optimise
        self.max_train = max_train
        self.std_grid = std_grid
        self.restarts = restarts
        self.condition = condition
        self.axes = axes
        self.random_state = random_state

    @property
    def conditioned(self) -> bool:
        """Whether the fitted φ depends on the readings z too: ``condition="readings"``
        and φ(ε; z) predicted the training outcomes better than φ(ε) (leave-one-out),
        ``uses_readings_``. Before fitting: whether it was asked for."""
        if hasattr(self, "uses_readings_"):
            return bool(self.uses_readings_)
        return self.condition == "readings"

    def fit(self, eps: np.ndarray, success: np.ndarray, z: np.ndarray | None = None) -> TaskModel:
        """eps (n, 2) perturbations p - x, success (n,) bool, z (n, S) the grasps' readings
        (needed when conditioned, ignored otherwise); n ≥ 4."""
        from threadpoolctl import threadpool_limits

        with threadpool_limits(1):  # see SensingModel.fit
            return self._fit(eps, success, z)

    def _fit(self, eps: np.ndarray, success: np.ndarray, z) -> TaskModel:
        if self.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {CONDITIONS}, not {self.condition!r}")
        if self.axes not in AXES:
            raise ValueError(f"axes must be one of {AXES}, not {self.axes!r}")
        eps = np.asarray(eps, dtype=float)
        y = np.asarray(success, dtype=float)
        if eps.ndim != 2 or eps.shape[1] != 2 or len(eps) != len(y) or len(y) < 4:
            raise ValueError(f"need (n ≥ 4, 2) perturbations and (n,) outcomes, got {eps.shape}")
        rng = np.random.default_rng(self.random_state)
        kw = {}
        self.n_readings_ = 0
        self.std_z_ = np.zeros((0, 0))
        if self.condition == "readings":
            if z is None:
                raise ValueError("a task model conditioned on the readings needs z (n, S)")
            z = np.asarray(z, dtype=float)
            if z.ndim != 2 or len(z) != len(y) or z.shape[1] < 1:
                raise ValueError(f"need (n, S) readings for {len(y)} trials, got {z.shape}")
            self.n_readings_ = int(z.shape[1])
            k = min(len(z), STD_READINGS)
            pick = np.sort(np.random.default_rng(self.random_state + 1).permutation(len(z))[:k])
            self.std_z_ = z[pick].copy()
            kw["noise_bounds"] = (CONDITIONED_NOISE_FLOOR, 1e1)
        # Binary outcomes leave the marginal likelihood with poor local optima (seen: a flat
        # φ along r, ℓ_r = 70 std, φ(0) half the truth): two more seeded starts.
        gp_kw = {
            "n_optimise": self.n_optimise,
            "max_train": self.max_train,
            "length_scale": 0.5,
            "restarts": self.restarts,
        }
        # φ(ε) first, from the seed's generator as when not conditioned (the same fit)
        self.eps_basis_ = np.eye(2)
        self.gp_eps_ = fit_gp(eps, y, rng, **gp_kw)
        loo = _loo_loglik(self.gp_eps_, y)
        basis = principal_axes(eps, y) if self.axes == "auto" else None
        if basis is not None:
            # its own generator: the paper's-axes fit above stays that of axes="paper"
            sub = np.random.default_rng([self.random_state, 2])
            gp = fit_gp(eps @ basis, y, sub, **gp_kw)
            turned = _loo_loglik(gp, y)  # an (n, n) inverse: once
            if turned > loo:
                self.eps_basis_, self.gp_eps_, loo = basis, gp, turned
        self.gp_ = self.gp_eps_
        self.loo_loglik_ = (loo, math.nan)
        self.uses_readings_ = False
        if self.condition == "readings":
            features = np.hstack([eps @ self.eps_basis_, z])
            gp = fit_gp(features, y, rng, **gp_kw, **kw)
            self.loo_loglik_ = (self.loo_loglik_[0], _loo_loglik(gp, y))
            # In five dimensions the GP can overfit binary outcomes (insert: noise at its
            # floor, length scales of 0.01 std, leave-one-out log-likelihood -0.262 against
            # -0.225 for φ(ε)); then the readings are left out.
            if self.loo_loglik_[1] > self.loo_loglik_[0]:
                self.gp_, self.uses_readings_ = gp, True
        if not self.uses_readings_:
            self.n_readings_, self.std_z_ = 0, np.zeros((0, 0))
        self.extent_ = np.abs(eps).max(axis=0)
        self.calibration_ = None
        self.n_trials_ = int(len(y))
        self.success_rate_ = float(y.mean())
        self.mean_std_ = float(self.predict_std(*self._std_queries()).mean())
        return self

    def _std_queries(self) -> tuple[np.ndarray, np.ndarray | None]:
        """(ε, z) where the predictive std is averaged: the box grid, times the stored
        training readings when conditioned."""
        box = self.box_grid()
        if not self.conditioned:
            return box, None
        k = len(self.std_z_)
        return np.tile(box, (k, 1)), np.repeat(self.std_z_, len(box), axis=0)

    def _features(self, eps: np.ndarray, z) -> np.ndarray:
        eps = np.asarray(eps, dtype=float).reshape(-1, 2) @ self.eps_basis_
        if not self.conditioned:
            return eps
        if z is None:
            raise ValueError("this task model is conditioned on the readings: pass z")
        z = np.asarray(z, dtype=float)
        if z.ndim == 1:
            z = np.broadcast_to(z, (len(eps), len(z)))
        if z.shape != (len(eps), self.n_readings_):
            raise ValueError(f"need readings of {self.n_readings_} sensors, got {z.shape}")
        return np.hstack([eps, z])

    def phi_at_zero(self) -> float:
        """φ(0): with readings, its mean over the stored training readings."""
        self._check()
        if not self.conditioned:
            return float(self.predict(np.zeros((1, 2)))[0])
        zeros = np.zeros((len(self.std_z_), 2))
        return float(self.predict(zeros, self.std_z_).mean())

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

    def predict(self, eps: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """φ(ε) (or φ(ε; z)) for ε (n, 2), z (S,) or (n, S) → (n,) in [0, 1] (0 outside
        the sampled box). z is needed when conditioned and ignored otherwise."""
        self._check()
        eps = np.asarray(eps, dtype=float).reshape(-1, 2)
        phi = np.clip(self.gp_.predict(self._features(eps, z)), 0.0, 1.0)
        return np.where(self.inside(eps), phi, 0.0)

    def predict_pooled(self, eps: np.ndarray) -> np.ndarray:
        """The paper's φ(ε), pooled over all grasps, for ε (n, 2) → (n,) in [0, 1] (0
        outside the box); the same as ``predict`` when not conditioned. A conditioned model
        chooses its actions by it (``ActionPredictor``)."""
        self._check()
        eps = np.asarray(eps, dtype=float).reshape(-1, 2)
        phi = np.clip(self.gp_eps_.predict(eps @ self.eps_basis_), 0.0, 1.0)
        return np.where(self.inside(eps), phi, 0.0)

    def predict_std(self, eps: np.ndarray, z: np.ndarray | None = None) -> np.ndarray:
        """The GP's latent predictive std of φ at ε (n, 2) (and z) → (n,)."""
        self._check()
        return self.gp_.predict(self._features(eps, z), return_std=True)[1]

    def std_versus_trials(
        self, eps: np.ndarray, success: np.ndarray, counts: list[int], z: np.ndarray | None = None
    ) -> list[dict]:
        """Average predictive std over the box after the first n trials, for n in counts.

        The paper's stopping criterion (Fig. 4, bottom). Each point re-solves the GP on the
        first n trials (in the order given) with this fit's hyperparameters. z: the
        trials' readings, when conditioned.
        """
        self._check()
        y = np.asarray(success, dtype=float)
        F = self._features(eps, z)
        gp = self.gp_
        Q = (self._features(*self._std_queries()) - gp.feat_mean) / gp.feat_scale / gp.length_scale
        out = []
        for n in counts:
            n = int(min(n, len(y)))
            if n < 2:
                continue
            S = (F[:n] - gp.feat_mean) / gp.feat_scale / gp.length_scale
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
        out["eps_basis"] = self.eps_basis_
        out["std_z"] = self.std_z_
        out["uses_readings"] = np.array([float(self.conditioned)])
        out["loo_loglik"] = np.asarray(getattr(self, "loo_loglik_", (math.nan, math.nan)))
        if self.conditioned:
            out.update(self.gp_eps_.to_arrays("phieps_"))
        if getattr(self, "calibration_", None) is not None:
            out["calibration"] = self.calibration_.to_array()
        out["summary"] = np.array([self.n_trials_, self.success_rate_, self.mean_std_], float)
        return out

    @classmethod
    def from_arrays(cls, params: dict, arrays: dict[str, np.ndarray], meta=None) -> TaskModel:
        # a model saved before φ could depend on the readings is the paper's φ(ε)
        model = cls(**({"condition": "none"} | dict(params)))
        if model.condition not in CONDITIONS:
            raise ValueError(f"condition must be one of {CONDITIONS}")
        model.gp_ = GaussianProcess.from_arrays("phi_", arrays)
        d = model.gp_.X.shape[1]
        used = float(np.asarray(arrays.get("uses_readings", [d > 2]), dtype=float).reshape(-1)[0])
        model.uses_readings_ = bool(used) and model.condition == "readings"
        model.loo_loglik_ = tuple(
            float(v) for v in np.asarray(arrays.get("loo_loglik", [math.nan] * 2)).reshape(2)
        )
        model.std_z_ = np.asarray(arrays.get("std_z", np.zeros((0, 0))), dtype=float)
        model.n_readings_ = d - 2 if model.conditioned else 0
        if not model.conditioned and d != 2:
            raise ValueError("the φ GP must take 2-D perturbations")
        if model.conditioned and (
            d < 3 or model.std_z_.ndim != 2 or model.std_z_.shape[1] != d - 2
        ):
            raise ValueError("a conditioned φ GP takes (ε, z) and stores readings std_z")
        model.gp_eps_ = model.gp_
        if model.conditioned:
            model.gp_eps_ = GaussianProcess.from_arrays("phieps_", arrays)
            if model.gp_eps_.X.shape[1] != 2:
                raise ValueError("the pooled φ GP must take 2-D perturbations")
        model.extent_ = np.asarray(arrays["extent"], dtype=float).reshape(2)
        # a model saved before the ε axes could turn has the paper's
        model.eps_basis_ = np.asarray(arrays.get("eps_basis", np.eye(2)), dtype=float)
        if model.eps_basis_.shape != (2, 2) or not np.all(np.isfinite(model.eps_basis_)):
            raise ValueError("eps_basis must be a finite (2, 2) matrix")
        model.calibration_ = (
            Recalibration.from_array(arrays["calibration"]) if "calibration" in arrays else None
        )
        n, rate, std = np.asarray(arrays["summary"], dtype=float).reshape(3)
        model.n_trials_, model.success_rate_, model.mean_std_ = int(n), float(rate), float(std)
        return model
