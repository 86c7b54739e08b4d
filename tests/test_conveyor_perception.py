"""Conveyor perception on rendered frames of a belt scene with objects at known poses.

Ground truth only places the objects and judges the estimates, as in the simulation.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
import trimesh

from manipcli.config import PerceptionConfig
from manipcli.conveyor.camera import CameraModel, Frame, look_at
from manipcli.conveyor.perception import (
    DistanceFieldLocalizer,
    Perception,
    cluster_along,
    estimate_surface,
    hue_saturation,
    powell_dogleg,
)
from manipcli.objects.model import load_model
from manipcli.transforms import T_from_xyz_rpy, T_planar

BELT_TOP = 0.75
BELT_SIZE = (2.13, 0.5, 0.05)
# (object, x, y, yaw): one C1, one C2 and one C∞ object, apart along the belt
TRUTH = [
    ("shoe", -0.25, 0.06, 0.6),
    ("bigbasket", 0.2, -0.03, 2.5),
    ("candlestick", 0.6, 0.1, 0.0),
]
UNKNOWN_BOX = (0.9, -0.05)  # a grey 10 cm cube no recogniser knows
CONVEYOR_OBJECTS = ("candlestick", "tallbottle", "shoe", "spritzer", "smallbasket", "bigbasket")


REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def models():
    return {name: load_model(REPO / "objects" / name) for name in CONVEYOR_OBJECTS}


@pytest.fixture(scope="module")
def camera():
    return CameraModel.kinect(look_at((-1.0, 0.0, 1.7), (0.3, 0.0, BELT_TOP)), 320, 240)


@pytest.fixture(scope="module")
def frame(models, camera):
    from manipcli.sim.camera import render
    from manipcli.sim.world import World

    with World() as world:
        world.add_plane(0.0)
        world.add_box(
            BELT_SIZE,
            T_from_xyz_rpy((0.0, 0.0, BELT_TOP - BELT_SIZE[2] / 2)),
            mass=0.0,
            color=(0.25, 0.25, 0.25, 1.0),
        )
        for name, x, y, yaw in TRUTH:
            world.load_object(models[name], T_planar(x, y, yaw, z=BELT_TOP), fixed=True)
        world.add_box(
            (0.1, 0.1, 0.1),
            T_from_xyz_rpy((*UNKNOWN_BOX, BELT_TOP + 0.05)),
            mass=0.0,
            color=(0.6, 0.6, 0.6, 1.0),
        )
        return render(world, camera, t=0.0, rng=np.random.default_rng(3))


def _config(**kw) -> PerceptionConfig:
    return PerceptionConfig(stride=1, **kw)  # 320×240 at stride 1 ≈ 640×480 at stride 2


@pytest.fixture(scope="module")
def result(models, camera, frame):
    perception = Perception(models, _config(), camera, np.array([1.0, 0.0]))
    return perception.process(frame)


def _yaw_error(a: float, b: float, period: float) -> float:
    if period == 0.0:
        return 0.0
    return abs((a - b + period / 2) % period - period / 2)


# ---------------------------------------------------------------- camera and rendering


def test_rendered_plane_backprojects_onto_itself(camera):
    from manipcli.sim.camera import render
    from manipcli.sim.world import World

    # a big slab seen slanted in both image axes: the pixel convention must be exact
    tilted = CameraModel.kinect(look_at((-1.0, -0.4, 1.7), (0.3, 0.1, 0.75), (0, 1, 1)), 160, 120)
    with World() as world:
        world.add_box((3.0, 3.0, 0.05), T_from_xyz_rpy((0.0, 0.0, 0.725)), mass=0.0)
        depth = render(world, tilted).depth
    z = tilted.backproject(depth)[..., 2]
    assert np.isfinite(z).mean() > 0.5
    assert np.nanmax(np.abs(z - 0.75)) < 2e-4


def test_backproject_then_project_gives_the_pixels_back(camera):
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.5, 3.0, (camera.height, camera.width)).astype(np.float32)
    points = camera.backproject(depth)
    uvz = camera.project(points.reshape(-1, 3))
    vv, uu = np.mgrid[0 : camera.height, 0 : camera.width]
    np.testing.assert_allclose(uvz[:, 0], uu.ravel(), atol=1e-3)
    np.testing.assert_allclose(uvz[:, 1], vv.ravel(), atol=1e-3)
    np.testing.assert_allclose(uvz[:, 2], depth.ravel(), rtol=1e-5)


def test_kinect_intrinsics_scale_with_the_image():
    full = CameraModel.kinect(np.eye(4))
    half = CameraModel.kinect(np.eye(4), 320, 240)
    assert (full.width, full.height, full.fx, full.fy) == (640, 480, 525.0, 525.0)
    assert half.fx == pytest.approx(262.5) and half.cx == pytest.approx(159.5)


def test_rendered_depth_lies_on_the_scene(frame, camera):
    assert frame.rgb.shape == (240, 320, 3) and frame.rgb.dtype == np.uint8
    assert frame.depth.dtype == np.float32
    # a bare belt point: depth agrees with the known geometry (noise σ ≈ 1.3 mm here)
    u, v, z = camera.project(np.array([[-0.35, -0.18, BELT_TOP]]))[0]
    assert 0 <= u < 320 and 0 <= v < 240
    assert frame.depth[round(v), round(u)] == pytest.approx(z, abs=0.006)
    points = camera.backproject(frame.depth)
    heights = points[..., 2][np.isfinite(points[..., 2])]
    # the floor and the belt top are the two large populations of heights
    assert np.mean(np.abs(heights - BELT_TOP) < 0.005) > 0.2
    assert np.mean(np.abs(heights) < 0.01) > 0.2


# ---------------------------------------------------------------- work surface


def test_surface_is_the_belt_top(result):
    s = result.surface
    assert s is not None
    assert s.z_at(0.0, 0.0) == pytest.approx(BELT_TOP, abs=0.003)
    assert math.degrees(math.acos(min(1.0, s.normal[2]))) < 1.0
    assert abs(s.direction[0]) > 0.999 and s.direction[0] > 0  # signed like the belt
    assert 2 * s.half_extents[1] == pytest.approx(BELT_SIZE[1], abs=0.03)


def test_surface_direction_from_the_principal_axis_and_the_floor_ignored():
    rng = np.random.default_rng(1)
    angle = math.radians(30)
    d = np.array([math.cos(angle), math.sin(angle)])
    across = np.array([-d[1], d[0]])
    a = rng.uniform(-1.0, 1.0, 6000)
    c = rng.uniform(-0.2, 0.2, 6000)
    top = np.column_stack([a[:, None] * d + c[:, None] * across, 0.9 + rng.normal(0, 0.002, 6000)])
    floor = np.column_stack([rng.uniform(-3, 3, (9000, 2)), rng.normal(0, 0.002, 9000)])
    clutter = np.column_stack([rng.uniform(-1, 1, (500, 2)), rng.uniform(0.2, 1.5, 500)])
    # an organised cloud: the belt one connected block of pixels
    cloud = np.concatenate([top, floor, clutter]).reshape(1, -1, 3)
    surface = estimate_surface(cloud, _config(), np.array([-1.0, 0.0]), t=0.0)
    assert surface is not None
    assert surface.z_at(0.0, 0.0) == pytest.approx(0.9, abs=0.002)
    # the principal axis, signed to agree with the belt direction given (-x)
    assert surface.direction @ d == pytest.approx(-1.0, abs=1e-3)
    assert surface.half_extents == pytest.approx([1.0, 0.2], abs=0.02)


def test_surface_direction_survives_an_oblique_cut():
    # a belt seen through an image border that cuts it obliquely: the principal axis of
    # what is visible tilts, the surface's straight long edges do not
    rng = np.random.default_rng(2)
    xy = np.column_stack([rng.uniform(0.0, 1.2, 20000), rng.uniform(-0.25, 0.25, 20000)])
    xy = xy[xy[:, 0] + 1.5 * xy[:, 1] < 1.0]
    cloud = np.column_stack([xy, np.full(len(xy), 0.4)]).reshape(1, -1, 3)
    evals, evecs = np.linalg.eigh(np.cov(xy.T))
    pca_tilt = math.degrees(math.acos(abs(evecs[0, np.argmax(evals)])))
    assert pca_tilt > 3.0  # the paper's principal axis alone would be off
    surface = estimate_surface(cloud, _config(), np.array([1.0, 0.0]), t=0.0)
    assert math.degrees(math.acos(min(1.0, surface.direction[0]))) < 0.5
    assert 2 * surface.half_extents[1] == pytest.approx(0.5, abs=0.01)


def test_surface_is_reestimated_periodically_and_swapped_whole(models, camera, frame):
    cfg = _config(surface_period=10.0)
    perception = Perception(models, cfg, camera, np.array([1.0, 0.0]))
    first = perception.process(frame).surface
    later = Frame(t=5.0, rgb=frame.rgb, depth=frame.depth)
    assert perception.process(later).surface is first  # kept until the period has passed
    due = Frame(t=10.5, rgb=frame.rgb, depth=frame.depth)
    second = perception.process(due).surface
    assert second is not first and second.t == 10.5
    assert perception.surface_ is second


def test_no_surface_in_an_empty_frame(models, camera):
    perception = Perception(models, _config(), camera, np.array([1.0, 0.0]))
    empty = Frame(
        t=0.0,
        rgb=np.zeros((240, 320, 3), np.uint8),
        depth=np.full((240, 320), np.nan, np.float32),
    )
    out = perception.process(empty)
    assert out.surface is None and out.detections == []


# ---------------------------------------------------------------- clustering, recognition


def test_clusters_split_at_gaps_along_the_belt():
    coord = np.concatenate([np.linspace(0.0, 0.1, 50), np.linspace(0.2, 0.25, 30), [0.5]])
    labels = cluster_along(coord, bin_size=0.01, gap=0.02, min_points=5)
    assert set(labels[:50]) == {0} and set(labels[50:80]) == {1} and labels[80] == -1


def test_hue_of_pure_colours():
    hue, sat = hue_saturation(np.array([[255, 0, 0], [0, 255, 0], [0, 0, 255], [90, 90, 90]]))
    np.testing.assert_allclose(np.degrees(hue[:3]), [0.0, 120.0, 240.0], atol=1e-4)
    np.testing.assert_allclose(sat, [1.0, 1.0, 1.0, 0.0])


def test_each_object_is_recognised_as_its_type(result):
    found = sorted(d.object for d in result.detections)
    assert found == sorted(name for name, *_ in TRUTH)


def test_unknown_object_leaves_an_unidentified_cluster(result):
    near = [c for c in result.clusters if np.hypot(*(c.centroid[:2] - np.array(UNKNOWN_BOX))) < 0.1]
    assert len(near) == 1
    assert near[0].candidates == () and near[0].object is None  # early exit


# ---------------------------------------------------------------- localization


def test_localization_error_within_millimetres_and_degrees(result, models):
    for name, x, y, yaw in TRUTH:
        (det,) = [d for d in result.detections if d.object == name]
        period = models[name].planar_symmetry_period()
        assert math.hypot(det.x - x, det.y - y) < 0.005, name
        assert math.degrees(_yaw_error(det.yaw, yaw, period)) < 3.0, name
        assert det.z == pytest.approx(BELT_TOP, abs=0.003)
        assert det.mean_distance < _config().accept_mean_distance
        assert det.yaw_period == pytest.approx(period)
    (candle,) = [d for d in result.detections if d.object == "candlestick"]
    assert candle.yaw == 0.0  # C∞: translation only


def test_scipy_trust_region_methods_agree(models, camera, frame, result):
    ours = {d.object: d for d in result.detections}
    other = Perception(models, _config(method="dogbox"), camera, np.array([1.0, 0.0]))
    for det in other.process(frame).detections:
        assert math.hypot(det.x - ours[det.object].x, det.y - ours[det.object].y) < 0.002


def test_localizer_recovers_a_pose_from_one_side_of_a_model(models):
    model = models["spritzer"]
    loc = DistanceFieldLocalizer(model.sdf(), model.symmetry_order)
    mesh: trimesh.Trimesh = model.mesh()
    pts, faces = trimesh.sample.sample_surface(mesh, 3000, seed=4)
    # the side a camera on the object's -y side sees (trigger and head in profile)
    seen = (mesh.face_normals[faces][:, 1] < -0.2) & (pts[:, 2] > 0.01)
    pts = pts[seen][:300]
    T = T_planar(0.4, -0.1, 1.1)
    world = pts @ T[:3, :3].T + T[:3, 3]
    viewpoint = T[:2, 3] - T[:2, 1]  # 1 m away along the object's -y
    est = loc.localize(world[:, :2], world[:, 2], viewpoint)
    assert math.hypot(est.x - 0.4, est.y + 0.1) < 0.003
    assert abs(est.yaw - 1.1) < math.radians(2)
    assert est.mean_distance < 0.003


def test_localization_rejects_the_wrong_model(models):
    # the spritzer's points do not fit the tall bottle: its mean distance stays large
    spritzer, bottle = models["spritzer"], models["tallbottle"]
    pts, _ = trimesh.sample.sample_surface(spritzer.mesh(), 400, seed=5)
    pts = pts[pts[:, 2] > 0.01]
    loc = DistanceFieldLocalizer(bottle.sdf(), bottle.symmetry_order)
    est = loc.localize(pts[:, :2], pts[:, 2], np.array([-1.0, 0.0]))
    assert est.mean_distance > _config().accept_mean_distance


def test_powell_dogleg_solves_a_nonlinear_least_squares_problem():
    # Rosenbrock as residuals: minimum at (1, 1)
    def fun_jac(x):
        r = np.array([10 * (x[1] - x[0] ** 2), 1 - x[0]])
        J = np.array([[-20 * x[0], 10.0], [-1.0, 0.0]])
        return r, J

    x, r, nfev = powell_dogleg(fun_jac, np.array([-1.2, 1.0]), np.ones(2), 200, xtol=1e-10)
    np.testing.assert_allclose(x, [1.0, 1.0], atol=1e-6)
    assert nfev < 200


def test_logged_cloud_is_the_decimated_frame(result, camera, frame):
    points, colors = result.points, result.colors
    assert points.shape[1] == 3 and colors.shape == (len(points), 3)
    assert colors.dtype == np.uint8
    # every second sample at stride 1: a quarter of the valid pixels
    assert len(points) == np.isfinite(frame.depth[::2, ::2]).sum()
    np.testing.assert_allclose(
        points,
        camera.backproject(frame.depth)[::2, ::2][np.isfinite(frame.depth[::2, ::2])],
        atol=1e-5,
    )
