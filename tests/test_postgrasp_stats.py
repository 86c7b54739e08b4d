"""Post-grasp statistics: GP likelihood, posterior coverage, φ(ε), Eq. 6, model files, calibration.

Synthetic data come from a known generative model (manipcli.postgrasp.synthetic) so the
fitted models can be judged against the truth.
"""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from manipcli.errors import BadInput
from manipcli.postgrasp import calibration as cal
from manipcli.postgrasp import synthetic as syn
from manipcli.postgrasp.action import ActionPredictor
from manipcli.postgrasp.gp import fit_gp
from manipcli.postgrasp.io import load_sensing, load_task, save_sensing, save_task
from manipcli.postgrasp.sensing import SensingModel, evaluate
from manipcli.postgrasp.state import canonical, difference, features
from manipcli.postgrasp.task_model import TaskModel


@pytest.fixture(scope="module")
def sensing():
    """A sensing model fitted on 600 synthetic grasps, and 300 fresh test grasps."""
    rng = np.random.default_rng(11)
    X = syn.sample_states(600, rng)
    Z = syn.sample_readings(X, rng)
    Xt = syn.sample_states(300, rng)
    Zt = syn.sample_readings(Xt, rng)
    model = SensingModel(grid=(61, 60), random_state=1).fit(X, Z)
    return model, Xt, Zt


@pytest.fixture(scope="module")
def task():
    rng = np.random.default_rng(12)
    recs = syn.task_records(700, rng)
    eps = np.array([r["eps"] for r in recs])
    y = np.array([r["success"] for r in recs])
    return TaskModel(n_optimise=300, random_state=2).fit(eps, y), eps, y


# -- state space ----------------------------------------------------------------------------


def test_mobius_identification():
    x = np.array([[0.01, 1.5], [0.004, -1.2]])
    other = x + [0.0, math.pi]
    other[:, 0] *= -1  # (r, θ) ≡ (-r, θ + π)
    np.testing.assert_allclose(canonical(other), canonical(x), atol=1e-12)
    np.testing.assert_allclose(features(other), features(x), atol=1e-12)
    # ε across the wrap: p just past +π/2 written canonically is the same ε as written raw
    p_raw = np.array([[0.006, math.pi / 2 + 0.05]])
    xx = np.array([[0.005, math.pi / 2 - 0.05]])
    np.testing.assert_allclose(difference(canonical(p_raw), xx), [[0.001, 0.1]], atol=1e-12)


# -- GP -------------------------------------------------------------------------------------


def test_gp_arrays_predict_like_scikit_learn():
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    rng = np.random.default_rng(0)
    F = rng.normal(size=(120, 3))
    y = np.sin(F[:, 0]) + 0.3 * F[:, 1] ** 2 + 0.1 * rng.normal(size=120)
    gp = fit_gp(F, y, rng, n_optimise=120, max_train=120)
    kernel = ConstantKernel(gp.constant) * RBF(gp.length_scale) + WhiteKernel(gp.noise)
    ref = GaussianProcessRegressor(kernel, optimizer=None)
    S = (F - gp.feat_mean) / gp.feat_scale
    ref.fit(S, (y - gp.y_mean) / gp.y_std)
    Q = rng.normal(size=(50, 3))
    mean, std = gp.predict(Q, return_std=True)
    ref_mean, ref_std = ref.predict((Q - gp.feat_mean) / gp.feat_scale, return_std=True)
    np.testing.assert_allclose(mean, ref_mean * gp.y_std + gp.y_mean, rtol=1e-6, atol=1e-8)
    # sklearn's std includes the white noise; ours is the latent function's
    np.testing.assert_allclose(std**2, (ref_std**2 - gp.noise) * gp.y_std**2, rtol=1e-5, atol=1e-8)
    # and it learned the function, not the noise
    assert np.sqrt(np.mean((mean - (np.sin(Q[:, 0]) + 0.3 * Q[:, 1] ** 2)) ** 2)) < 0.2


# -- sensing ---------------------------------------------------------------------------------


