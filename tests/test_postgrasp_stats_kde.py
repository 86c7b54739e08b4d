"""The prior P(x): Botev's diffusion bandwidth against the known AMISE optimum, and the wrap."""

from __future__ import annotations

import math

import numpy as np
import pytest

from manipcli.postgrasp.kde import BotevKDE, botev_bandwidth_2d
from manipcli.postgrasp.state import canonical

N = 3000
SIGMA = np.array([0.004, 0.25])  # m, rad: the scale of a marker cluster in the hand


def amise_optimal(sigma: np.ndarray, n: int) -> np.ndarray:
    """For N(0, diag σ²) in 2-D the AMISE-optimal diagonal Gaussian bandwidth is σ n^(-1/6).

    (h_j = σ_j (4 / ((d + 2) n))^(1/(d+4)) with d = 2.)
    """
    return sigma * n ** (-1 / 6)


def ratios(make, seeds=range(4)) -> np.ndarray:
    """Estimated / optimal bandwidth per axis for several seeded samples: (len(seeds), 2)."""
    out = []
    for seed in seeds:
        rng = np.random.default_rng(seed)
        X = rng.normal(size=(N, 2)) * SIGMA
        h = make(X)
        out.append(h / amise_optimal(SIGMA, N))
    return np.array(out)


def check(r: np.ndarray) -> None:
    # Botev's estimator is consistent for the AMISE optimum; at n = 3000 single estimates
    # scatter by about ±8 %. A factor √2 (t vs t/2), x and y swapped or a wrong period
    # moves them by 25 % or more.
    geo = np.exp(np.log(r).mean(axis=0))
    assert np.all(np.abs(geo - 1) < 0.08), r
    assert np.all(np.abs(r - 1) < 0.2), r


def test_plane_gaussian_sample_gets_the_amise_optimal_bandwidth():
    check(ratios(lambda X: botev_bandwidth_2d(X)[0]))


def test_anisotropic_sample_keeps_its_axes():
    # θ spread 20x smaller than the period: a port with x and y swapped gives h_r 3x too small
    s = np.array([0.004, 0.05])
    rng = np.random.default_rng(7)
    X = rng.normal(size=(N, 2)) * s
    X[:, 1] = np.mod(X[:, 1] + 0.3 + math.pi / 2, math.pi) - math.pi / 2
    h, _ = botev_bandwidth_2d(X, period=math.pi, lo=-math.pi / 2)
    assert np.all(np.abs(h / amise_optimal(s, N) - 1) < 0.15), h / amise_optimal(s, N)


@pytest.mark.parametrize("centre", [0.2, 1.4])
def test_periodic_theta_across_the_wrap(centre):
    # a cluster straddling θ = ±π/2 (centre 1.4, σ 0.25) is one cluster on the circle
    def fit(X):
        X = X.copy()
        X[:, 1] = np.mod(X[:, 1] + centre + math.pi / 2, math.pi) - math.pi / 2
        return BotevKDE(topology="cylinder").fit(X).bandwidth_

    check(ratios(fit))


@pytest.mark.parametrize("sigma_theta", [0.1, 0.3])
def test_mobius_wrap_negates_r(sigma_theta):
    # One cluster at r = +8 mm around θ = π/2: canonical states that wrapped sit at r = -8 mm
    # near θ = -π/2. Treated as a Möbius strip it is still one Gaussian cluster.
    s = np.array([0.003, sigma_theta])

    def sample(seed):
        rng = np.random.default_rng(seed)
        X = rng.normal(size=(N, 2)) * s + [0.008, math.pi / 2]
        return canonical(X, "mobius")

    for seed in range(3):
        X = sample(seed)
        assert (X[:, 0] < 0).mean() > 0.3  # the wrap really is exercised
        h = BotevKDE(topology="mobius").fit(X).bandwidth_
        assert np.all(np.abs(h / amise_optimal(s, N) - 1) < 0.2), h / amise_optimal(s, N)


