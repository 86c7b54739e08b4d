"""`manip fit-sensing` and `manip fit-task` end to end on synthetic collect runs.

The runs are written through RunWriter with the record shapes of `manip collect` (see
docs/post-grasp-statistics.md), so these tests do not need the simulator.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_bad_input

from manipcli.errors import BadInput
from manipcli.postgrasp import synthetic as syn
from manipcli.postgrasp.action import ActionPredictor
from manipcli.postgrasp.io import runs_hash
from manipcli.runs.reader import read_run

FAST = ["--set", "fit.gp_optimise=80", "--set", "fit.task_gp_optimise=150"]


@pytest.fixture(scope="module")
def runs(tmp_path_factory) -> Path:
    d = tmp_path_factory.mktemp("postgrasp-runs")
    rng = np.random.default_rng(21)
    syn.write_run(d / "grasps.mcap", "collect-grasps", syn.grasp_records(320, rng))
    syn.write_run(d / "few.mcap", "collect-grasps", syn.grasp_records(12, rng, held=0.5))
    syn.write_run(d / "place.mcap", "collect-task", syn.task_records(260, rng, task="place"))
    return d


def sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_fit_sensing_then_fit_task_then_predict(manip, runs, tmp_path):
    r = manip(
        "fit-sensing",
        str(runs / "grasps.mcap"),
        "--out",
        "m/sensing",
        "--grid",
        "41x40",
        *FAST,
        "--json",
    )
    assert r.returncode == 0, r
    out = r.json()
    assert out["held"] == out["train"] + out["test"] and out["grasps"] == 320
    assert 200 < out["held"] < 320  # ~80% of the synthetic grasps hold a marker
    h = out["heldout"]
    assert h["n"] == out["test"] > 40
    # coverage on ~50 held-out grasps: loose, the tight check is in test_postgrasp_stats.py
    assert 0.25 <= h["coverage50"] <= 0.75 and 0.7 <= h["coverage90"] <= 1.0, h
    model = tmp_path / "m" / "sensing"
    meta = json.loads((model / "model.json").read_text())
    assert meta["kind"] == "sensing" and meta["schema_version"] == 1
    assert meta["input_hash"] == runs_hash([sha(runs / "grasps.mcap")]) == out["input_hash"]
    # the run file records one evaluated grasp per held-out grasp, and its input
    run = read_run(tmp_path / out["run"])
    assert run.command == "fit-sensing" and len(run.trials) == h["n"]
    assert {"loglik", "in_hdr50", "in_hdr90", "x_map"} <= set(run.trials[0])
    assert np.mean([t["in_hdr90"] for t in run.trials]) == pytest.approx(h["coverage90"])
    assert [i["role"] for i in run.inputs] == ["collect-grasps run"]

    r = manip("fit-task", str(runs / "place.mcap"), "--task", "place", *FAST, "--json")
    assert r.returncode == 0, r
    task = r.json()
    assert task["model"] == "models/task-place" and task["trials"] == 260
    stds = [p["mean_std"] for p in task["std_curve"]]
    assert stds[0] > stds[-1] and task["std_curve"][-1]["trials"] == 260
    assert task["phi_at_zero"] > 0.5  # the synthetic task succeeds 95% of the time at ε = 0

    predictor = ActionPredictor.load(model, tmp_path / "models" / "task-place")
    rng = np.random.default_rng(3)
    x = syn.sample_states(1, rng)
    choice = predictor.predict(syn.sample_readings(x, rng)[0])
    assert choice.grid_prob.shape == (41 * 40,) and 0 < choice.probability <= 1
    with pytest.raises(BadInput, match="kind 'task', not a sensing model"):
        ActionPredictor.load(tmp_path / "models" / "task-place", model)


def test_bad_inputs_are_one_line(manip, runs):
    assert_bad_input(manip("fit-sensing"), "no run files")
    syn.write_run(runs / "tactile.mcap", "simulate-tactile", [{"success": True}])
    assert_bad_input(
        manip("fit-sensing", str(runs / "tactile.mcap")),
        "simulate-tactile",
        "not a 'collect-grasps' or 'collect-task'",
    )
    assert_bad_input(manip("fit-sensing", str(runs / "few.mcap")), "held grasps", "min_grasps")
    assert_bad_input(
        manip("fit-task", str(runs / "grasps.mcap"), "--task", "place"), "not a 'collect-task'"
    )
    assert_bad_input(
        manip("fit-task", str(runs / "place.mcap"), "--task", "drop"), "no trials", "place"
    )


def test_fit_task_can_fit_the_papers_phi(manip, runs):
    """fit.task_condition = "none": φ(ε) alone, with no readings to compare against."""
    r = manip(
        "fit-task", str(runs / "place.mcap"), "--task", "place", "--set",
        "fit.task_condition=none", *FAST, "--json",
    )  # fmt: skip
    assert r.returncode == 0, r
    out = r.json()
    assert out["condition"] == "none" and out["uses_readings"] is False
    loo = out["loo_loglik"]
    assert loo[0] < 0 and loo[1] is None  # φ(ε; z) not fitted, nothing compared


def test_fit_sensing_takes_the_held_grasps_of_task_trials(manip, runs, tmp_path):
    """A task trial's held grasp is a sensing pair: the same (x, z) pairs recorded as task
    trials fit the same model as recorded as blind grasps, and the blind grasps counted
    are the task trials' attempts."""
    from manipcli.postgrasp.io import load_model

    grasps = read_run(runs / "grasps.mcap").trials
    held = [g for g in grasps if g["held"]]
    rng = np.random.default_rng(5)
    tasks = []
    for g in held:
        k = int(rng.integers(1, 5))  # k − 1 failed attempts before the held one
        tasks.append(
            {**syn.task_records(1, rng)[0], "z": g["z"], "x": g["x"], "attempts": k,
             "attempt_held": [0] * (k - 1) + [1]}
        )  # fmt: skip
    tasks.append({"task": "place", "held": False, "z": None, "x": None, "attempts": 10,
                  "attempt_held": [2] * 10, "success": None})  # fmt: skip
    syn.write_run(tmp_path / "t.mcap", "collect-task", tasks)
    fits = {}
    for name, files in {
        "grasps": [str(runs / "grasps.mcap")],
        "task": [str(tmp_path / "t.mcap")],
    }.items():
        r = manip("fit-sensing", *files, "--out", f"m/{name}", "--grid", "21x20", *FAST,
                  "--seed", "3", "--json")  # fmt: skip
        assert r.returncode == 0, r
        fits[name] = r.json()
    assert fits["task"]["held"] == fits["grasps"]["held"] == len(held)
    assert fits["task"]["grasps"] == sum(t["attempts"] for t in tasks)
    assert fits["task"]["heldout"] == fits["grasps"]["heldout"]
    a = load_model(tmp_path / "m" / "grasps", "sensing")[1]
    b = load_model(tmp_path / "m" / "task", "sensing")[1]
    assert set(a) == set(b) and all(np.array_equal(a[k], b[k]) for k in a)
    # both kinds together: the pairs of both
    r = manip("fit-sensing", str(runs / "grasps.mcap"), str(tmp_path / "t.mcap"), "--out",
              "m/both", "--grid", "21x20", *FAST, "--json")  # fmt: skip
    assert r.returncode == 0, r
    assert r.json()["held"] == 2 * len(held)
