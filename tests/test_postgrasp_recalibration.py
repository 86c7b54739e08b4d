"""Recalibrating a task model's predictions from predicted trials (`fit-task --calibrate`).

The predicted trials are synthetic: grasps, readings, actions and raw predictions from a
predictor fitted on synthetic runs, and outcomes drawn from a known increasing map of the
raw prediction, steeper than the identity (a predictor that ranks grasps but whose
probabilities are compressed, as the simulated tasks' are: docs/post-grasp.md).
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from cli_helpers import assert_bad_input

from manipcli.errors import BadInput
from manipcli.postgrasp import synthetic as syn
from manipcli.postgrasp.action import ActionPredictor
from manipcli.postgrasp.calibration import (
    Recalibration,
    crossfit_ece,
    expected_calibration_error,
)
from manipcli.postgrasp.io import arrays_sha256

FAST = ["--set", "fit.gp_optimise=60", "--set", "fit.task_gp_optimise=120"]
#: the outcomes' true map of the raw prediction (a, b, c of ``Recalibration``)
TRUE_MAP = (4.0, 2.0, 1.0)


def _beta_data(n: int, abc: tuple[float, float, float], seed: int):
    """Predictions uniform in [0.02, 0.98], outcomes from the beta map ``abc`` of them."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(0.02, 0.98, n)
    y = rng.random(n) < Recalibration(*abc)(p)
    return p, y


def test_fit_recovers_a_known_map_and_keeps_the_order():
    p, y = _beta_data(20000, (3.0, 1.0, 0.5), seed=1)
    recal = Recalibration.fit(p, y)
    assert recal.to_array() == pytest.approx([3.0, 1.0, 0.5], abs=0.15)
    q = recal(p)
    assert np.all(np.diff(q[np.argsort(p)]) >= 0)  # increasing: no ranking changes
    assert expected_calibration_error(p, y) > 0.08  # the raw predictions are off
    assert expected_calibration_error(q, y) < 0.02
    # judged on trials it was not fitted on, the map does as well
    assert crossfit_ece(p, y, seed=3) < 0.02
    assert Recalibration.from_array(recal.to_array()) == recal
    # Platt scaling is the case a = b: such data give a ≈ b
    p, y = _beta_data(200_000, (2.0, 2.0, -0.7), seed=4)
    a, b, _ = Recalibration.fit(p, y).to_array()
    assert a == pytest.approx(b, abs=0.15) and a == pytest.approx(2.0, abs=0.15)


def test_fit_keeps_the_map_increasing_or_refuses():
    # outcomes that fall with the prediction at the high end: the coefficient that would
    # make the map decrease is fixed at 0
    p, y = _beta_data(5000, (2.0, 0.0, 0.0), seed=5)
    y = np.where(p > 0.9, False, y)
    recal = Recalibration.fit(p, y)
    assert recal.a >= 0 and recal.b >= 0
    assert np.all(np.diff(recal(np.linspace(0.01, 0.99, 99))) > 0)
    rng = np.random.default_rng(2)
    p = rng.uniform(0.02, 0.98, 500)
    y = rng.random(500) < 1 - p  # higher predictions succeed less
    with pytest.raises(ValueError, match="do not rank"):
        Recalibration.fit(p, y)
    with pytest.raises(ValueError, match="both successes and failures"):
        Recalibration.fit(p, np.ones_like(p, dtype=bool))
    with pytest.raises(ValueError, match="a, b ≥ 0"):
        Recalibration.from_array([-1.0, 1.0, 0.0])


def _manip_in(cwd: Path, *args: str) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if not k.startswith("MANIP_")}
    return subprocess.run(
        [sys.executable, "-m", "manipcli", *args], cwd=cwd, env=env, capture_output=True,
        text=True, timeout=600,
    )  # fmt: skip


@pytest.fixture(scope="module")
def fitted(tmp_path_factory):
    """Models fitted once for the module (sensing, task)."""
    d = tmp_path_factory.mktemp("recalibration")
    rng = np.random.default_rng(31)
    syn.write_run(d / "g.mcap", "collect-grasps", syn.grasp_records(320, rng))
    syn.write_run(d / "t.mcap", "collect-task", syn.task_records(300, rng, task="place"))
    for args in (
        ["fit-sensing", "g.mcap", "--out", "m/s", "--grid", "31x30"],
        ["fit-task", "t.mcap", "--task", "place", "--out", "m/t"],
    ):  # fmt: skip
        r = _manip_in(d, *args, *FAST, "-q")
        assert r.returncode == 0, r.stderr
    return d


def _predicted_run(d: Path, name: str, predictor, n: int, seed: int, task_model: Path) -> Path:
    rng = np.random.default_rng(seed)
    records = syn.task_records(n, rng, task="place", policy="predicted", predictor=predictor)
    truth = Recalibration(*TRUE_MAP)
    for rec in records:
        rec["success"] = bool(rng.random() < truth(rec["predicted_raw"]))
    summary = {
        "task": "place",
        "policy": "predicted",
        "sensing_model_sha256": arrays_sha256(d / "m" / "s"),
        "task_model_sha256": arrays_sha256(task_model),
    }
    return syn.write_run(d / name, "collect-task", records, seed=seed, summary=summary)


