"""Post-grasp simulation: the simple hand, blind bin grasps, task success tests, the CLI."""

from __future__ import annotations

import copy
import math
from functools import cache

import numpy as np
import pytest

from manip_plugins.hands.simple_hand import SimpleHand
from manip_plugins.tasks.drop import DropTask
from manip_plugins.tasks.insert import InsertTask
from manip_plugins.tasks.place import PlaceTask
from manipcli.executors.trials import Trial
from manipcli.postgrasp.state import canonical
from manipcli.testing import check_hand, check_task
from manipcli.transforms import T_from_xyz_rpy, inv


def test_simple_hand_passes_check_hand() -> None:
    check_hand(SimpleHand)


@pytest.mark.parametrize("task_cls", [PlaceTask, DropTask, InsertTask])
def test_task_plugins_pass_check_task(task_cls) -> None:
    check_task(task_cls)


@cache
def _payload(task: str | None = None, perturb: tuple[float, float] | None = None) -> dict:
    from manipcli import config, library, plugins
    from manipcli.sim.postgrasp import collect_payload

    resolved = config.resolve(env={})
    cfg = resolved.config.postgrasp.collect
    model = library.find_object("marker", resolved)
    kwargs = {}
    if task is not None:
        task_cls = plugins.plugin_class("tasks", task)
        kwargs = {
            "task_cls": task_cls,
            "task_config": task_cls.Config().model_dump(mode="json"),
            "perturb": perturb,
        }
    return collect_payload(
        model=model,
        hand_cls=SimpleHand,
        hand_config=SimpleHand.Config().model_dump(mode="json"),
        collect=cfg,
        sim=resolved.config.sim,
        **kwargs,
    )