def test_likelihood_recovers_the_generative_model(sensing):
    model, Xt, Zt = sensing
    mu, var = model.likelihood_params(Xt)
    true_mu, true_sd = syn.sensor_mean(Xt), syn.sensor_std(Xt)
    # μ within a fifth of the noise, σ within 20% for most states
    assert np.sqrt(np.mean((mu - true_mu) ** 2)) < 0.2 * true_sd.mean()
    ratio = np.sqrt(var) / true_sd
    assert 0.85 < np.median(ratio) < 1.15
    assert np.mean(np.abs(ratio - 1) < 0.3) > 0.8
    true_ll = -0.5 * (((Zt - true_mu) / true_sd) ** 2 + np.log(2 * np.pi * true_sd**2)).sum(1)
    assert model.log_likelihood(Zt, Xt).mean() > true_ll.mean() - 0.4


def test_posterior_covers_the_true_state_as_often_as_it_claims(sensing):
    model, Xt, Zt = sensing
    ev = evaluate(model, Xt, Zt)
    # 300 test grasps: binomial sd 0.029 at 0.5 and 0.017 at 0.9
    assert 0.40 <= ev["coverage50"] <= 0.60, ev
    assert 0.83 <= ev["coverage90"] <= 0.96, ev
    assert ev["cells50"] >= 6  # the region is resolved by the grid, so this is not luck
    # and the posterior is informative: the MAP lands near the truth
    assert ev["map_error_r"] < 0.003 and ev["map_error_theta"] < 0.15
    # a posterior grid is a distribution
    post = model.posterior(Zt[0])
    assert post.shape == (61, 60) and abs(post.sum() - 1) < 1e-9 and post.min() >= 0


def test_model_folder_round_trip_and_validation(sensing, task, tmp_path):
    model, Xt, Zt = sensing
    path = save_sensing(model, tmp_path / "sensing", input_hash="abc", info={"note": 1})
    meta = json.loads((path / "model.json").read_text())
    assert meta["schema_version"] == 1 and meta["kind"] == "sensing"
    assert meta["input_hash"] == "abc" and meta["hyperparameters"]["grid"] == [61, 60]
    loaded, _ = load_sensing(path)
    np.testing.assert_allclose(loaded.posterior(Zt[3]), model.posterior(Zt[3]), rtol=1e-12)
    np.testing.assert_allclose(
        loaded.log_likelihood(Zt, Xt), model.log_likelihood(Zt, Xt), rtol=1e-12
    )
    # a task folder is not a sensing model, and arrays that changed are refused
    tpath = save_task(task[0], tmp_path / "task", input_hash="def")
    with pytest.raises(BadInput, match="kind 'task'"):
        load_sensing(tpath)
    t2, _ = load_task(tpath)
    g = task[0].box_grid()
    np.testing.assert_allclose(t2.predict(g), task[0].predict(g), rtol=1e-12)
    (path / "arrays.npz").write_bytes((tpath / "arrays.npz").read_bytes())
    with pytest.raises(BadInput, match="does not match"):
        load_sensing(path)
    with pytest.raises(BadInput, match="not a sensing model"):
        load_sensing(tmp_path / "nothing")


# -- task requirements -------------------------------------------------------------------------


def test_phi_recovers_the_task_requirements(task):
    model, eps, y = task
    g = model.box_grid()
    assert np.mean(np.abs(model.predict(g) - syn.task_phi(g))) < 0.06
    assert model.predict(np.array([[0.0, 0.0]]))[0] > 0.75
    # outside the sampled box φ is 0 (the paper's premise for choosing the box)
    assert model.predict(np.array([[0.05, 0.0]]))[0] == 0.0
    curve = model.std_versus_trials(eps, y, [25, 100, 400, 700])
    stds = [c["mean_std"] for c in curve]
    assert all(a > b for a, b in zip(stds, stds[1:], strict=False)), stds
    assert stds[-1] == pytest.approx(model.mean_std_, rel=1e-6)


# -- Eq. 6 -------------------------------------------------------------------------------------


