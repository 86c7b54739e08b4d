"""The post-grasp loop in small, on the simulator: blind grasps, then the sensing model.

`manip collect grasps` and `manip collect task` (420 trials in all, pybullet; every task
trial's held grasp is a sensing pair too), then `manip fit-sensing` on both runs with half
of the held grasps held out: the posterior's 50 % and 90 % regions must hold the true
in-hand state of the held-out grasps about as often as they claim. The bounds allow the
binomial spread of ~90 held-out grasps (±0.1 at 50 %, ±0.06 at 90 %) and the
overconfidence docs/post-grasp.md measures at full size (31 % and 85 % on the report's
93 held-out grasps). Measured on these runs with four seeds of the split: 38–48 % and
74–88 %; on a 31×30 grid, too coarse for this posterior (its 50 % region 3 cells), 9 %.
"""

from __future__ import annotations

import json

import pytest

from manipcli.runs.reader import read_run

FAST = ["--set", "fit.gp_optimise=60", "--set", "fit.holdout=0.5"]


@pytest.fixture(scope="module")
def loop(tmp_path_factory):
    from analyse_helpers import cli

    work = tmp_path_factory.mktemp("postgrasp-loop")
    runs = []
    for name, args in (
        ("grasps", ["collect", "grasps", "--trials", "300"]),
        ("task", ["collect", "task", "--task", "drop", "--trials", "120"]),
    ):
        r = cli(*args, "--workers", "2", "--seed", "5", "--runs-dir", name, "-q", cwd=work,
                timeout=1800)  # fmt: skip
        assert r.returncode == 0, r.stderr
        (path,) = (work / name).glob("*.mcap")
        runs.append(read_run(path))
    r = cli("fit-sensing", *(str(p) for p in sorted(work.glob("*/*.mcap"))), "--out", "m/s",
            *FAST, "--json", "--runs-dir", "fit", cwd=work, timeout=600)  # fmt: skip
    assert r.returncode == 0, r.stderr
    return runs, json.loads(r.stdout)


def test_posterior_of_simulated_grasps_covers_the_true_state_about_as_claimed(loop) -> None:
    (grasps, task), fit = loop
    held = [t for run in (grasps, task) for t in run.trials if t["held"]]
    assert fit["held"] == len(held) >= 120
    assert fit["grasps"] == 300 + sum(t["attempts"] for t in task.trials)
    h = fit["heldout"]
    assert h["n"] == fit["test"] >= 60
    assert 0.25 <= h["coverage50"] <= 0.7, h
    assert 0.72 <= h["coverage90"] <= 1.0, h
    assert h["cells50"] >= 6  # the regions span enough cells for the coverage to mean much
    assert h["coverage90"] > h["coverage50"] + 0.2