def _line_from_ends(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(r, θ) of the planar line through a, b (2,), by the cross product (an independent
    formula: r = (b × a) / |b - a|, the distance along the left normal of b - a)."""
    d = b - a
    theta = math.atan2(d[1], d[0])
    r = (a[1] * b[0] - a[0] * b[1]) / float(np.linalg.norm(d))
    return canonical(np.array([r, theta]))


def test_blind_grasp_labels_and_state_agree_with_the_world() -> None:
    """For a handful of grasps: held == exactly one marker above the walls touching the
    hand, and the recorded x is the line through the held marker's ends in the palm plane;
    the trial function's record says the same."""
    from manipcli.sim.postgrasp import _axis, _bin, _hand, _world, blind_grasp, grasp_trial

    payload = _payload()
    axis = _axis(payload)
    top = payload["bin"]["wall_height"]
    seen = {True: 0, False: 0}
    for i in range(12):
        if seen[True] >= 2 and seen[False] >= 1:
            break
        trial = Trial(index=i, seed=5, payload=payload)
        record = grasp_trial(trial)
        rng = trial.rng()
        hand = _hand(payload, rng)
        with _world(payload) as world:
            scene = _bin(world, payload, rng)
            state, _ = blind_grasp(world, hand, scene, payload, rng)
            lifted = [
                b
                for b in scene.objects
                if world.contacts(state.body, b) and world.aabb(b)[0, 2] > top
            ]
            assert record["held"] == (len(lifted) == 1), (i, record, lifted)
            seen[record["held"]] += 1
            assert len(record["z"]) == 3 and all(np.isfinite(record["z"]))
            if not record["held"]:
                assert record["x"] is None and record["failure"] in ("empty", "multiple")
                continue
            T_hand_obj = inv(hand.pose(world, state)) @ world.body_pose(lifted[0])
            c = T_hand_obj[:3, :3] @ np.array(axis.point) + T_hand_obj[:3, 3]
            d = T_hand_obj[:3, :3] @ np.array(axis.direction)
            x_ends = _line_from_ends((c + axis.lo * d)[:2], (c + axis.hi * d)[:2])
        assert record["x"] == pytest.approx(list(x_ends), abs=1e-6)
        assert record["failure"] is None
        assert abs(record["x"][0]) < 0.1  # the marker's axis passes near the palm
    assert seen[True] >= 1 and seen[False] >= 1, seen


def test_refill_drops_the_same_bodies_in_again_from_a_new_bins_poses() -> None:
    """A refill after markers were lifted out: the same bodies, back inside the walls and
    below their top, drawing exactly a new bin's drop poses from the generator; a refill
    of an identical world ends in identical poses."""
    from manipcli.sim import bin_scene
    from manipcli.sim.postgrasp import _bin, _world

    payload = _payload()
    sx, sy = payload["bin"]["inner_size"]
    top = payload["bin"]["wall_height"]
    finals = []
    for _ in range(2):
        rng = np.random.default_rng(3)
        with _world(payload) as world:
            scene = _bin(world, payload, rng)
            bodies = list(scene.objects)
            for k, b in enumerate(bodies[:3]):  # as if a grasp had lifted them out
                world.set_body_pose(b, T_from_xyz_rpy([0.3, 0.05 * k, 0.3], [0, 0, 0]))
            new_bin = copy.deepcopy(rng)
            bin_scene.drop_poses(scene.spec, new_bin)
            bin_scene.refill(world, scene, rng)
            assert rng.bit_generator.state == new_bin.bit_generator.state
            assert scene.objects == bodies
            coms = np.array([world.body_com(b) for b in bodies])
            assert np.all(np.abs(coms[:, 0]) < sx / 2) and np.all(np.abs(coms[:, 1]) < sy / 2)
            assert np.all(coms[:, 2] < top), coms
            finals.append(coms)
    assert np.array_equal(finals[0], finals[1])


# ------------------------------------------------------------------ task success tests


def _marker(world, T_world_obj: np.ndarray) -> int:
    payload = _payload()
    body = world.load_urdf(payload["object_urdf"], T_world_obj)
    world.set_friction(body, world.config.lateral_friction, links=world.link_indices(body))
    return body


def _upright(x: float, y: float, z_bottom: float, tilt: float = 0.0) -> np.ndarray:
    """Marker pose standing on its cap end at (x, y, z_bottom), axis ``tilt`` off vertical."""
    from manipcli.sim.postgrasp import _axis

    ax = _axis(_payload())
    T = T_from_xyz_rpy([0, 0, 0], [0.0, math.pi / 2 - tilt, 0.0])  # object x (its axis) -> -z
    # the object's +x end (hi) points down: put it at z_bottom
    c_local = np.array(ax.point)
    T[:3, 3] = np.array([x, y, z_bottom]) - T[:3, :3] @ (c_local + ax.hi * np.array(ax.direction))
    return T


def _judge(task, T_world_obj: np.ndarray, seconds: float = 0.5) -> bool:
    from manipcli.sim.postgrasp import _axis, _world

    with _world(_payload()) as world:
        world.add_plane()
        scene = task.build_scene(world, np.random.default_rng(0))
        scene["object"] = _marker(world, T_world_obj)
        scene["axis"] = _axis(_payload())
        world.step(world.steps_for(seconds))
        return task.succeeded(world, scene)


def test_place_succeeds_only_when_the_marker_stands_on_the_platform() -> None:
    task = PlaceTask()
    (x, y), top = task.config.location, task.config.platform_height
    assert _judge(task, _upright(x, y, top + 0.001))
    lying = T_from_xyz_rpy([x, y + 0.1, 0.0])
    assert not _judge(task, lying)
    tilted = _upright(x, y, top + 0.002, tilt=0.5)
    assert not _judge(task, tilted, seconds=1.0)  # 0.5 rad is past the tipping angle


def test_drop_succeeds_only_when_the_marker_went_through_the_hole() -> None:
    task = DropTask()
    (x, y) = task.config.location
    assert _judge(task, _upright(x, y, 0.001))  # below the plate, under the hole
    on_plate = T_from_xyz_rpy([x + 0.06, y, task.config.plate_height])
    assert not _judge(task, on_plate)


def test_insert_succeeds_only_at_depth_inside_the_hole() -> None:
    task = InsertTask()
    c = task.config
    (x, y) = c.location
    bottom = c.block_height - c.hole_depth
    assert _judge(task, _upright(x, y, bottom + 0.001))
    assert not _judge(task, _upright(x + 0.03, y, c.block_height + 0.001), seconds=0.05)