def test_convolution_equals_the_direct_sum_across_the_wrap(sensing, task):
    model, _, _ = sensing
    ap = ActionPredictor(model, task[0])
    rng = np.random.default_rng(5)
    mass = rng.random((61, 60)) ** 8
    mass /= mass.sum()
    fast = ap.convolve(mass)
    # direct Σ_x φ(difference(p, x)) P(x) over every cell x, the data's convention for ε
    nr, nt = mass.shape
    task_model = task[0]
    for i, j in [(30, 0), (10, 59), (55, 2), (0, 30), (40, 57), (5, 3)]:
        p = np.array([[model.r_grid_[i], model.theta_grid_[j]]])
        eps = difference(np.repeat(p, len(ap.grid_p), 0), ap.grid_p)
        on_grid = np.all(
            np.abs(eps)
            <= [ap.half[0] + 0.5, ap.half[1] + 0.5]
            * np.array(
                [model.r_grid_[1] - model.r_grid_[0], model.theta_grid_[1] - model.theta_grid_[0]]
            ),
            axis=1,
        )
        total = np.sum(task_model.predict(eps) * on_grid * mass.ravel())
        assert fast[i, j] == pytest.approx(total, abs=1e-9)
    # the symmetric grid really is symmetric: index n-1-i is -r
    np.testing.assert_allclose(model.r_grid_[::-1], -model.r_grid_, atol=1e-15)


def test_a_certain_posterior_gives_phi_of_the_offset(sensing, task):
    # all mass at x near the θ wrap: P(a_p | z) = φ(p - x) for every p, across the wrap too
    model, _, _ = sensing
    ap = ActionPredictor(model, task[0])
    mass = np.zeros((61, 60))
    ix, jx = 38, 59
    mass[ix, jx] = 1.0
    prob = ap.convolve(mass).ravel()
    x = np.array([[model.r_grid_[ix], model.theta_grid_[jx]]])
    eps = difference(ap.grid_p, np.repeat(x, len(ap.grid_p), 0))
    np.testing.assert_allclose(prob, task[0].predict(eps), atol=1e-9)
    assert prob.max() > 0.7  # the best action is (near) x itself
    best = ap.grid_p[int(np.argmax(prob))]
    assert np.all(np.abs(difference(best[None], x)) <= [0.0025, 0.06])


def test_predicted_probabilities_match_outcomes(sensing, task):
    ap = ActionPredictor(sensing[0], task[0], abort_threshold=0.5)
    rng = np.random.default_rng(9)
    recs = syn.task_records(300, rng, policy="predicted", predictor=ap)
    p = np.array([r["predicted"] for r in recs])
    y = np.array([r["success"] for r in recs])
    assert abs(p.mean() - y.mean()) < 0.08
    assert cal.expected_calibration_error(p, y, n_bins=5) < 0.12
    choice = ap.predict(syn.sample_readings(syn.sample_states(1, rng), rng)[0])
    assert choice.grid_p.shape == (61 * 60, 2) and choice.grid_prob.shape == (61 * 60,)
    assert choice.probability == choice.grid_prob.max()
    assert choice.abort == (choice.probability < 0.5)


# -- calibration --------------------------------------------------------------------------------


def test_binomial_intervals_known_values():
    lo, hi = cal.wilson_interval(5, 10)
    assert (float(lo), float(hi)) == pytest.approx((0.2366, 0.7634), abs=1e-4)
    lo, hi = cal.clopper_pearson_interval(0, 10)
    assert (float(lo), float(hi)) == pytest.approx((0.0, 0.3085), abs=1e-4)
    lo, hi = cal.clopper_pearson_interval(10, 10)
    assert (float(lo), float(hi)) == pytest.approx((0.6915, 1.0), abs=1e-4)


def test_ece_and_bins_tell_calibrated_from_overconfident():
    rng = np.random.default_rng(1)
    q = rng.random(20000)
    y = rng.random(20000) < q
    assert cal.expected_calibration_error(q, y) < 0.02
    over = np.clip(0.5 + 1.6 * (q - 0.5), 0, 1)  # pushed away from 0.5
    assert cal.expected_calibration_error(over, y) > 0.07  # E|over - q| ≈ 0.09
    b = cal.calibration_bins(q, y, 10)
    assert b["count"].sum() == 20000
    inside = (b["lo"] <= b["predicted"]) & (b["predicted"] <= b["hi"])
    assert inside.mean() >= 0.8  # 95% intervals cover the truth in most bins


