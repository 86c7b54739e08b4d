"""Choosing the action: P(a_p = 1 | z) for every p by the convolution of Eq. 6.

Paper section 3.3. With ε = p - x (the contract's and the data's convention; the paper
writes both signs) Eq. 5/6 read

    P(a_p = 1 | z) ≈ Σ_ij φ(ε_ij) P(p - ε_ij | z) ΔA

over a grid of ε with the posterior grid's own steps, so P(a|z) for all p at once is a
2-D convolution of the posterior's cell masses with φ sampled on the ε grid: r is padded
with zeros (no mass outside the grid), θ wraps. On a Möbius strip the wrapped columns are
mirrored in r (the symmetric r grid makes that an index flip) and, because ε is measured
with p written near x (``state.difference``, as the collected data are), they meet φ
mirrored in ε_r: two FFT convolutions per grasp. The best action is the p of highest
P(a_p = 1 | z); the caller aborts below a threshold of its choosing
(``ActionChoice.abort`` uses the predictor's).

A task model conditioned on the readings (``TaskModel(condition="readings")``, manip's
default) has φ(ε; z): the same convolution with φ sampled on the ε grid for this grasp's z,
Σ_x P(x|z) φ(p - x; z). Its GP kernel factorises over ε and z, so the ε half of the
kernel matrix is computed once and a grasp costs one matrix-vector product and two more
FFTs.

A task model recalibrated by `manip fit-task --calibrate` maps every P(a_p = 1 | z) by its
increasing ``Recalibration`` (beta calibration learnt from predicted trials): the best action
is the same, its probability the calibrated one (``ActionChoice.raw_probability`` keeps
Eq. 6's).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import scipy.fft


@dataclass(frozen=True, eq=False)
class ActionChoice:
    """The decision for one grasp."""

    p: np.ndarray  # (2,) best action's state parameter (r, θ), canonical
    probability: float  # its predicted P(a_p = 1 | z)
    grid_p: np.ndarray  # (m, 2) every action on the grid
    grid_prob: np.ndarray  # (m,) P(a_p = 1 | z) for each
    abort: bool  # probability below the predictor's abort threshold
    raw_probability: float  # the best action's P(a_p = 1 | z) before the task model's
    # recalibration (the same as probability when it has none)


class ActionPredictor:
    """A sensing model and a task model combined (paper Fig. 1)."""

    def __init__(self, sensing, task, abort_threshold: float = 0.0):
        self.sensing = sensing
        self.task = task
        self.calibration = getattr(task, "calibration_", None)
        self.abort_threshold = float(abort_threshold)
        s = sensing
        dr = float(s.r_grid_[1] - s.r_grid_[0])
        dt = float(s.theta_grid_[1] - s.theta_grid_[0])
        nt = len(s.theta_grid_)
        self.half = (
            int(math.floor(task.extent_[0] / dr + 1e-9)),
            min(int(math.floor(task.extent_[1] / dt + 1e-9)), nt // 2 - 1),
        )
        i = np.arange(-self.half[0], self.half[0] + 1) * dr
        j = np.arange(-self.half[1], self.half[1] + 1) * dt
        ii, jj = np.meshgrid(i, j, indexing="ij")
        self.eps_grid = np.stack([ii, jj], axis=-1)  # (2I+1, 2J+1, 2)
        self._conditioned = bool(getattr(task, "conditioned", False))
        if self._conditioned:
            if task.n_readings_ != sensing.n_sensors_:
                raise ValueError(
                    f"the task model takes {task.n_readings_} readings, the sensing model "
                    f"{sensing.n_sensors_}"
                )
            self._prepare_conditioned(task)
            # the pooled φ(ε), which chooses the action (see ``predict``)
            self.phi_grid = task.predict_pooled(self.eps_grid.reshape(-1, 2)).reshape(ii.shape)
        else:
            self.phi_grid = task.predict(self.eps_grid.reshape(-1, 2)).reshape(ii.shape)
        rr, tt = np.meshgrid(s.r_grid_, s.theta_grid_, indexing="ij")
        self.grid_p = np.stack([rr.ravel(), tt.ravel()], axis=1)
        self._mobius = s.topology == "mobius"
        # φ's spectra once: a grasp then costs two forward FFTs and one inverse
        ni, nj = self.half
        full = (len(s.r_grid_) + 4 * ni, nt + 4 * nj)
        self._fshape = tuple(scipy.fft.next_fast_len(n, real=True) for n in full)
        self._phi_f = scipy.fft.rfft2(self.phi_grid, self._fshape)
        self._phi_mirror_f = scipy.fft.rfft2(self.phi_grid[::-1], self._fshape)

    def _prepare_conditioned(self, task) -> None:
        """The ε factor of φ(ε; z)'s kernel on the ε grid, once: (G, n) with G the grid's
        points, n the GP's training points; and the box mask."""
        gp = task.gp_
        eps = self.eps_grid.reshape(-1, 2)
        A = (eps @ task.eps_basis_ - gp.feat_mean[:2]) / gp.feat_scale[:2] / gp.length_scale[:2]
        B = gp.X[:, :2] / gp.length_scale[:2]
        d2 = (A**2).sum(1)[:, None] + (B**2).sum(1)[None, :] - 2 * A @ B.T
        k = gp.constant * np.exp(-0.5 * np.maximum(d2, 0.0))
        # far points give subnormal floats, which make the product per grasp 20x slower
        # (12 ms against 0.6 ms measured); below 1e-100 they change nothing
        k[k < 1e-100] = 0.0
        self._k_eps = k
        self._z_train = gp.X[:, 2:] / gp.length_scale[2:]
        self._z_shift = gp.feat_mean[2:]
        self._z_div = gp.feat_scale[2:] * gp.length_scale[2:]
        self._inside = task.inside(eps)
        self._gp = gp

    def _phi_for(self, Z: np.ndarray) -> np.ndarray:
        """φ(ε; z) on the ε grid for readings Z (k, S) → (k, 2I+1, 2J+1); the same as
        ``task.predict(eps_grid, z)`` (``test_conditioned_phi_grid_matches_predict``)."""
        Z = np.atleast_2d(np.asarray(Z, dtype=float))
        a = (Z - self._z_shift) / self._z_div
        d2 = (a**2).sum(1)[:, None] + (self._z_train**2).sum(1)[None, :] - 2 * a @ self._z_train.T
        w = np.exp(-0.5 * np.maximum(d2, 0.0)) * self._gp.alpha  # (k, n)
        w[np.abs(w) < 1e-100] = 0.0  # no subnormals (see _prepare_conditioned)
        phi = (w @ self._k_eps.T) * self._gp.y_std + self._gp.y_mean  # (k, G)
        phi = np.where(self._inside, np.clip(phi, 0.0, 1.0), 0.0)
        return phi.reshape(len(Z), *self.eps_grid.shape[:2])

    def phi_grid_for(self, z: np.ndarray) -> np.ndarray:
        """φ on the ε grid (2I+1, 2J+1) for this grasp's readings z (S,)."""
        if not self._conditioned:
            return self.phi_grid
        return self._phi_for(np.asarray(z, dtype=float)[None])[0]

    @classmethod
    def load(
        cls, sensing_model: Path | str, task_model: Path | str, abort_threshold: float = 0.0
    ) -> ActionPredictor:
        """From the folders written by ``fit-sensing`` and ``fit-task`` (validated)."""
        from manipcli.errors import BadInput
        from manipcli.postgrasp.io import load_sensing, load_task

        sensing, s_meta = load_sensing(sensing_model)
        task, t_meta = load_task(task_model)
        wanted = t_meta.get("info", {}).get("calibration", {}).get("sensing_model_sha256")
        if task.calibration_ is not None and wanted != s_meta.get("arrays_sha256"):
            raise BadInput(
                f"the task model {task_model} was recalibrated with another sensing model "
                f"than {sensing_model}",
                "use the sensing model it was calibrated with, or recalibrate it "
                "(`manip fit-task --calibrate`)",
            )
        return cls(sensing, task, abort_threshold)

    def action_probabilities(self, z: np.ndarray) -> np.ndarray:
        """P(a_p = 1 | z) on the posterior grid: z (S,) → (nr, nθ) float."""
        return self._calibrated(self._raw_probabilities(z))

    def _raw_probabilities(self, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        mass = self.sensing.posterior(z)
        if not self._conditioned:
            return self.convolve(mass)
        return self.convolve(mass, self.phi_grid_for(z))

    def _calibrated(self, prob: np.ndarray) -> np.ndarray:
        return prob if self.calibration is None else self.calibration(prob)

    def convolve(self, mass: np.ndarray, phi: np.ndarray | None = None) -> np.ndarray:
        """Σ_x φ(ε(p, x)) mass(x) for cell masses (nr, nθ) → (nr, nθ), ε = p - x.

        ε(p, x) is ``state.difference`` (the data's convention): x as it is, p written near
        it. Without a wrap between them that is Σ_ε φ(ε) mass(p - ε), a convolution. Across
        the wrap of a Möbius strip, p written near x is (-p_r, p_θ ± π), so the wrapped part
        of the posterior (mirrored in r) meets φ mirrored in ε_r: a second convolution.
        ``phi``: φ on the ε grid (default: the predictor's ``phi_grid``).
        """
        ni, nj = self.half
        nr, nt = mass.shape
        fft = scipy.fft
        if phi is None:
            phi_f, phi_mirror_f = self._phi_f, self._phi_mirror_f
        else:
            phi_f = fft.rfft2(phi, self._fshape)
            phi_mirror_f = fft.rfft2(phi[::-1], self._fshape) if nj and self._mobius else None
        if nj == 0 or not self._mobius:
            cols = [mass[:, -nj:], mass, mass[:, :nj]] if nj else [mass]
            spec = fft.rfft2(np.concatenate(cols, axis=1), self._fshape) * phi_f
        else:
            # crossing the θ wrap negates r: on the symmetric r grid an index flip
            head, tail = mass[:, :nj], mass[:, -nj:]
            inner = np.concatenate([0 * tail, mass, 0 * head], axis=1)
            outer = np.concatenate([tail[::-1], 0 * mass, head[::-1]], axis=1)
            spec = fft.rfft2(inner, self._fshape) * phi_f
            spec += fft.rfft2(outer, self._fshape) * phi_mirror_f
        full = fft.irfft2(spec, self._fshape)
        # the r axis was not padded: the "valid" part starts I rows in (zero mass outside)
        out = full[ni : ni + nr, 2 * nj : 2 * nj + nt]
        return np.clip(out, 0.0, 1.0)  # FFT round-off only

    def predict(self, z: np.ndarray) -> ActionChoice:
        """The best action for readings z (S,) and P(a_p = 1 | z) for every p.

        With a task model conditioned on the readings the action is the argmax of Eq. 6
        with the pooled φ(ε) and its probability is P(a_p = 1 | z) with φ(ε; z): the
        pooled φ's shape in ε rests on every trial, φ(ε; z)'s shape for one grasp on the
        trials with readings near z, and its argmax chased that noise (insert, validation:
        the best action's θ moved off by up to 0.3 rad and success fell from 27 % to 4 %;
        docs/post-grasp.md, *Calibration*). The reading-dependence is mostly a level (how
        good the grasp is), which the probability takes from φ(ε; z). A recalibrated model
        maps the probabilities (module docstring); the threshold applies to the mapped one.
        """
        z = np.asarray(z, dtype=float)
        if self._conditioned:
            mass = self.sensing.posterior(z)
            k = int(np.argmax(self.convolve(mass)))
            raw = self.convolve(mass, self.phi_grid_for(z))
        else:
            raw = self._raw_probabilities(z)
            k = int(np.argmax(raw))
        prob = self._calibrated(raw).ravel()
        best = float(prob[k])
        return ActionChoice(
            p=self.grid_p[k].copy(),
            probability=best,
            grid_p=self.grid_p,
            grid_prob=prob,
            abort=best < self.abort_threshold,
            raw_probability=float(raw.ravel()[k]),
        )
