"""`manip collect task --policy predicted` with models fitted by fit-sensing / fit-task.

The models are fitted on synthetic collect runs (``manipcli.postgrasp.synthetic``), small
and coarse: this checks the wiring (z in, the predictor's best p and probability out,
recorded per trial), not the quality of the prediction.
"""

from __future__ import annotations

import numpy as np
import pytest

from manipcli.postgrasp import synthetic as syn
from manipcli.postgrasp.action import ActionPredictor
from manipcli.runs.reader import read_run

FAST = ["--set", "fit.gp_optimise=40", "--set", "fit.task_gp_optimise=60"]


def test_predicted_policy_records_the_predictors_choice(manip, tmp_path) -> None:
    rng = np.random.default_rng(8)
    syn.write_run(tmp_path / "g.mcap", "collect-grasps", syn.grasp_records(160, rng))
    syn.write_run(tmp_path / "t.mcap", "collect-task", syn.task_records(120, rng, task="drop"))
    r = manip("fit-sensing", "g.mcap", "--out", "m/s", "--grid", "21x20", *FAST, "--json")
    assert r.returncode == 0, r
    r = manip("fit-task", "t.mcap", "--task", "drop", "--out", "m/t", *FAST, "--json")
    assert r.returncode == 0, r
    r = manip(
        "collect", "task", "--task", "drop", "--policy", "predicted", "--sensing-model", "m/s",
        "--task-model", "m/t", "--trials", "2", "--workers", "1", "--json",
    )  # fmt: skip
    assert r.returncode == 0, r
    assert r.json()["policy"] == "predicted"
    predictor = ActionPredictor.load(tmp_path / "m" / "s", tmp_path / "m" / "t")
    trials = read_run(tmp_path / r.json()["run"]).trials
    assert trials and all(t["policy"] == "predicted" for t in trials)
    for t in trials:
        if not t["held"]:
            assert t["predicted"] is None and t["success"] is None
            continue
        choice = predictor.predict(np.array(t["z"]))  # the same z gives the same choice
        assert t["p"] == pytest.approx(list(choice.p), abs=1e-9)
        assert t["predicted"] == pytest.approx(choice.probability, abs=1e-9)
        assert isinstance(t["success"], bool)