def test_threshold_curve_by_hand():
    p = [0.9, 0.2, 0.6, 0.6, 0.1]
    y = [1, 0, 1, 0, 0]
    c = cal.threshold_curve(p, y)
    np.testing.assert_allclose(c["threshold"], [0.1, 0.2, 0.6, 0.9])
    np.testing.assert_allclose(c["kept"], [1.0, 0.8, 0.6, 0.2])
    np.testing.assert_allclose(c["success_rate"], [0.4, 0.5, 2 / 3, 1.0])
    np.testing.assert_allclose(c["recall"], [1.0, 1.0, 1.0, 0.5])
    s = cal.summary(p, y, n_bins=2)
    assert s["ece"] == pytest.approx((2 * 0.15 + 3 * abs(2 / 3 - 0.7)) / 5)
    json.dumps(s, allow_nan=False)


def test_cylinder_convolution_wraps_without_mirroring(task):
    # on a cylinder (r, θ) ≡ (r, θ + π): a certain x next to the wrap is reached unmirrored
    from types import SimpleNamespace

    r = np.linspace(-0.02, 0.02, 41)
    t = -math.pi / 2 + np.arange(40) * math.pi / 40
    fake = SimpleNamespace(r_grid_=r, theta_grid_=t, topology="cylinder")
    ap = ActionPredictor(fake, task[0])
    mass = np.zeros((41, 40))
    mass[30, 39] = 1.0
    prob = ap.convolve(mass)
    x = np.array([[r[30], t[39]]])
    eps = difference(ap.grid_p, np.repeat(x, len(ap.grid_p), 0), "cylinder")
    np.testing.assert_allclose(prob.ravel(), task[0].predict(eps), atol=1e-9)
    assert prob[30, 0] > 0.5  # one θ step across the wrap, same r


def test_grid_option_parsing():
    from manipcli.cli.fit_sensing import parse_grid

    assert parse_grid("61x60") == (61, 60)
    assert parse_grid("61×60") == (61, 60)
    for bad in ("61", "61x", "3x60", "axb", "61x60x2"):
        with pytest.raises(BadInput, match="--grid"):
            parse_grid(bad)


def test_fits_are_deterministic_given_the_seed():
    rng = np.random.default_rng(4)
    X = syn.sample_states(120, rng)
    Z = syn.sample_readings(X, rng)
    a = SensingModel(grid=(21, 20), n_optimise=60, random_state=3).fit(X, Z).to_arrays()
    b = SensingModel(grid=(21, 20), n_optimise=60, random_state=3).fit(X, Z).to_arrays()
    assert a.keys() == b.keys()
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)


def test_heavy_tailed_readings_get_a_student_t_that_covers_as_claimed():
    """Readings whose noise has heavy tails (t with 3 degrees of freedom, σ(x) as in the
    synthetic model): the Gaussian likelihood of the paper misplaces its regions, the
    fitted Student-t finds the tails (ν small) and covers the true state as it claims."""
    rng = np.random.default_rng(17)

    def readings(X):
        noise = rng.standard_t(3, size=(len(X), 3)) / np.sqrt(3.0)  # unit variance
        return syn.sensor_mean(X) + syn.sensor_std(X) * noise

    X = syn.sample_states(600, rng)
    Z = readings(X)
    Xt = syn.sample_states(400, rng)
    Zt = readings(Xt)
    t = SensingModel(grid=(61, 60), random_state=1).fit(X, Z)
    assert t.likelihood == "student-t" and t.nu_ < 8, t.nu_
    ev = evaluate(t, Xt, Zt)
    # 400 test grasps: binomial sd 0.025 at 0.5 and 0.015 at 0.9
    assert 0.42 <= ev["coverage50"] <= 0.58 and 0.85 <= ev["coverage90"] <= 0.95, ev
    gauss = SensingModel(grid=(61, 60), likelihood="gaussian", random_state=1).fit(X, Z)
    assert np.isinf(gauss.nu_) and np.array_equal(gauss.shape_, np.eye(3))
    # the heavy-tailed model explains held-out readings better than the Gaussian
    assert t.log_likelihood(Zt, Xt).mean() > gauss.log_likelihood(Zt, Xt).mean() + 0.05


# -- φ conditioned on the readings ---------------------------------------------------------------


