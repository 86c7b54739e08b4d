"""`manip simulate-tactile`: episodes in pybullet, on an object modelled from a mesh file.

A jar (a cylinder, C∞, so the tables have one θ cell and are quick) is modelled from an
STL written here, given a Barrett goal grasp with a ±3 cm goal region, and grasped from
the paper's high initial uncertainty (5 cm, 5 cm, 30°) on a coarse grid.
"""

from __future__ import annotations

import jsonschema
import pytest
import trimesh
from cli_helpers import assert_bad_input

from manipcli.runs import schemas
from manipcli.runs.reader import read_run

COMMON = ["--object", "jar", "--uncertainty", "high", "--grid", "31x31x1", "--max-actions", "5"]


@pytest.fixture(scope="module")
def jar(tmp_path_factory):
    """A working directory holding the jar's model, grasps and tables."""
    import subprocess
    import sys

    root = tmp_path_factory.mktemp("jar")
    trimesh.creation.cylinder(radius=0.035, height=0.11).export(root / "jar.stl")

    def run(*args):
        proc = subprocess.run(
            [sys.executable, "-m", "manipcli", *args], cwd=root, capture_output=True, text=True
        )
        assert proc.returncode == 0, proc.stderr
        return proc

    run("model-object", "jar", "--mesh", "jar.stl")
    run("record-grasp", "jar", "--hand", "barrett", "--sample", "12", "--verify")
    run("record-grasp", "jar", "--hand", "barrett", "--goal-region", "0.03,0.03,0")
    return root


def _sim(manip, root, strategy, trials, *extra):
    r = manip(
        "simulate-tactile",
        *COMMON,
        "--strategy",
        strategy,
        "--trials",
        str(trials),
        "--json",
        *extra,
        cwd=root,
    )
    assert r.returncode == 0, r
    return r.json()


@pytest.fixture(scope="module")
def runs(jar):
    """open-loop and rrg-goal, eight episodes each, on the same seeds."""
    import os
    import subprocess
    import sys

    from conftest import ManipResult  # the fixture's runner, usable at module scope

    def manip(*args, cwd):
        env = {k: v for k, v in os.environ.items() if not k.startswith("MANIP_")}
        return ManipResult(
            subprocess.run(
                [sys.executable, "-m", "manipcli", *args],
                cwd=cwd,
                env=env,
                capture_output=True,
                text=True,
            )
        )

    return {s: _sim(manip, jar, s, 8) for s in ("open-loop", "rrg-goal")}


def test_rrg_goal_beats_open_loop_from_high_uncertainty_on_the_same_seeds(jar, runs):
    open_loop, rrg_goal = runs["open-loop"], runs["rrg-goal"]
    loaded = [read_run(jar / out["run"]) for out in (open_loop, rrg_goal)]
    # the same seeds place the jar at the same true poses for both strategies
    poses = [[t["true_pose"] for t in run.trials] for run in loaded]
    assert poses[0] == poses[1]
    assert open_loop["mean_actions"] == 1
    assert rrg_goal["mean_actions"] > 1
    assert rrg_goal["successes"] > open_loop["successes"], (open_loop, rrg_goal)
    for out in (open_loop, rrg_goal):
        assert out["trials"] == 8
        assert out["ci90"][0] <= out["success_rate"] <= out["ci90"][1]
        assert sum(out["failures"].values()) == out["trials"] - out["successes"]