def _raw(records_path: Path) -> np.ndarray:
    from manipcli.runs.reader import read_run

    return np.array([t["predicted_raw"] for t in read_run(records_path).trials if t["held"]])


def _ece(records_path: Path, field: str) -> float:
    from manipcli.runs.reader import read_run

    trials = [t for t in read_run(records_path).trials if t["success"] is not None]
    p = np.array([t[field] for t in trials])
    y = np.array([t["success"] for t in trials])
    return expected_calibration_error(p, y)


def test_calibrate_maps_the_predictions_and_keeps_the_actions(manip, fitted):
    d = fitted
    raw = ActionPredictor.load(d / "m" / "s", d / "m" / "t")
    _predicted_run(d, "cal.mcap", raw, 400, seed=5, task_model=d / "m" / "t")
    r = manip("fit-task", str(d / "cal.mcap"), "--task", "place", "--calibrate",
              str(d / "m" / "t"), "--json")  # fmt: skip
    assert r.returncode == 0, r
    out = r.json()
    assert out["model"] == str(d / "m" / "t-calibrated") and out["trials"] > 300
    # the fitted map is close to the true one where the predictions lie
    qs = np.quantile(_raw(d / "cal.mcap"), [0.1, 0.5, 0.9])
    assert Recalibration(*out["map"])(qs) == pytest.approx(Recalibration(*TRUE_MAP)(qs), abs=0.1)
    # on trials it was not fitted on, the map is about as calibrated as sampling allows:
    # the ECE of outcomes drawn from the true map at the same predictions
    truth = Recalibration(*TRUE_MAP)(_raw(d / "cal.mcap"))
    rng = np.random.default_rng(3)
    floor = np.mean([expected_calibration_error(truth, rng.random(len(truth)) < truth)
                     for _ in range(200)])  # fmt: skip
    assert out["ece_crossfit"] < min(out["ece_raw"], floor + 0.02), (out, floor)

    cal = ActionPredictor.load(d / "m" / "s", d / "m" / "t-calibrated")
    rng = np.random.default_rng(9)
    for z in syn.sample_readings(syn.sample_states(5, rng), rng):
        a, b = raw.predict(z), cal.predict(z)
        assert np.array_equal(a.p, b.p)  # the same best action
        assert b.raw_probability == pytest.approx(a.probability, abs=1e-12)
        assert b.probability == pytest.approx(float(cal.calibration(a.probability)), abs=1e-12)

    # fresh predicted trials of the recalibrated predictor: calibrated, where the raw
    # predictions of the very same trials are not
    fresh = _predicted_run(d, "val.mcap", cal, 400, seed=6, task_model=d / "m" / "t-calibrated")
    assert _ece(fresh, "predicted") < 0.6 * _ece(fresh, "predicted_raw")

    # analyse reports both
    r = manip("analyse", str(fresh), "--json")
    assert r.returncode == 0, r
    entry = r.json()["kinds"]["collect-task"]["calibration"]["place"]
    assert entry["ece"] == pytest.approx(_ece(fresh, "predicted"))
    assert entry["ece_raw"] == pytest.approx(_ece(fresh, "predicted_raw"))


def test_calibrate_bad_inputs(manip, fitted, tmp_path):
    d = fitted
    raw = ActionPredictor.load(d / "m" / "s", d / "m" / "t")
    other = _predicted_run(d, "other.mcap", raw, 60, seed=7, task_model=d / "m" / "s")
    assert_bad_input(
        manip("fit-task", str(other), "--task", "place", "--calibrate", str(d / "m" / "t")),
        "was not made with the task model",
    )
    assert_bad_input(
        manip("fit-task", str(d / "t.mcap"), "--task", "place", "--calibrate", str(d / "m" / "t")),
        "not a --policy predicted run",
    )
    own = _predicted_run(d, "own.mcap", raw, 200, seed=8, task_model=d / "m" / "t")
    r = manip("fit-task", str(own), "--task", "place", "--calibrate", str(d / "m" / "t"),
              "--out", str(tmp_path / "tc"))  # fmt: skip
    assert r.returncode == 0, r
    assert_bad_input(
        manip("fit-task", str(own), "--task", "place", "--calibrate", str(tmp_path / "tc")),
        "already recalibrated",
    )
    # a recalibrated model holds for the sensing model it was calibrated with
    r = manip("fit-sensing", str(d / "g.mcap"), "--out", str(tmp_path / "s2"), "--grid",
              "21x20", *FAST)  # fmt: skip
    assert r.returncode == 0, r
    with pytest.raises(BadInput, match="recalibrated with another sensing model"):
        ActionPredictor.load(tmp_path / "s2", tmp_path / "tc")
