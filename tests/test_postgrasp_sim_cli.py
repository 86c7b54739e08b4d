"""`manip collect grasps|task` end to end: record shapes, worker independence, bad input."""

from __future__ import annotations

import math

import numpy as np
import pytest
from cli_helpers import assert_bad_input

# ------------------------------------------------------------------ CLI


def test_collect_grasps_records_follow_the_contract_for_any_worker_count(manip, tmp_path):
    from manipcli.runs.reader import read_run

    runs = []
    for workers in ("1", "2"):
        r = manip(
            "collect", "grasps", "--trials", "3", "--workers", workers, "--seed", "4", "--json"
        )
        assert r.returncode == 0, r
        out = r.json()
        assert out["state"]["names"] == ["r", "theta"]
        assert out["state"]["theta_period"] == pytest.approx(math.pi)
        runs.append(read_run(tmp_path / out["run"]))
    assert runs[0].command == "collect-grasps"
    a, b = runs[0].trials, runs[1].trials
    assert a == b  # same seed, any number of workers: the same records
    for rec in a:
        assert set(rec) >= {"held", "n_held", "z", "x", "failure"}
        assert rec["held"] == (rec["n_held"] == 1)
        assert len(rec["z"]) == 3
        assert (rec["x"] is None) != rec["held"]


def test_collect_task_records_follow_the_contract(manip, tmp_path):
    from manipcli.runs.reader import read_run

    r = manip(
        "collect", "task", "--task", "drop", "--trials", "2", "--perturb", "0.01,0.2",
        "--workers", "1", "--json",
    )  # fmt: skip
    assert r.returncode == 0, r
    run = read_run(tmp_path / r.json()["run"])
    assert run.command == "collect-task"
    for rec in run.trials:
        assert rec["task"] == "drop" and rec["policy"] == "perturb" and rec["predicted"] is None
        # one entry per grasp attempt; the trial stops at the first that holds one marker
        counts = rec["attempt_held"]
        assert len(counts) == rec["attempts"] >= 1 and counts[-1] == rec["n_held"]
        assert 1 not in counts[:-1]
        if rec["held"]:
            assert isinstance(rec["success"], bool)
            eps = np.array(rec["eps"])
            assert abs(eps[0]) <= 0.01 + 1e-9 and abs(eps[1]) <= 0.2 + 1e-9
            from manipcli.postgrasp.state import difference

            diff = difference(np.array(rec["p"]), np.array(rec["x"]))
            assert diff == pytest.approx(eps, abs=1e-9)
        else:
            assert rec["success"] is None


@pytest.mark.parametrize(
    "args, words",
    [
        (["--task", "juggle"], ["juggle", "task"]),
        (["--task", "place", "--perturb", "0.01"], ["--perturb"]),
        (["--task", "place", "--perturb", "x,0.2"], ["--perturb"]),
        (["--task", "place", "--perturb", "0.01,-1"], ["--perturb"]),
        (["--task", "place", "--policy", "guess"], ["policy"]),
        (["--task", "place", "--policy", "predicted"], ["--sensing-model"]),
        (
            ["--task", "place", "--policy", "predicted", "--sensing-model", "nope",
             "--task-model", "nope"],
            ["nope", "does not exist"],
        ),
        (["--task", "place", "--trials", "0"], ["--trials"]),
    ],
)  # fmt: skip
def test_collect_task_bad_input_is_one_line_and_exit_2(manip, args, words) -> None:
    assert_bad_input(manip("collect", "task", *args), *words)
