"""The belief state, its update (Eq. 1) and the goal risk, without a simulator.

Observation tables and observations are stand-ins with the contract's attributes
(docs: api-tactile), so these tests do not depend on the precompute or the simulator.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest
import trimesh

from manipcli.grasps.database import GoalRegion
from manipcli.objects.sdf import compute_sdf
from manipcli.tactile.belief import (
    LOW_UNCERTAINTY,
    Belief,
    BeliefParams,
    concentration,
    initial_belief,
    regrid,
    risk,
    update,
)
from manipcli.tactile.grid import HIGH_UNCERTAINTY, GridSpec, compose, planar_from_T, relative
from manipcli.tactile.likelihood import (
    PAD_POINTS_MAX,
    ObservationParams,
    log_likelihood,
    pad_points,
    sdf_sampler,
)
from manipcli.tactile.transition import (
    TransitionParams,
    bump,
    bump_grid,
    push,
    transition,
)
from manipcli.transforms import T_planar, inv

BOX = (0.10, 0.06, 0.04)  # x, y, z extents (m); C2 about z
INFO = SimpleNamespace(name="info-0", kind="info", rotate=0.0)


@pytest.fixture(scope="module")
def box_sdf():
    mesh = trimesh.creation.box(BOX)
    mesh.apply_translation((0.0, 0.0, BOX[2] / 2))  # object frame origin on the table
    return compute_sdf(mesh, resolution=0.004, padding=0.03)


def make_table(grid: GridSpec, k: int = 5, fingers: int = 3) -> SimpleNamespace:
    """An uninformative table: no depth anywhere."""
    return SimpleNamespace(
        wrt="info-0",
        grid=grid,
        path_u=np.linspace(0.0, 2.0, k),
        depth_profile=np.zeros((*grid.shape, k), np.float32),
        finger_depth=np.zeros((*grid.shape, fingers), np.float32),
        first_contact_u=np.full(grid.shape, np.inf, np.float32),  # never stops
    )


def reading(T_world_obj, point_obj, normal_obj, kind="fingertip", sensor="f1_tip"):
    R = T_world_obj[:3, :3]
    return SimpleNamespace(
        sensor=sensor,
        kind=kind,
        position=R @ np.asarray(point_obj, float) + T_world_obj[:3, 3],
        normal=R @ np.asarray(normal_obj, float),
    )


def observation(T_est, contacts=(), arm_contact=False, stop_u=2.0):
    return SimpleNamespace(
        wrt="info-0",
        T_world_obj_est=T_est,
        stop_u=stop_u,
        arm_contact=arm_contact,
        T_world_hand=np.eye(4),
        joints=np.zeros(7),
        contacts=tuple(contacts),
    )


def face_readings(T_world_true):
    """Fingertip readings on the +x face (two, apart in y) and the +y face, a pad on +y."""
    hx, hy, hz = (e / 2 for e in BOX)
    return [
        reading(T_world_true, (hx, 0.015, hz), (1, 0, 0)),
        reading(T_world_true, (hx, -0.015, hz), (1, 0, 0)),
        reading(T_world_true, (0.01, hy, hz), (0, 1, 0)),
        # a pad's normal points out of the pad, into the face it touches
        reading(T_world_true, (-0.02, hy, 0.01), (0, -1, 0), kind="pad", sensor="palm"),
    ]


# ------------------------------------------------------------------------------------
# grid


def test_grid_from_uncertainty_spans_three_sigma_and_clips_theta_to_the_period():
    g = GridSpec.from_uncertainty((0.01, 0.02, math.radians(3)), symmetry_order=1)
    assert g.n == (31, 31, 25)
    assert g.axis(0)[-1] == pytest.approx(0.03) and g.axis(1)[0] == pytest.approx(-0.06)
    assert g.axis(2)[-1] == pytest.approx(math.radians(9))
    assert not g.theta_wraps
    # C2 at 30°: ±90° would exceed the period π, so the θ cells tile it and wrap
    g2 = GridSpec.from_uncertainty((0.05, 0.05, math.radians(30)), symmetry_order=2)
    assert g2.step[2] == pytest.approx(math.pi / 25) and g2.theta_wraps
    # C∞: one θ cell, θ ignored
    ginf = GridSpec.from_uncertainty(LOW_UNCERTAINTY, symmetry_order=0)
    assert ginf.n[2] == 1 and ginf.theta_period == 0
    idx, inside = ginf.nearest_index(np.array([0.0, 0.0, 2.0]))
    assert idx[2] == 0 and inside


def test_the_configured_grid_is_the_high_uncertainty_grid():
    # precompute-wrt builds its grid from tactile.extent, simulate-tactile from ±3σ of the
    # uncertainty: the same grid must compare (and hash) equal, or every simulate-tactile
    # run recomputes the tables precompute-wrt wrote
    from manipcli.config import TactileConfig

    extent = tuple(TactileConfig().extent)
    for order in (0, 1, 2, 4):
        a = GridSpec.from_extent(extent, symmetry_order=order)
        b = GridSpec.from_uncertainty(HIGH_UNCERTAINTY, symmetry_order=order)
        assert a == b and hash(a) == hash(b)


def test_theta_wraps_with_the_symmetry_period():
    g = GridSpec((3, 3, 10), (0.01, 0.01, math.pi / 10), math.pi)
    # just past +π/2 is just past -π/2: the first cell; 3π/2 past a cell is the cell itself
    idx, inside = g.nearest_index(np.array([[0, 0, math.pi / 2 + 0.2], [0, 0, 0.0]]))
    assert inside.all()
    assert idx[0, 2] == int(np.argmin(np.abs(g.axis(2) - (-math.pi / 2 + 0.2))))
    i_a, _ = g.nearest_index(np.array([0, 0, g.axis(2)[3] + math.pi]))
    assert i_a[2] == 3
    # an interval θ axis clips and says so
    gi = GridSpec((3, 3, 5), (0.01, 0.01, 0.05), 2 * math.pi)
    idx, inside = gi.nearest_index(np.array([0.0, 0.0, 1.0]))
    assert idx[2] == 4 and not inside


def test_planar_compose_and_relative_match_the_transforms():
    rng = np.random.default_rng(0)
    a, b = rng.uniform(-1, 1, (2, 3))
    T = T_planar(*a) @ T_planar(*b)
    c = compose(a, b)
    np.testing.assert_allclose(T_planar(*c), T, atol=1e-12)
    r = relative(a, b)
    np.testing.assert_allclose(T_planar(*r), inv(T_planar(*a)) @ T_planar(*b), atol=1e-12)
    np.testing.assert_allclose(planar_from_T(T_planar(*a)), a, atol=1e-12)


# ------------------------------------------------------------------------------------
# belief


def test_initial_belief_is_a_normalised_discretised_gaussian():
    sigma = LOW_UNCERTAINTY
    g = GridSpec.from_uncertainty(sigma)
    b = initial_belief(g, (0.4, -0.1, 0.2), sigma)
    assert b.p.shape == (31, 31, 25) and b.p.min() >= 0
    assert b.p.sum() == pytest.approx(1.0)
    assert b.map_index() == (15, 15, 12)
    np.testing.assert_allclose(b.map_pose(), (0.4, -0.1, 0.2), atol=1e-12)
    # ±3σ truncation removes ~3 % of the variance per axis
    np.testing.assert_allclose(np.sqrt(b.variances()), sigma, rtol=0.05)
    assert b.marginal_xy().sum() == pytest.approx(1.0)
    # the entropy of a discretised Gaussian ≈ its differential entropy minus log cell volume
    h = 0.5 * np.log((2 * np.pi * np.e) ** 3 * np.prod(np.square(sigma)))
    assert b.entropy() == pytest.approx(h - np.log(np.prod(g.step)), abs=0.1)


def test_initial_belief_on_a_wrapping_axis_is_a_wrapped_gaussian():
    g = GridSpec((3, 3, 12), (0.01, 0.01, math.pi / 12), math.pi)
    b = initial_belief(g, (0, 0, 0), (0.01, 0.01, 10.0))  # σθ ≫ the period: uniform θ
    m = b.p.sum(axis=(0, 1))
    np.testing.assert_allclose(m, m.mean(), rtol=1e-6)


def test_uninformative_observation_changes_nothing():
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.3, 0.2, 0.1), LOW_UNCERTAINTY)
    obs = observation(T_planar(*b.map_pose()))  # no contact, move completed
    out = update(b, INFO, obs, make_table(g), None)
    np.testing.assert_allclose(out.p, b.p, atol=1e-15)
    np.testing.assert_array_equal(out.origin, b.origin)


def test_no_contact_removes_the_poses_the_swept_path_would_have_hit():
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.3, 0.2, 0.1), LOW_UNCERTAINTY)
    table = make_table(g)
    # the path would have hit the object wherever it is more than 1 cm along +x
    hit = g.centres()[..., 0] > 0.01
    table.depth_profile[hit, -1] = 0.02
    out = update(b, INFO, observation(T_planar(*b.map_pose())), table, None)
    assert out.p[hit].sum() < 1e-3 < b.p[hit].sum()
    assert out.p.sum() == pytest.approx(1.0) and out.p.min() >= 0


def test_contact_moves_mass_toward_the_true_pose(box_sdf):
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    origin = np.array([0.5, 0.1, 0.3])
    b = initial_belief(g, origin, LOW_UNCERTAINTY)
    true_offset = np.array([0.012, -0.006, math.radians(3)])
    T_est = T_planar(*origin)
    T_true = T_est @ T_planar(*true_offset)
    obs = observation(T_est, face_readings(T_true), arm_contact=True, stop_u=1.5)
    out = update(b, INFO, obs, make_table(g), box_sdf)
    assert out.p.sum() == pytest.approx(1.0) and out.p.min() >= 0
    true_cell = tuple(g.nearest_index(true_offset)[0])
    assert out.p[true_cell] > 5 * b.p[true_cell]
    # the prior N(0, 1 cm) shrinks the estimate toward 0 by ~1/5 (two readings of σ 5 mm
    # in x, one in y): about 2 mm off, plus rounding to the 2 mm grid
    before = np.linalg.norm((b.map_offset() - true_offset)[:2])
    after = np.linalg.norm((out.map_offset() - true_offset)[:2])
    assert after < 0.0035 and before > 0.013
    assert np.all(out.variances()[:2] < 0.25 * b.variances()[:2])


def test_pad_points_span_the_rectangle_with_its_corners():
    axes = np.array([[0.01, 0.0, 0.0], [0.0, 0.012, 0.019]])
    pts = pad_points(axes, 0.015)
    for corner in ((1, 1), (1, -1), (-1, 1), (-1, -1)):
        assert np.min(np.linalg.norm(pts - np.dot(corner, axes), axis=1)) < 1e-12
    # neighbours along a side at most the spacing apart while the cap allows it
    small = axes / 2
    pts = pad_points(small, 0.015)
    along = sorted({round(float(v), 9) for v in pts @ small[1] / np.dot(small[1], small[1])})
    assert len(along) > 1 and np.max(np.diff(along)) * np.linalg.norm(small[1]) <= 0.015 + 1e-12
    assert len(pad_points(axes * 100, 0.015)) == PAD_POINTS_MAX**2  # bounded


def test_a_pad_touched_at_its_end_is_scored_by_its_rectangle(box_sdf):
    # the pad's far end touches the +y face; its centre is 12 mm off it. Scored at the
    # centre (the paper's model) the reading pulls the box 12 mm towards the centre; by
    # its rectangle the true pose explains it fully
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    hy = BOX[1] / 2
    axes = np.array([[0.01, 0.0, 0.0], [0.0, 0.012, 0.019]])
    normal = np.cross(axes[0], axes[1])
    normal /= np.linalg.norm(normal)
    assert normal[1] < 0  # out of the pad, into the face
    pad = SimpleNamespace(sensor="f2_dist_pad", kind="pad", normal=normal, half_axes=axes,
                          position=np.array([0.0, hy + 0.012, 0.03]))  # fmt: skip
    obs = observation(np.eye(4), [pad], arm_contact=True, stop_u=1.5)
    true_cell = tuple(g.nearest_index(np.zeros(3))[0])
    gap = {}
    for spacing, marginal in ((None, False), (0.015, False), (0.015, True)):
        params = ObservationParams(pad_spacing=spacing, pad_marginal=marginal, prune_nats=np.inf)
        ll = log_likelihood(b, INFO, obs, make_table(g), box_sdf, params)
        gap[spacing, marginal] = float(ll.max() - ll[true_cell])
    assert gap[None, False] > 0.5, gap
    # the best point: the true pose explains it fully; the mean over the pad (the contact
    # anywhere on it, uniformly): less than half as far from the best as at the centre
    assert gap[0.015, False] < 0.05, gap
    assert gap[0.015, True] < 0.5 * gap[None, False], gap


def test_pruned_likelihood_matches_the_full_one(box_sdf):
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), (0.003, 0.003, 0.02))  # a concentrated prior
    T_true = T_planar(0.004, 0.0, 0.0)
    obs = observation(np.eye(4), face_readings(T_true), arm_contact=True, stop_u=1.5)
    pruned = log_likelihood(b, INFO, obs, make_table(g), box_sdf, ObservationParams())
    full = log_likelihood(
        b, INFO, obs, make_table(g), box_sdf, ObservationParams(prune_nats=np.inf)
    )
    assert np.isinf(pruned).any()  # pruning happened
    post = [b.p * np.exp(x - np.max(x)) for x in (pruned, full)]
    post = [q / q.sum() for q in post]
    np.testing.assert_allclose(post[0], post[1], atol=1e-9)


def test_symmetric_object_gives_a_symmetric_belief(box_sdf):
    # a C2 box on a full-turn grid: θ and θ + π must end up equally likely
    g = GridSpec((15, 15, 24), (0.002, 0.002, 2 * math.pi / 24), 2 * math.pi)
    b0 = initial_belief(g, (0.0, 0.0, 0.0), (0.01, 0.01, 100.0))
    T_true = T_planar(0.004, -0.002, 0.1)
    obs = observation(np.eye(4), face_readings(T_true), arm_contact=True, stop_u=1.5)
    out = update(b0, INFO, obs, make_table(g), box_sdf)
    m = out.p.sum(axis=(0, 1))
    assert m.max() > 3 * m.min()  # informative about θ…
    np.testing.assert_allclose(m[:12], m[12:], atol=0.03 * m.max())  # …but not about π
    np.testing.assert_allclose(out.p[..., :12], out.p[..., 12:], atol=0.05 * out.p.max())


def test_fingers_that_closed_freely_rule_out_poses_they_would_have_hit(box_sdf):
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    table = make_table(g)
    hit = g.centres()[..., 1] < 0.0
    table.finger_depth[hit, 2] = 0.03  # finger 2 would hit the object for y < 0
    params = BeliefParams(ObservationParams(sensor_finger={"f1_tip": 0, "f3_tip": 2}))
    free = update(b, INFO, observation(np.eye(4)), table, None, params)
    assert free.p[hit].sum() < 1e-3
    # with a reading from finger 2 the finger did not close freely: no such evidence
    touched = observation(
        np.eye(4), [reading(np.eye(4), (0.05, 0, 0.02), (1, 0, 0), sensor="f3_tip")]
    )
    lik = log_likelihood(b, INFO, touched, table, box_sdf, params.observation)
    ref = log_likelihood(b, INFO, touched, make_table(g), box_sdf, params.observation)
    np.testing.assert_array_equal(lik, ref)


def test_a_free_finger_says_nothing_where_the_cell_itself_stopped_elsewhere():
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    table = make_table(g)
    table.finger_depth[..., 2] = 0.03  # finger 2's sweep would hit the object everywhere
    early = g.centres()[..., 0] < 0.0
    table.first_contact_u[early] = 1.5  # cells with x < 0 stop the hand at u = 1.5
    params = ObservationParams(sensor_finger={"f1_tip": 0, "f3_tip": 2})
    # the hand stopped at u = 1.5 and finger 2 closed freely: only the cells that stop
    # there are ruled out by it; the others' sweep (from their end pose) is not evidence
    stopped = observation(np.eye(4), arm_contact=True, stop_u=1.5)
    lik = log_likelihood(b, INFO, stopped, table, None, params)
    assert np.all(lik[early] < -10.0)
    np.testing.assert_array_equal(lik[~early], 0.0)
    # the hand completed its path: now the cells that complete it are the ones judged
    done = log_likelihood(b, INFO, observation(np.eye(4)), table, None, params)
    assert np.all(done[~early] < -10.0)
    np.testing.assert_array_equal(done[early], 0.0)


def test_a_free_finger_counts_where_the_cell_stops_just_short_of_the_end():
    # the tea cup's goal grasp comes down beside its wall: at the right pose its model
    # stops 0.02 before the path's end (u = 2.0 here), where the hand is all but at its
    # grasp pose, so a grasp that completed and closed on nothing rules those cells out
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    table = make_table(g)
    table.finger_depth[..., 2] = 0.03
    x = g.centres()[..., 0]
    table.first_contact_u[x < 0.0] = 2.0 - 0.02  # just short of the end
    table.first_contact_u[x < -0.01] = 1.5  # far short: the hand stopped elsewhere
    params = ObservationParams(sensor_finger={"f1_tip": 0, "f3_tip": 2})
    done = log_likelihood(b, INFO, observation(np.eye(4)), table, None, params)
    assert np.all(done[x >= -0.01] < -10.0)
    np.testing.assert_array_equal(done[x < -0.01], 0.0)


def test_a_reading_pushed_below_the_base_by_noise_is_scored_against_the_side(box_sdf):
    # a fingertip on the +x face 3 mm above the table, read 4 mm too low (1 mm below the
    # base) and with the face's normal: as read, the nearest face is the base, whose
    # normal points down (90 degrees off); read at the floor it is the +x face
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    obs = observation(np.eye(4), [reading(np.eye(4), (BOX[0] / 2, 0.0, -0.001), (1, 0, 0))])
    table = make_table(g)
    as_read = log_likelihood(b, INFO, obs, table, box_sdf, ObservationParams())
    floored = log_likelihood(b, INFO, obs, table, box_sdf, ObservationParams(floor_z=0.01))
    true = g.nearest_index(np.zeros((1, 3)))[0][0]
    true = tuple(int(v) for v in true)
    assert floored[true] - as_read[true] > 1.0  # the right pose is no longer penalised
    assert floored[true] > -0.5
    # and the reading still locates the face: 1 cm off along x is far less likely
    off = tuple(int(v) for v in g.nearest_index(np.array([[0.01, 0.0, 0.0]]))[0][0])
    assert floored[off] < floored[true] - 1.0


# ------------------------------------------------------------------------------------
# sdf sampling


def test_sdf_sampler_agrees_with_the_field_and_gives_face_normals(box_sdf):
    rng = np.random.default_rng(1)
    pts = rng.uniform(-0.06, 0.06, (500, 3)) + (0, 0, 0.02)
    value, normal = sdf_sampler(box_sdf)(pts)
    np.testing.assert_allclose(value, box_sdf(pts), atol=1e-6)
    # planes: nearest samples of a 1 mm resampling, so within ~1 mm of the field
    plane = sdf_sampler(box_sdf).plane(0.021)
    x, y = rng.uniform(-0.07, 0.07, (2, 300))
    v, nx, ny, nz = plane.lookup(x, y)
    q = np.stack([x, y, np.full_like(x, 0.021)], axis=1)
    np.testing.assert_allclose(v, box_sdf(q), atol=0.0012)
    # outside the +x and +y faces the normal is the face's
    v, nx, ny, nz = plane.lookup(np.array([0.06, 0.0]), np.array([0.0, 0.04]))
    np.testing.assert_allclose(v, [0.01, 0.01], atol=0.001)
    np.testing.assert_allclose(np.stack([nx, ny, nz], 1), [[1, 0, 0], [0, 1, 0]], atol=0.05)
    # the 3-D normals: unit, and along +x beyond the +x face
    np.testing.assert_allclose(np.linalg.norm(normal, axis=1), 1.0, atol=1e-9)
    beyond = (pts[:, 0] > 0.055) & (np.abs(pts[:, 1]) < 0.02) & (np.abs(pts[:, 2] - 0.02) < 0.01)
    assert beyond.any()
    np.testing.assert_allclose(normal[beyond], np.tile([1.0, 0, 0], (beyond.sum(), 1)), atol=0.05)


# ------------------------------------------------------------------------------------
# transition


def concentrated(g: GridSpec, origin, cell=None) -> Belief:
    p = np.zeros(g.shape)
    p[cell or tuple(n // 2 for n in g.n)] = 1.0
    return Belief(g, np.asarray(origin, float), p)


def mean_offset(b: Belief) -> np.ndarray:
    return np.einsum("ijk,ijka->a", b.p, b.grid.centres())


def test_no_contact_transition_is_the_identity():
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0, 0, 0), LOW_UNCERTAINTY)
    assert transition(b, INFO, observation(np.eye(4))) is b


def test_bump_moves_mass_along_the_net_force_and_turns_with_the_torque():
    g = GridSpec((41, 41, 25), (0.002, 0.002, 0.01), 2 * math.pi)
    theta0 = 0.3
    b = concentrated(g, (0.2, 0.1, theta0))
    T_obj = T_planar(*b.origin)
    params = TransitionParams(
        p_bump=1.0, sigma_bump=1e-6, shift_per_force=0.01, turn_per_torque=1.0
    )
    # two pushes on the +x face through the centre line: force -2 x̂ (object frame), no torque
    push_x = [reading(T_obj, (0.05, 0.0, 0.02), (1, 0, 0)) for _ in range(2)]
    out = transition(b, INFO, observation(T_obj, push_x, arm_contact=True), params)
    np.testing.assert_allclose(mean_offset(out), (-0.02, 0.0, 0.0), atol=1e-9)
    assert out.p.sum() == pytest.approx(1.0)
    # a push on the +x face 2 cm off the centre line in +y turns the object counterclockwise
    off = [reading(T_obj, (0.05, 0.02, 0.02), (1, 0, 0))]
    out = transition(b, INFO, observation(T_obj, off, arm_contact=True), params)
    np.testing.assert_allclose(mean_offset(out), (-0.01, 0.0, 0.02), atol=1e-9)


def test_bump_on_the_grid_matches_the_pose_map():
    g = GridSpec((21, 21, 12), (0.003, 0.003, 2 * math.pi / 12), 2 * math.pi)
    rng = np.random.default_rng(3)
    b = Belief(g, np.array([0.1, -0.2, 0.7]), rng.random(g.shape))
    T_obj = T_planar(*b.origin)
    obs = observation(
        T_obj,
        [
            reading(T_obj, (0.05, 0.01, 0.02), (1, 0.3, 0)),
            reading(T_obj, (-0.02, -0.03, 0.02), (0, -1, 0)),
        ],
        True,
    )
    params = TransitionParams(shift_per_force=0.004, turn_per_torque=5.0)
    fast = bump_grid(b.p, g, b.origin, obs, params)
    ref = push(b.p, g, b.origin, lambda s: bump(s, obs, params))
    # both split mass linearly, the same map: equal up to the order of the splits
    assert abs(fast.sum() - ref.sum()) < 1e-9 * b.p.sum()
    np.testing.assert_allclose(mean_of(fast, g), mean_of(ref, g), atol=1e-3)


def mean_of(p: np.ndarray, g: GridSpec) -> np.ndarray:
    return np.einsum("ijk,ijka->a", p, g.centres()[..., :2]) / p.sum()


def test_contact_transition_is_a_mixture_of_staying_and_being_bumped():
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = concentrated(g, (0, 0, 0))
    T_obj = np.eye(4)
    obs = observation(T_obj, [reading(T_obj, (0.05, 0.0, 0.02), (1, 0, 0))], True)
    from manipcli.tactile.transition import blur

    kept = blur(b.p, g, TransitionParams().pose_sigma(0.002))
    assert kept.sum() == pytest.approx(1.0, abs=1e-6)  # nothing reaches the grid's edge
    assert 0.0 < kept[15, 15, 12] < 1.0
    params = TransitionParams(p_bump=0.3, sigma_bump=1e-6, shift_per_force=0.02)
    out = transition(b, INFO, obs, params)
    assert out.p.sum() == pytest.approx(1.0) and out.p.min() >= 0
    assert out.p[11:20].sum() == pytest.approx(0.7, abs=1e-4)  # stayed (x cells 15 ± 4)
    assert out.p[5].sum() == pytest.approx(0.3, abs=1e-4)  # bumped 2 cm = 10 cells along -x


def test_blur_wraps_theta_on_a_full_period():
    g = GridSpec((5, 5, 12), (0.01, 0.01, math.pi / 12), math.pi)
    b = concentrated(g, (0, 0, 0), (2, 2, 11))
    from manipcli.tactile.transition import blur

    out = blur(b.p, g, (1e-4, 1e-4, math.pi / 12))
    assert out[2, 2, 0] == pytest.approx(out[2, 2, 10]) and out[2, 2, 0] > 0.1
    assert out.sum() == pytest.approx(1.0)


def test_reorientation_puts_mass_at_the_rotated_pose():
    g = GridSpec((11, 11, 24), (0.002, 0.002, 2 * math.pi / 24), 2 * math.pi)
    b = concentrated(g, (0.3, 0.1, 0.2))
    alpha = math.pi / 2  # 6 θ cells
    turn = SimpleNamespace(name="reorient+1.57", kind="reorient", rotate=alpha)
    params = TransitionParams(
        reorient_weights=(0.2, 0.6, 0.2), recentre=False, sigma_reorient=(1e-5, 1e-5, 1e-5)
    )
    out = transition(b, turn, observation(np.eye(4)), params)
    m = out.p.sum(axis=(0, 1))
    assert m[12 + 6] == pytest.approx(0.6) and m[12] == pytest.approx(0.2)
    assert m[12 + 3] == pytest.approx(0.2)  # in between: half the angle
    # recentred: the exact outcome is the new origin's centre cell
    out = transition(
        b, turn, observation(np.eye(4)), TransitionParams(sigma_reorient=(1e-5, 1e-5, 1e-5))
    )
    assert out.origin[2] == pytest.approx(0.2 + alpha)
    assert out.map_index() == (5, 5, 12)
    np.testing.assert_allclose(out.map_pose(), b.map_pose() + (0, 0, alpha), atol=1e-12)


# ------------------------------------------------------------------------------------
# risk


def brute_force_risk(b: Belief, region: GoalRegion) -> float:
    m = b.map_pose()
    e = relative(m, b.cell_poses())
    inside = region.contains(e[..., 0], e[..., 1], e[..., 2])
    return float(b.p[~inside].sum())


@pytest.mark.parametrize("period", [2 * math.pi, math.pi, 0.0])
def test_risk_matches_a_brute_force_sum(period):
    n_t = 1 if period == 0 else 25
    step_t = 0.0 if period == 0 else period / 25
    g = GridSpec((31, 31, n_t), (0.003, 0.003, step_t), period)
    rng = np.random.default_rng(5)
    p = rng.random(g.shape) ** 8
    b = Belief(g, np.array([0.1, 0.2, 0.9]), p / p.sum())
    region = GoalRegion(0.0316, 0.0214, 0.61, period)  # no cell exactly on the boundary
    r = risk(b, region)
    assert 0.05 < r < 0.99
    assert r == pytest.approx(brute_force_risk(b, region), abs=1e-12)


def test_risk_is_zero_inside_the_goal_region_and_near_one_outside():
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    region = GoalRegion(0.01, 0.01, math.radians(10), 2 * math.pi)
    tight = initial_belief(g, (0, 0, 0), (0.001, 0.001, 0.005))
    assert risk(tight, region) == pytest.approx(0.0, abs=1e-9)
    wide = GridSpec((31, 31, 25), (0.01, 0.01, 0.1), 2 * math.pi)
    flat = Belief(wide, np.zeros(3), np.full(wide.shape, 1.0 / wide.size))
    assert risk(flat, GoalRegion(0.004, 0.004, 0.04, 2 * math.pi)) > 0.99


def test_update_on_a_round_object_ignores_theta_and_localises_the_position():
    mesh = trimesh.creation.cylinder(radius=0.03, height=0.08, sections=64)
    mesh.apply_translation((0.0, 0.0, 0.04))
    sdf = compute_sdf(mesh, resolution=0.004, padding=0.03)
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY, symmetry_order=0)
    b = initial_belief(g, (0.2, 0.0, 0.0), LOW_UNCERTAINTY)
    T_est = T_planar(0.2, 0.0, 0.0)
    T_true = T_est @ T_planar(0.01, 0.0, 0.0)
    rs = [
        reading(
            T_true, (0.03 * math.cos(a), 0.03 * math.sin(a), 0.04), (math.cos(a), math.sin(a), 0)
        )
        for a in (0.0, 2.0, -2.0)
    ]
    out = update(b, INFO, observation(T_est, rs, arm_contact=True, stop_u=1.5), make_table(g), sdf)
    assert out.p.shape == (31, 31, 1) and out.p.sum() == pytest.approx(1.0)
    np.testing.assert_allclose(out.map_offset()[:2], (0.01, 0.0), atol=0.0025)


def test_update_on_a_wrapping_high_uncertainty_grid(box_sdf):
    from manipcli.tactile.belief import HIGH_UNCERTAINTY

    g = GridSpec.from_uncertainty(HIGH_UNCERTAINTY, symmetry_order=2)
    assert g.theta_wraps
    b = initial_belief(g, (0.0, 0.0, 0.0), HIGH_UNCERTAINTY)
    T_true = T_planar(0.03, -0.02, 0.4)
    obs = observation(np.eye(4), face_readings(T_true), arm_contact=True, stop_u=1.5)
    out = update(b, INFO, obs, make_table(g), box_sdf)
    assert out.p.min() >= 0 and out.p.sum() == pytest.approx(1.0)
    assert out.entropy() < b.entropy() - 1.0
    e = relative(out.map_pose(), planar_from_T(T_true))
    assert np.hypot(e[0], e[1]) < 0.015


def test_reading_terms_read_the_field_within_a_millimetre_per_axis(box_sdf):
    from manipcli.tactile.likelihood import cell_geometry, reading_log_terms

    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY, symmetry_order=2)
    b = initial_belief(g, (0.2, -0.1, 0.4), LOW_UNCERTAINTY)
    T_est = T_planar(0.2, -0.1, 0.4)
    r = reading(T_est, (0.05, 0.01, 0.013), (1, 0, 0))  # on the +x face
    obs = observation(T_est, [r], arm_contact=True)
    # the angle's σ so wide that its term vanishes, no offset: the term is -d_f² / 2σ_pos²
    params = ObservationParams(sigma_angle={"fingertip": 1e6, "pad": 1e6}, reading_offset=0.0)
    geo = cell_geometry(b, obs, make_table(g))
    terms = reading_log_terms(geo, np.arange(g.n[0] * g.n[1]), obs, box_sdf, params)
    d = np.sqrt(-2 * 0.005**2 * terms).ravel()
    # the reading in the object frame of every cell, read exactly (trilinear)
    e = geo.offsets(np.arange(g.size))
    c, s = np.cos(e[:, 2]), np.sin(e[:, 2])
    q = np.stack(
        [
            c * (0.05 - e[:, 0]) + s * (0.01 - e[:, 1]),
            -s * (0.05 - e[:, 0]) + c * (0.01 - e[:, 1]),
            np.full(len(e), 0.013),
        ],
        axis=1,
    )
    exact = np.abs(sdf_sampler(box_sdf)(q)[0])
    err = np.abs(d - exact)
    assert err.max() < 0.002 and np.median(err) < 0.0007


def test_a_reorientation_is_conditioned_on_its_grasp_before_the_turn(box_sdf):
    """The readings of a reorientation come from its grasp, before the object turns.

    The box is truly 1.2 cm off in x; its grasp's readings on the +x face say so. After a
    quarter turn about the object's centre the belief must hold that pose turned (1.2 cm
    off in x, θ + π/2), not a pose that explains the pre-turn readings with the turned box
    (whose short side would then face +x).
    """
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY, symmetry_order=2)
    b = initial_belief(g, np.zeros(3), LOW_UNCERTAINTY)
    true_offset = np.array([0.012, 0.0, 0.0])
    readings = face_readings(T_planar(*true_offset))[:2]  # two fingertips on the +x face
    alpha = math.pi / 2
    turn = SimpleNamespace(name="reorient+1.57", kind="reorient", rotate=alpha)
    params = BeliefParams(
        transition=TransitionParams(reorient_weights=(0.0, 1.0, 0.0), sigma_reorient=(1e-4,) * 3)
    )
    obs = observation(np.eye(4), readings, True, 1.5)
    out = update(b, turn, obs, make_table(g), box_sdf, params)
    expected = relative(out.origin, true_offset + (0.0, 0.0, alpha))
    got = out.map_offset()
    assert np.linalg.norm(got[:2] - expected[:2]) < 0.004, (got, expected)
    assert abs(got[2] - expected[2]) <= g.step[2] * 1.01


# ------------------------------------------------------------------------------------
# moving the belief onto a finer grid (the paper's adaptive grid)


def test_regrid_splits_a_coarse_cell_evenly_and_keeps_the_map_pose():
    coarse = GridSpec.from_uncertainty(HIGH_UNCERTAINTY, (31, 31, 25))
    fine = GridSpec.from_uncertainty(LOW_UNCERTAINTY, (31, 31, 25))
    b = initial_belief(coarse, (0.2, -0.1, 0.3), HIGH_UNCERTAINTY)
    p = np.zeros(coarse.shape)
    p[17, 14, 12] = 0.9  # one coarse cell (1 cm × 1 cm × 7.2°) holds nearly everything
    p[18, 14, 12] = 0.1
    b = b.with_p(p)
    assert concentration(b, fine) == pytest.approx(1.0)
    f = regrid(b, fine, b.map_pose())
    assert f.grid == fine
    np.testing.assert_allclose(f.origin, b.map_pose())
    # the fine cells whose centres lie in the MAP cell share 0.9 evenly, its +x
    # neighbour's 0.1: the fine belief is the coarse one's density at fine resolution
    off = relative(b.origin, f.cell_poses())
    idx, inside = coarse.nearest_index(off)
    in_map = inside & np.all(idx == (17, 14, 12), axis=-1)
    in_next = inside & np.all(idx == (18, 14, 12), axis=-1)
    assert np.ptp(f.p[in_map]) < 1e-12 and np.ptp(f.p[in_next]) < 1e-12
    assert f.p[in_map].sum() == pytest.approx(0.9, abs=0.02)
    assert f.p[~(in_map | in_next)].sum() == 0.0
    # the MAP stays where it was, within a coarse cell
    assert np.abs(relative(b.map_pose(), f.map_pose())[:2]).max() <= 0.005 + 1e-9


def test_concentration_is_what_regrid_keeps():
    coarse = GridSpec.from_uncertainty(HIGH_UNCERTAINTY, (31, 31, 25))
    fine = GridSpec.from_uncertainty(LOW_UNCERTAINTY, (31, 31, 25))
    b = initial_belief(coarse, (0.0, 0.0, 0.0), HIGH_UNCERTAINTY)
    p = np.zeros(coarse.shape)
    p[15, 15, 12] = 0.5
    p[15 + 5, 15, 12] = 0.5  # 5 cm away in x: beyond the fine grid's ±3.1 cm
    b = b.with_p(p)
    assert concentration(b, fine) == pytest.approx(0.5)
    # the wide initial belief is far from concentrated
    assert concentration(initial_belief(coarse, (0, 0, 0), HIGH_UNCERTAINTY), fine) < 0.1


def test_concentration_counts_a_cell_straddling_the_fine_grid_in_part():
    # the fine grid spans ±9.4° in θ; the MAP's θ neighbour (7.2° cells) reaches past it
    coarse = GridSpec.from_uncertainty(HIGH_UNCERTAINTY, (31, 31, 25))
    fine = GridSpec.from_uncertainty(LOW_UNCERTAINTY, (31, 31, 25))
    b = initial_belief(coarse, (0.0, 0.0, 0.0), HIGH_UNCERTAINTY)
    p = np.zeros(coarse.shape)
    p[15, 15, 12] = 0.6
    p[15, 15, 13] = 0.4
    b = b.with_p(p)
    half_theta = 0.5 * fine.n[2] * fine.step[2]
    inside = (half_theta - 0.5 * coarse.step[2]) / coarse.step[2]
    assert 0.5 < inside < 1.0
    assert concentration(b, fine) == pytest.approx(0.6 + 0.4 * inside)
    # ... which is what regrid keeps: the fine cells sample the coarse density
    off = relative(b.origin, compose(b.map_pose(), fine.centres()))
    idx, ok = coarse.nearest_index(off)
    ratio = np.prod(fine.step) / np.prod(coarse.step)
    kept = float((p[idx[..., 0], idx[..., 1], idx[..., 2]] * ok).sum() * ratio)
    assert kept == pytest.approx(concentration(b, fine), rel=0.05)


def test_a_finger_stopped_short_without_a_reading_is_not_held_against_any_pose():
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    table = make_table(g)
    table.finger_depth[..., 2] = 0.03  # finger 2's sweep would hit the object everywhere
    # finger 2's joints are encoders 5 and 6, closed at 2.4 and 0.8
    params = ObservationParams(
        sensor_finger={"f1_tip": 0, "f3_tip": 2}, finger_closed={2: ((5, 2.4), (6, 0.8))}
    )
    closed, short = observation(np.eye(4)), observation(np.eye(4))
    closed.joints = np.array([0, 0, 0, 0, 0, 2.4, 0.8])
    short.joints = np.array([0, 0, 0, 0, 0, 1.1, 0.4])  # stopped by a part without sensors
    assert np.all(log_likelihood(b, INFO, closed, table, None, params) < -10.0)
    np.testing.assert_array_equal(log_likelihood(b, INFO, short, table, None, params), 0.0)


def test_a_reading_with_a_reversed_normal_is_scored_as_a_line(box_sdf):
    # a fingertip on the +x face whose normal came out reversed (pybullet resolving a
    # contact from the far side of a thin part): unsigned, it fits the true pose as well
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    hx = BOX[0] / 2
    right = [reading(np.eye(4), (hx, 0.0, 0.02), (1, 0, 0))]
    reversed_ = [reading(np.eye(4), (hx, 0.0, 0.02), (-1, 0, 0))]
    cell = tuple(g.nearest_index(np.zeros(3))[0])
    table = make_table(g)

    def lik(contacts, unsigned):
        params = ObservationParams(unsigned_normals=unsigned)
        obs = observation(np.eye(4), contacts, arm_contact=True, stop_u=1.5)
        return log_likelihood(b, INFO, obs, table, box_sdf, params)[cell]

    assert lik(reversed_, True) == pytest.approx(lik(right, True), abs=1e-3)
    assert lik(reversed_, False) < lik(right, False) - 10.0


def test_a_reading_is_expected_a_collision_margin_outside_the_surface(box_sdf):
    # pybullet reports a contact on the collision shape, the mesh grown by its margin: a
    # fingertip on the +x face reads 1 mm outside it, and that is what fits the true pose
    g = GridSpec.from_uncertainty(LOW_UNCERTAINTY)
    b = initial_belief(g, (0.0, 0.0, 0.0), LOW_UNCERTAINTY)
    hx = BOX[0] / 2
    cell = tuple(g.nearest_index(np.zeros(3))[0])
    table = make_table(g)

    def lik(x, offset):
        params = ObservationParams(reading_offset=offset)
        contacts = [reading(np.eye(4), (x, 0.0, 0.02), (1, 0, 0))]
        obs = observation(np.eye(4), contacts, arm_contact=True, stop_u=1.5)
        return log_likelihood(b, INFO, obs, table, box_sdf, params)[cell]

    margin = ObservationParams().reading_offset
    assert margin == pytest.approx(0.001)
    assert lik(hx + margin, margin) == pytest.approx(lik(hx, 0.0), abs=1e-3)
    # one reading on the face is now a margin off what is expected (σ 5 mm: 0.02 nats,
    # which the tens of readings of an episode add up)
    nats = 0.5 * (margin / ObservationParams().sigma_position["fingertip"]) ** 2
    assert lik(hx + margin, margin) - lik(hx, margin) == pytest.approx(nats, rel=0.2)
    assert lik(hx, 0.0) - lik(hx + margin, 0.0) == pytest.approx(nats, rel=0.2)
