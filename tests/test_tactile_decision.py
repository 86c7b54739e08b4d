"""Decision procedures, the reduced observation space and the fast lookahead (no simulator).

Problems are built by ``manipcli.testing_plugins.strategy_context``: a 9×9×5 grid and
synthetic observation tables whose one contact's location is a chosen function of the
offset (of x-y: an informative WRT; constant: an uninformative one).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from pydantic import ValidationError

from manipcli import plugins
from manipcli.tactile.belief import Belief, initial_belief, risk
from manipcli.tactile.decision import GRASP
from manipcli.tactile.lookahead import Lookahead, MapGeometry, SparseBelief
from manipcli.tactile.observation_space import ClusterParams, build, reference_sigmas
from manipcli.testing import check_strategy
from manipcli.testing_plugins import strategy_context

NAMES = ["open-loop", "rrg-goal", "rrg-info", "rrg-info-entropy"]


def strategy(name, **config):
    cls = plugins.plugin_class("strategies", name)
    return cls(cls.Config(**config))


def _const(e):
    return np.zeros_like(e)


def _xy(e):
    return np.stack([e[:, 0], e[:, 1], 0 * e[:, 0]], -1)


def _x(e):
    return np.stack([e[:, 0], 0 * e[:, 0], 0 * e[:, 0]], -1)


def _theta(e):
    return np.stack([0 * e[:, 0], 0 * e[:, 0], 0.1 * e[:, 2]], -1)  # 2 cm per θ cell


def engine(ctx, belief, **kw):
    return Lookahead(belief.grid, ctx.space, ctx.goal_region, ctx.delta, ctx.costs, ctx.goal, **kw)


@pytest.mark.parametrize("name", NAMES)
def test_builtin_strategies_conform(name):
    check_strategy(plugins.plugin_class("strategies", name))


@pytest.mark.parametrize("name", NAMES)
def test_grasp_when_risk_below_delta_and_after_max_actions(name):
    ctx, belief = strategy_context(max_actions=3)
    s = strategy(name)
    sure = initial_belief(belief.grid, belief.origin, (1e-4, 1e-4, 1e-4))
    assert risk(sure, ctx.goal_region) < ctx.delta
    d = s.choose(sure, [], ctx)
    assert d.action == GRASP and d.info["reason"] == "risk"
    d = s.choose(belief, ["info-xy", "goal", "info-none"], ctx)
    assert d.action == GRASP and d.info["reason"] == "max_actions"


def test_open_loop_grasps_at_once():
    ctx, belief = strategy_context()
    assert risk(belief, ctx.goal_region) > ctx.delta
    assert strategy("open-loop").choose(belief, [], ctx).action == GRASP


def test_rrg_goal_picks_the_goal_until_the_risk_is_low():
    ctx, belief = strategy_context(max_actions=5)
    s = strategy("rrg-goal")
    rng = np.random.default_rng(3)
    for n in range(5):
        p = belief.p * rng.uniform(0.5, 1.5, belief.p.shape)  # other diffuse beliefs
        b = belief.with_p(p)
        assert risk(b, ctx.goal_region) >= ctx.delta
        assert s.choose(b, ["info-xy"] * n, ctx).action == ctx.goal


def test_cluster_masses_sum_to_at_most_one_and_kept_mass_exceeds_half():
    ctx, belief = strategy_context()
    la = engine(ctx, belief, max_branches=100)
    root = SparseBelief.from_belief(belief, 0.0)
    for action in la.actions:
        masses = la.cluster_masses(root, action)
        assert masses.min() >= 0 and masses.sum() <= 1 + 1e-9
        kept = sum(w for w, _ in la.branches(root, action))
        assert kept >= min(0.5, masses.sum()) - 1e-12
        # every successor is a normalised belief on the kept cells of its cluster
        for _, child in la.branches(root, action):
            assert abs(child.p.sum() - 1) < 1e-9 and np.isin(child.cells, root.cells).all()


def test_clusters_hold_close_observations_and_rare_ones_are_pruned():
    def corner(e):  # one distinct observation at a single extreme offset
        out = np.zeros_like(e)
        far = (e[:, 0] > 0.035) & (e[:, 1] > 0.035) & (e[:, 2] > 0.35)
        out[far] = (0.2, 0.2, 0.0)
        return out

    ctx, belief = strategy_context({"goal": _xy, "info-rare": corner})
    params = ClusterParams()
    space = ctx.space["goal"]
    points = ctx.tables["goal"].sensor_points.reshape(-1, 3)
    for c, rep in enumerate(space.representative):
        members = np.flatnonzero(space.labels == c)
        assert np.linalg.norm(points[members] - points[rep], axis=1).max() <= params.position_tol
    rare = ctx.space["info-rare"]
    grid = ctx.tables["info-rare"].grid
    far = np.flatnonzero(corner(grid.centres().reshape(-1, 3))[:, 0] > 0)
    assert len(far) == 1 and rare.labels[far[0]] == -1  # < 0.1 % under every level
    assert (rare.labels >= 0).sum() == grid.size - 1
    levels = reference_sigmas((0.02, 0.02, 0.2), grid)
    assert levels[1] == pytest.approx((0.004, 0.004, 0.04)) and len(levels) == 3


def test_fast_risk_matches_the_belief_risk():
    # half-widths off the grid's steps: no cell lies on the box's edge, where rounding
    # would decide (belief.risk compares differences of cell centres, we exact multiples)
    ctx, belief = strategy_context(goal_region=(0.013, 0.022, 0.5))
    rng = np.random.default_rng(7)
    geometry = MapGeometry(belief.grid, belief.grid, ctx.goal_region)
    for _ in range(10):
        p = rng.random(belief.grid.shape) ** 8  # peaked somewhere random
        b = Belief(belief.grid, belief.origin, p / p.sum())
        fast = geometry.risk(SparseBelief.from_belief(b, 0.0))
        assert fast == pytest.approx(risk(b, ctx.goal_region), abs=1e-12)


@pytest.mark.parametrize("order", [0, 2, 12])  # C∞ (one θ cell), C2, C12 (θ wraps)
def test_symmetric_objects(order):
    ctx, belief = strategy_context(goal_region=(0.013, 0.022, 0.1), symmetry_order=order)
    geometry = MapGeometry(belief.grid, belief.grid, ctx.goal_region)
    rng = np.random.default_rng(order)
    for _ in range(5):
        p = rng.random(belief.grid.shape) ** 8
        b = Belief(belief.grid, belief.origin, p / p.sum())
        fast = geometry.risk(SparseBelief.from_belief(b, 0.0))
        assert fast == pytest.approx(risk(b, ctx.goal_region), abs=1e-12)
    d = strategy("rrg-info", depth=2).choose(belief, [], ctx)
    assert d.action in ctx.wrts and all(math.isfinite(v) for v in d.info["values"].values())
    if order == 0:  # one θ cell: the goal's θ-coded contact is always the same
        assert d.action == "info-xy"


def test_rrg_info_picks_the_informative_wrt():
    locations = {"goal": _const, "info-none": _const, "info-xy": _xy}
    ctx, belief = strategy_context(locations, sigma=(0.02, 0.02, 1e-4))
    prior = risk(belief, ctx.goal_region)
    for depth in (1, 2):
        d = strategy("rrg-info", depth=depth).choose(belief, [], ctx)
        assert d.action == "info-xy", d.info
        assert d.info["values"]["info-xy"] < d.info["values"]["info-none"]
    la = engine(ctx, belief)
    assert la.expected_leaf(belief, "info-xy") < prior - 0.1
    assert la.expected_leaf(belief, "info-none") == pytest.approx(prior, abs=2e-3)


def test_entropy_variant_prefers_the_entropy_reducing_wrt():
    # θ does not matter to the goal (tolerance ±π): only entropy sees what info-t tells
    locations = {"goal": _const, "info-none": _const, "info-t": _theta}
    ctx, belief = strategy_context(locations, sigma=(0.02, 0.02, 0.3), goal_region=(0.01, 0.01, 4))
    d = strategy("rrg-info-entropy").choose(belief, [], ctx)
    assert d.action == "info-t", d.info
    la = engine(ctx, belief)
    assert la.expected_leaf(belief, "info-t", "entropy") < belief.entropy() - 0.5


def test_rrg_info_does_not_run_again_a_wrt_that_changed_nothing_at_this_map():
    # info-xy is the lookahead's choice; run, it left the belief as it was (an action that
    # passed beside the object): at the same MAP it is not chosen again, the next best is
    locations = {"goal": _const, "info-none": _const, "info-xy": _xy}
    ctx, belief = strategy_context(locations, sigma=(0.02, 0.02, 1e-4))
    s = strategy("rrg-info")
    first = s.choose(belief, [], ctx)
    assert first.action == "info-xy" and first.info["stale"] == []
    again = s.choose(belief, ["info-xy"], ctx)
    assert again.action != "info-xy" and again.info["stale"] == ["info-xy"]
    assert again.info["values"] == first.info["values"]  # the lookahead still rates it best
    # a belief that moved clears it
    moved = belief.with_p(np.roll(belief.p, 2, axis=0))
    assert s.choose(moved, ["info-xy", again.action], ctx).action == "info-xy"
    # and a new episode (no history) starts with nothing stale
    assert s.choose(belief, [], ctx).action == "info-xy"


def test_decisions_are_deterministic():
    decisions = []
    for _ in range(2):
        ctx, belief = strategy_context()
        d = strategy("rrg-info", depth=2).choose(belief, [], ctx)
        decisions.append((d.action, d.value, d.info))
    assert decisions[0] == decisions[1]


def test_space_is_built_from_the_first_belief_when_the_context_has_none():
    ctx, belief = strategy_context()
    d0 = strategy("rrg-info").choose(belief, [], ctx)
    ctx, belief = strategy_context()
    ctx.space = {}
    d1 = strategy("rrg-info").choose(belief, [], ctx)
    assert "space" in ctx.cache and (d1.action, d1.value) == (d0.action, d0.value)


def test_reorientation_moves_mass_by_its_modes():
    ctx, belief = strategy_context({"goal": _xy, "reorient": _const})
    ctx.wrts["reorient"] = type(ctx.wrts["goal"])(
        name="reorient",
        kind="reorient",
        T_world_home=np.eye(4),
        waypoints=np.eye(4)[None],
        preshape={},
        rotate=0.4,
    )
    la = engine(ctx, belief, kinds={"reorient": "reorient"}, rotate={"reorient": 0.4})
    sure = SparseBelief.from_belief(initial_belief(belief.grid, belief.origin, (1e-4,) * 3))
    ((w, child),) = la.branches(sure, "reorient")
    # failed (stays, θ index -2 after recentring by 0.4 rad), exact (stays), in between
    ks = child.cells % belief.grid.n[2]
    mass = {int(k): float(child.p[ks == k].sum()) for k in np.unique(ks)}
    assert mass == pytest.approx({0: 0.2, 1: 0.2, 2: 0.6})
    assert w == pytest.approx(1.0)


def test_config_rejects_bad_depths():
    cls = plugins.plugin_class("strategies", "rrg-info")
    with pytest.raises(ValidationError):
        cls.Config(depth=0)
    assert plugins.plugin_class("strategies", "rrg-info-entropy").Config().leaf == "entropy"
    assert math.isfinite(strategy("rrg-info").config.cell_tol)


def test_bound_pruning_gives_the_exhaustive_values():
    locations = {"goal": _theta, "info-xy": _xy, "info-none": _const, "info-x": _x}
    ctx, belief = strategy_context(locations)
    pruned = engine(ctx, belief)
    full = engine(ctx, belief)
    value, q_value = full.value, full.q_value
    full.value = lambda sb, d, leaf, bound=np.inf: value(sb, d, leaf, np.inf)
    full.q_value = lambda sb, a, d, leaf, bound=np.inf: q_value(sb, a, d, leaf, np.inf)
    nodes = []
    for depth in (2, 3):
        pruned.nodes = full.nodes = 0
        got, want = pruned.evaluate(belief, depth), full.evaluate(belief, depth)
        assert got == pytest.approx(want, rel=1e-12)
        nodes.append((pruned.nodes, full.nodes))
    assert nodes[-1][0] < nodes[-1][1]  # and it did prune


def test_the_update_s_sensor_sigma_sets_how_sharp_the_clusters_are():
    from manipcli.tactile.likelihood import ObservationParams

    ctx, belief = strategy_context({"goal": _xy})
    wide = ObservationParams(sigma_position={"fingertip": 0.02, "pad": 0.02})
    blunt = build(ctx.tables, belief, sigma=(0.02, 0.02, 0.2), observation=wide)["goal"]
    sharp = ctx.space["goal"]
    assert (blunt.labels == sharp.labels).all()  # the same clusters, less certain
    assert blunt.top_prob[:, 0].mean() < sharp.top_prob[:, 0].mean() - 0.1
    assert (blunt.top_prob.sum(axis=1) <= 1 + 1e-6).all()


def test_the_space_kept_on_disk_is_the_one_built_and_follows_its_inputs(tmp_path):
    from manipcli.tactile.observation_space import cached_build

    ctx, belief = strategy_context({"goal": _xy, "info": _x})
    sigma = (0.02, 0.02, 0.2)
    built = build(ctx.tables, belief, sigma=sigma)
    first = cached_build(tmp_path, ctx.tables, belief, sigma=sigma)
    (kept,) = tmp_path.glob("space-*.npz")
    again = cached_build(tmp_path, ctx.tables, belief, sigma=sigma)  # read from the file
    for space in (first, again):
        assert sorted(space) == sorted(built)
        for name, b in built.items():
            r = space[name]
            for a in ("labels", "group", "representative", "top_cluster", "top_prob"):
                assert np.array_equal(getattr(r, a), getattr(b, a)) and r.info == b.info
            assert r.grid == b.grid and r.n_groups == b.n_groups
    # another initial uncertainty is another space, in another file
    other = cached_build(tmp_path, ctx.tables, belief, sigma=(0.01, 0.01, 0.1))
    assert len(list(tmp_path.glob("space-*.npz"))) == 2
    assert not np.array_equal(other["goal"].top_prob, built["goal"].top_prob) or (
        other["goal"].info != built["goal"].info
    )
    # a file that does not hold what its name says is rebuilt, not trusted
    kept.write_bytes(b"not a space")
    assert np.array_equal(
        cached_build(tmp_path, ctx.tables, belief, sigma=sigma)["goal"].labels, built["goal"].labels
    )


@pytest.mark.parametrize("order", [0, 1, 2])
def test_fast_risk_matches_the_belief_risk_for_a_measured_set_of_errors(order):
    import dataclasses

    from manipcli.grasps.database import ErrorSet

    ctx, belief = strategy_context(goal_region=(0.013, 0.022, 0.5), symmetry_order=order)
    # a sheared set (sideways error plus yaw times a lever), no product of axes
    xs, ys = np.linspace(-0.03, 0.03, 13), np.linspace(-0.02, 0.02, 9)
    ts = np.linspace(-0.6, 0.6, 7) if order else np.zeros(1)
    X, Y, T = np.meshgrid(xs, ys, ts, indexing="ij")
    ok = np.abs(Y + 0.04 * T) < 0.012
    region = dataclasses.replace(ctx.goal_region, tolerated=ErrorSet(xs, ys, ts, ok))
    geometry = MapGeometry(belief.grid, belief.grid, region)
    rng = np.random.default_rng(11)
    box = MapGeometry(belief.grid, belief.grid, ctx.goal_region)
    differs = 0
    for _ in range(10):
        p = rng.random(belief.grid.shape) ** 8
        b = Belief(belief.grid, belief.origin, p / p.sum())
        fast = geometry.risk(SparseBelief.from_belief(b, 0.0))
        assert fast == pytest.approx(risk(b, region), abs=1e-12)
        # the set is what is used: the box alone gives other risks
        differs += abs(fast - box.risk(SparseBelief.from_belief(b, 0.0))) > 1e-6
    assert differs >= 5