def test_the_run_records_actions_observations_and_belief_snapshots(jar, runs):
    run = read_run(jar / runs["rrg-goal"]["run"])
    assert len(run.trials) == 8
    # from high uncertainty the belief moves onto the finer grid (±4.5 cm over 31 cells:
    # 3 mm) once concentrated, at most once per episode, and the run says where
    assert runs["rrg-goal"]["refine"]["step"][0] == pytest.approx(0.003)
    assert any(t["refined_after"] is not None for t in run.trials)
    for t in run.trials:
        assert t["refined_after"] is None or 1 <= t["refined_after"] <= len(t["steps"])
        # a trial lifted from its last goal WRT runs no separate grasp
        lifted = t["stop"] == "lifted from the goal WRT"
        assert t["actions"] == len(t["steps"]) + (not lifted)
        assert len(t["selection_ms"]) >= len(t["steps"])
        for step in t["steps"]:
            assert step["action"] == "goal" and 0.0 <= step["risk_after"] <= 1.0
            assert {"stop_u", "touched", "contacts"} <= set(step["observation"])
        assert t["success"] == (t["failure"] is None)
    scenes = list(run.iter_topic("/tactile/belief"))
    # the initial belief and one snapshot per step, for every trial
    assert len(scenes) == sum(len(t["steps"]) + 1 for t in run.trials)
    schema = schemas.schema("foxglove.SceneUpdate")
    for message in scenes:
        jsonschema.validate(message.data, schema)


def test_lifting_from_the_goal_wrt_makes_it_the_grasp(manip, jar, runs):
    # the default lifts from the goal WRT (the paper's step 4); false grasps anew at the MAP
    assert runs["rrg-goal"]["lift_from_goal"] is True
    out = _sim(manip, jar, "rrg-goal", 8, "--set", "tactile.simulate.lift_from_goal=false")
    assert out["lift_from_goal"] is False
    run = read_run(jar / runs["rrg-goal"]["run"])
    anew = read_run(jar / out["run"])
    assert [t["true_pose"] for t in run.trials] == [t["true_pose"] for t in anew.trials]
    lifted = [t for t in run.trials if t["stop"] == "lifted from the goal WRT"]
    assert lifted, [t["stop"] for t in run.trials]
    for t in run.trials:
        if t in lifted:  # the last goal WRT was the grasp: at its pose, no other run
            assert t["actions"] == len(t["steps"]) and t["steps"][-1]["action"] == "goal"
            assert t["grasp_pose"] == t["steps"][-1]["map_pose"]
            assert t["final_risk"] < 0.1  # δ at the default target 0.9
        else:
            assert t["actions"] == len(t["steps"]) + 1
        assert t["success"] == (t["failure"] is None)
    for t in anew.trials:  # grasping anew: always one grasp after the touches
        assert t["stop"] != "lifted from the goal WRT"
        assert t["actions"] == len(t["steps"]) + 1
    # open-loop still grasps once, at the initial MAP, whatever it feels
    blind = read_run(jar / runs["open-loop"]["run"])
    assert [(t["actions"], len(t["steps"])) for t in blind.trials] == [(1, 0)] * len(blind.trials)


def test_results_do_not_depend_on_the_number_of_workers(manip, jar):
    one = _sim(manip, jar, "rrg-goal", 2, "--workers", "1", "--max-actions", "2")
    two = _sim(manip, jar, "rrg-goal", 2, "--workers", "2", "--max-actions", "2")
    strip = ("wall_seconds", "selection_ms")
    a, b = (
        [{k: v for k, v in t.items() if k not in strip} for t in read_run(jar / o["run"]).trials]
        for o in (one, two)
    )
    for t in a + b:
        for step in t["steps"]:
            step.pop("selection_ms"), step.pop("update_ms")
    assert a == b


def test_bad_input(manip, jar, tmp_path):
    assert_bad_input(
        manip("simulate-tactile", *COMMON, "--uncertainty", "huge", cwd=jar), "--uncertainty"
    )
    assert_bad_input(manip("simulate-tactile", *COMMON, "--strategy", "guess", cwd=jar), "guess")
    assert_bad_input(manip("simulate-tactile", *COMMON, "--refine", "fine", cwd=jar), "--refine")
    assert manip("model-object", "peg", "--primitive", "box 0.05 0.05 0.1").returncode == 0
    assert_bad_input(
        manip("simulate-tactile", "--object", "peg", "--trials", "1"),
        "record-grasp peg --hand barrett",
    )