def test_density_normalised_and_continuous_across_the_wrap():
    rng = np.random.default_rng(3)
    X = canonical(rng.normal(size=(800, 2)) * [0.004, 0.3] + [0.006, 1.3], "mobius")
    kde = BotevKDE(topology="mobius").fit(X)
    r = np.linspace(-0.04, 0.04, 161)
    t = np.linspace(-math.pi / 2, math.pi / 2, 180, endpoint=False)
    grid = kde.grid_density(r, t)
    mass = grid.sum() * (r[1] - r[0]) * (t[1] - t[0])
    assert abs(mass - 1) < 0.01
    # (r, π/2 - δ) and (-r, -π/2 - δ + π) are neighbours on the strip: same density at δ → 0
    d = 1e-6
    a = kde.density(np.array([[0.005, math.pi / 2 - d], [-0.002, math.pi / 2 - d]]))
    b = kde.density(np.array([[-0.005, -math.pi / 2 + d], [0.002, -math.pi / 2 + d]]))
    np.testing.assert_allclose(a, b, rtol=1e-4)
    assert a[0] > 1.0  # and it is not zero there: the cluster straddles the wrap
    # the grid product equals the pointwise sum
    rr, tt = np.meshgrid(r[::20], t[::30], indexing="ij")
    pts = np.stack([rr.ravel(), tt.ravel()], 1)
    np.testing.assert_allclose(kde.density(pts), grid[::20, ::30].ravel(), rtol=1e-10)


def test_fixed_bandwidth_and_unfitted():
    with pytest.raises(RuntimeError, match="not fitted"):
        BotevKDE().density(np.zeros((1, 2)))
    kde = BotevKDE(topology="plane", bandwidth=(0.01, 0.1)).fit(np.zeros((2, 2)))
    # two points at the origin: the density there is that of one Gaussian kernel
    assert kde.density(np.zeros((1, 2)))[0] == pytest.approx(1 / (2 * math.pi * 0.01 * 0.1))


def test_adaptive_kernels_widen_where_the_sample_is_sparse():
    """A tight cluster and a sparse spread (as the simple hand's states: markers along F3
    and the rest): Abramson's kernels keep Botev's bandwidth in the cluster and widen in
    the spread, the density stays normalised, and held-out states of the spread are far
    more probable than under the fixed kernels that fit the cluster."""
    rng = np.random.default_rng(8)

    def sample(n):
        tight = rng.normal(size=(n // 2, 2)) * [0.0005, 0.01] + [0.0, 0.0]
        wide = rng.normal(size=(n - n // 2, 2)) * [0.01, 0.4] + [0.01, 0.2]
        return canonical(np.concatenate([tight, wide]), "mobius")

    X, Xt = sample(400), sample(400)
    fixed = BotevKDE(topology="mobius").fit(X)
    adaptive = BotevKDE(topology="mobius", adaptive=True).fit(X)
    np.testing.assert_allclose(adaptive.bandwidth_, fixed.bandwidth_)
    lam_tight, lam_wide = adaptive.lambda_[:200], adaptive.lambda_[200:]
    assert np.median(lam_wide) > 3 * np.median(lam_tight)
    assert np.exp(np.mean(np.log(adaptive.lambda_))) == pytest.approx(1.0)
    r = np.linspace(-0.06, 0.06, 241)
    t = np.linspace(-math.pi / 2, math.pi / 2, 360, endpoint=False)
    mass = adaptive.grid_density(r, t).sum() * (r[1] - r[0]) * (t[1] - t[0])
    assert abs(mass - 1) < 0.01
    wide_t = Xt[200:]
    gain = adaptive.score_samples(wide_t).mean() - fixed.score_samples(wide_t).mean()
    assert gain > 0.5
    # and a stored λ reproduces the density (how a saved model is loaded)
    again = BotevKDE(topology="mobius", bandwidth=tuple(adaptive.bandwidth_)).fit(X)
    again.set_lambda(adaptive.lambda_)
    np.testing.assert_allclose(again.density(Xt[:20]), adaptive.density(Xt[:20]), rtol=1e-12)