@pytest.fixture(scope="module")
def hidden_task():
    """Perturbed trials whose success depends on a grasp quality only the readings reveal,
    and φ fitted with and without the readings."""
    rng = np.random.default_rng(21)
    recs = syn.task_records(700, rng, hidden=True)
    eps = np.array([r["eps"] for r in recs])
    y = np.array([r["success"] for r in recs])
    z = np.array([r["z"] for r in recs])
    plain = TaskModel(n_optimise=300, random_state=3).fit(eps, y)
    cond = TaskModel(n_optimise=300, condition="readings", random_state=3).fit(eps, y, z)
    return plain, cond


def test_conditioned_phi_grid_matches_predict_and_the_direct_sum(sensing, hidden_task):
    model, _, Zt = sensing
    cond = hidden_task[1]
    ap = ActionPredictor(model, cond)
    z = Zt[0]
    grid = ap.phi_grid_for(z)
    direct = cond.predict(ap.eps_grid.reshape(-1, 2), z).reshape(grid.shape)
    np.testing.assert_allclose(grid, direct, atol=1e-12)
    # φ(ε; z) really depends on z: two grasps' grids differ
    assert np.abs(ap.phi_grid_for(Zt[1]) - grid).max() > 0.05
    # P(a_p | z) = Σ_x P(x|z) φ(p - x; z), across the wrap too
    prob = ap.action_probabilities(z)
    mass = model.posterior(z).ravel()
    dr = model.r_grid_[1] - model.r_grid_[0]
    dt = model.theta_grid_[1] - model.theta_grid_[0]
    for i, j in [(30, 0), (10, 59), (40, 57), (31, 30)]:
        p = np.array([[model.r_grid_[i], model.theta_grid_[j]]])
        eps = difference(np.repeat(p, len(ap.grid_p), 0), ap.grid_p)
        on_grid = np.all(np.abs(eps) <= [(ap.half[0] + 0.5) * dr, (ap.half[1] + 0.5) * dt], axis=1)
        total = np.sum(cond.predict(eps, z) * on_grid * mass)
        assert prob[i, j] == pytest.approx(total, abs=1e-9)


def test_phi_conditioned_on_the_readings_tells_good_grasps_from_bad(sensing, hidden_task):
    # The paper's φ(ε) averages the grasp quality out: every grasp gets about the same
    # prediction, right on average, useless for choosing which grasps to abort. φ(ε; z)
    # learns from the same perturbed trials what the readings say about the quality, and
    # its predictions for the best action stay calibrated.
    out = {}
    for name, task_model in zip(("plain", "readings"), hidden_task, strict=True):
        ap = ActionPredictor(sensing[0], task_model)
        rng = np.random.default_rng(23)
        recs = syn.task_records(400, rng, policy="predicted", predictor=ap, hidden=True)
        p = np.array([r["predicted"] for r in recs])
        y = np.array([r["success"] for r in recs])
        order = np.argsort(p, kind="stable")
        top, bottom = order[len(p) // 2 :], order[: len(p) // 2]
        out[name] = {
            "ece": cal.expected_calibration_error(p, y, n_bins=5),
            "brier": float(np.mean((p - y) ** 2)),
            "gap": float(y[top].mean() - y[bottom].mean()),
            "bias": float(p.mean() - y.mean()),
        }
    ours = out["readings"]
    assert ours["ece"] < 0.1 and abs(ours["bias"]) < 0.07
    assert ours["brier"] < 0.75 * out["plain"]["brier"]
    assert ours["gap"] > 0.3 > out["plain"]["gap"]


def test_conditioned_task_model_round_trip_and_bad_input(hidden_task, tmp_path):
    cond = hidden_task[1]
    save_task(cond, tmp_path / "t", input_hash="0" * 64)
    back, meta = load_task(tmp_path / "t")
    assert back.conditioned and meta["hyperparameters"]["condition"] == "readings"
    eps = np.array([[0.0, 0.0], [0.004, -0.1]])
    z = np.array([[0.7, 0.5, 0.6], [0.9, 0.4, 0.3]])
    np.testing.assert_allclose(back.predict(eps, z), cond.predict(eps, z), atol=1e-12)
    assert back.phi_at_zero() == pytest.approx(cond.phi_at_zero(), abs=1e-12)
    with pytest.raises(ValueError, match="pass z"):
        cond.predict(eps)
    with pytest.raises(ValueError, match="needs z"):
        TaskModel(condition="readings").fit(np.zeros((10, 2)), np.ones(10))


def test_conditioned_predictor_chooses_by_pooled_phi_and_scores_with_phi_of_readings(
    sensing, hidden_task
):
    model, _, Zt = sensing
    cond = hidden_task[1]
    assert cond.conditioned and cond.loo_loglik_[1] > cond.loo_loglik_[0]
    ap = ActionPredictor(model, cond)
    pooled = ActionPredictor(model, hidden_task[0])  # φ(ε) alone, the same trials and seed
    np.testing.assert_allclose(ap.phi_grid, pooled.phi_grid, atol=1e-12)
    for z in Zt[:5]:
        choice = ap.predict(z)
        k = int(np.argmax(pooled.action_probabilities(z)))
        np.testing.assert_allclose(choice.p, ap.grid_p[k])
        assert choice.probability == pytest.approx(ap.action_probabilities(z).ravel()[k])
        np.testing.assert_allclose(choice.grid_prob, ap.action_probabilities(z).ravel())


# -- ε axes turned to a band of success -----------------------------------------------------------


@pytest.fixture(scope="module")
def band_task():
    """Perturbed trials succeeding along a narrow band across ε's axes (drop's shape), and
    φ fitted on the paper's axes and with the axes left to the fit, with and without the
    readings."""
    rng = np.random.default_rng(31)
    recs = syn.task_records(600, rng, perturb=(0.02, 0.5), hidden=True, band=True)
    eps = np.array([r["eps"] for r in recs])
    y = np.array([r["success"] for r in recs])
    z = np.array([r["z"] for r in recs])
    kw = {"n_optimise": 250, "random_state": 4}
    paper = TaskModel(axes="paper", **kw).fit(eps, y)
    auto = TaskModel(**kw).fit(eps, y)
    cond = TaskModel(condition="readings", **kw).fit(eps, y, z)
    return paper, auto, cond, float(syn.grasp_quality(z).mean())


def test_turned_axes_fit_a_band_across_the_paper_axes(band_task):
    paper, auto, _, quality = band_task
    np.testing.assert_array_equal(paper.eps_basis_, np.eye(2))
    # the fit turned the axes, because that predicted the outcomes better
    assert not np.allclose(auto.eps_basis_, np.diag(np.diag(auto.eps_basis_)))
    assert auto.loo_loglik_[0] > paper.loo_loglik_[0]
    # and it is nearer the true φ, most of all on the band's crest where actions land
    g = auto.box_grid()
    truth = syn.task_phi(g, band=True) * quality  # the pooled φ: the quality averaged
    err_auto = np.abs(auto.predict(g) - truth).mean()
    err_paper = np.abs(paper.predict(g) - truth).mean()
    assert err_auto < 0.8 * err_paper, (err_auto, err_paper)
    crest = np.array([[-syn.BAND_REACH * t, t] for t in (-0.3, 0.0, 0.3)])
    assert np.all(auto.predict(crest) > paper.predict(crest))


def test_turned_axes_round_trip_and_drive_the_predictor(sensing, band_task, tmp_path):
    model, _, Zt = sensing
    cond = band_task[2]
    assert not np.allclose(cond.eps_basis_, np.eye(2)) and cond.conditioned
    save_task(cond, tmp_path / "t", input_hash="0" * 64)
    back, _ = load_task(tmp_path / "t")
    np.testing.assert_array_equal(back.eps_basis_, cond.eps_basis_)
    eps = np.array([[0.0, 0.0], [-0.012, 0.3]])
    np.testing.assert_allclose(back.predict(eps, Zt[0]), cond.predict(eps, Zt[0]), atol=1e-12)
    np.testing.assert_allclose(back.predict_pooled(eps), cond.predict_pooled(eps), atol=1e-12)
    # the predictor's factorised kernel applies the same turn as predict
    ap = ActionPredictor(model, back)
    grid = ap.phi_grid_for(Zt[1])
    direct = back.predict(ap.eps_grid.reshape(-1, 2), Zt[1]).reshape(grid.shape)
    np.testing.assert_allclose(grid, direct, atol=1e-12)
    pooled = back.predict_pooled(ap.eps_grid.reshape(-1, 2)).reshape(grid.shape)
    np.testing.assert_allclose(ap.phi_grid, pooled, atol=1e-12)
