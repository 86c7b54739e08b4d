"""manip analyse of the post-grasp runs: calibration and thresholding of predicted runs
(paper Fig. 6), and the fit-sensing / fit-task figures.

Constructed records whose ECE and threshold curve are known by hand check the numbers;
real runs made by the commands (fit-sensing, fit-task, collect task --policy predicted)
check that the kinds read what the commands write.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from analyse_helpers import cli, predicted_runs

from manipcli.analysis import Options, analyse, load_runs, stats, write_outputs
from manipcli.analysis.kinds.collect import calibration_entry
from manipcli.postgrasp import calibration as cal
from manipcli.postgrasp import synthetic as syn
from manipcli.runs.reader import read_run

PNG = b"\x89PNG\r\n\x1a\n"


def record(task: str, predicted: float | None, success: bool | None, policy="predicted"):
    return {
        "task": task,
        "policy": policy,
        "held": success is not None,
        "predicted": predicted,
        "success": success,
        "failure": None if success else "task failed",
    }


def constructed_runs(folder: Path) -> Path:
    """drop: 100 grasps predicted 0.25 of which 50 succeed, 100 predicted 0.85 of which 85
    succeed, 10 not held: ECE = ½·|0.5 − 0.25| + ½·|0.85 − 0.85| = 0.125. place: observed
    equals predicted in every bin (ECE 0), and a perturb run that has no predictions."""
    folder.mkdir(parents=True, exist_ok=True)
    drop = (
        [record("drop", 0.25, i < 50) for i in range(100)]
        + [record("drop", 0.85, i < 85) for i in range(100)]
        + [record("drop", None, None) for _ in range(10)]
    )
    place = (
        [record("place", 0.1, i < 1) for i in range(10)]
        + [record("place", 0.52 if i % 2 else 0.58, i < 11) for i in range(20)]
        + [record("place", 0.9, i < 9) for i in range(10)]
    )
    perturb = [record("place", None, i < 10, policy="perturb") for i in range(30)]
    syn.write_run(folder / "drop.mcap", "collect-task", drop)
    syn.write_run(folder / "place.mcap", "collect-task", place)
    syn.write_run(folder / "perturb.mcap", "collect-task", perturb)
    return folder


def section_of(sections, kind: str):
    return next(s for s in sections if s.kind == kind)


# -- statistics -------------------------------------------------------------------------------


def test_binomial_mean_abs_deviation_by_hand_and_by_sampling():
    # n = 1, p = 0.3: |1 − 0.3|·0.3 + |0 − 0.3|·0.7 = 0.42; n = 2, p = ½: ½·0 + ½·½ = 0.25
    assert stats.binomial_mean_abs_deviation(1, 0.3) == pytest.approx(0.42)
    assert stats.binomial_mean_abs_deviation(2, 0.5) == pytest.approx(0.25)
    assert stats.binomial_mean_abs_deviation(0, 0.5) == 0.0
    rng = np.random.default_rng(3)
    k = rng.binomial(40, 0.2, 200_000)
    assert stats.binomial_mean_abs_deviation(40, 0.2) == pytest.approx(
        np.mean(np.abs(k / 40 - 0.2)), abs=1e-3
    )


def test_ece_of_a_calibrated_predictor_is_what_sampling_alone_gives():
    rng = np.random.default_rng(5)
    eces, expected = [], []
    for _ in range(150):
        p = rng.uniform(0.2, 0.9, 300)
        y = rng.random(300) < p  # calibrated by construction
        e = calibration_entry(p, y, Options())
        eces.append(e["ece"])
        expected.append(e["ece_if_calibrated"])
    # the binomial at each bin's mean slightly overstates a bin of spread predictions
    assert np.mean(eces) == pytest.approx(np.mean(expected), rel=0.1)
    # a predictor that is off by 0.15 everywhere is far outside that
    p = rng.uniform(0.3, 0.8, 300)
    off = calibration_entry(p, rng.random(300) < p - 0.15, Options())
    assert off["ece"] == pytest.approx(0.15, abs=0.04)
    assert off["ece"] > 2 * off["ece_if_calibrated"]


# -- constructed runs ---------------------------------------------------------------------------


def test_calibration_of_constructed_predicted_runs_is_known(tmp_path):
    sections = analyse(load_runs([str(constructed_runs(tmp_path / "runs"))]))
    section = section_of(sections, "collect-task")
    cal_by_task = section.data["calibration"]
    assert set(cal_by_task) == {"drop", "place"}  # the perturb run has no predictions
    drop, place = cal_by_task["drop"], cal_by_task["place"]
    assert drop["n"] == 200 and drop["successes"] == 135  # the 10 not held are not judged
    assert drop["ece"] == pytest.approx(0.125, abs=1e-12)
    assert place["n"] == 40 and place["ece"] == pytest.approx(0.0, abs=1e-12)
    b = drop["bins"]
    assert b["count"][2] == 100 and b["count"][8] == 100 and sum(b["count"]) == 200
    assert b["predicted"][2] == pytest.approx(0.25) and b["observed"][2] == pytest.approx(0.5)
    assert (b["lo"][2], b["hi"][2]) == pytest.approx(stats.wilson(50, 100))
    assert b["observed"][0] is None  # an empty bin
    c = drop["curve"]
    assert c["threshold"] == pytest.approx([0.25, 0.85])
    assert c["kept"] == pytest.approx([1.0, 0.5]) and c["n_kept"] == [200, 100]
    assert c["success_rate"] == pytest.approx([0.675, 0.85])
    assert c["recall"] == pytest.approx([1.0, 85 / 135])
    assert (c["lo"][1], c["hi"][1]) == pytest.approx(stats.wilson(85, 100))
    sampling = 0.5 * stats.binomial_mean_abs_deviation(100, 0.25)
    sampling += 0.5 * stats.binomial_mean_abs_deviation(100, 0.85)
    assert drop["ece_if_calibrated"] == pytest.approx(sampling)

    tables = {t.title: t for t in section.tables}
    thr = tables["collect-task: success rate as the abort threshold rises"]
    rows = {(r[0], r[1]): r for r in thr.rows}
    assert rows[("drop", "100%")][2] == "0.250" and rows[("drop", "50%")][2] == "0.850"
    assert rows[("drop", "25%")][4].startswith("85.0%")
    names = [f.name for f in section.figures]
    assert "collect-task-calibration" in names and "collect-task-threshold" in names

    exact = analyse(load_runs([str(tmp_path / "runs")]), Options(interval="clopper-pearson"))
    b = section_of(exact, "collect-task").data["calibration"]["drop"]["bins"]
    assert (b["lo"][2], b["hi"][2]) == pytest.approx(stats.clopper_pearson(50, 100))


def test_calibration_by_group_name_when_predicted_groups_differ_in_more_than_the_task(tmp_path):
    folder = constructed_runs(tmp_path / "runs")
    extra = [{**record("drop", 0.6, i < 6), "hand": "other"} for i in range(10)]
    syn.write_run(folder / "other.mcap", "collect-task", extra)
    section = section_of(analyse(load_runs([str(folder)])), "collect-task")
    keys = set(section.data["calibration"])
    assert {"task=drop, hand=other", "task=place, hand=None"} <= keys
    assert all(e["task"] in ("drop", "place") for e in section.data["calibration"].values())


def test_json_report_and_plots_of_the_calibration(tmp_path):
    constructed_runs(tmp_path / "runs")
    r = cli("analyse", "runs", "--json", "--plots", "figs", "--report", "r.md", "-q", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    entry = out["kinds"]["collect-task"]["calibration"]["drop"]
    assert entry["ece"] == pytest.approx(0.125) and entry["curve"]["kept"] == [1.0, 0.5]
    for name in ("collect-task-calibration", "collect-task-threshold"):
        png = tmp_path / "figs" / f"{name}.png"
        assert png.read_bytes().startswith(PNG)
        assert f"figs/{name}.png" in (tmp_path / "r.md").read_text()
    text = (tmp_path / "r.md").read_text()
    assert "calibration of the predicted success" in text and "| drop | 200 |" in text
    # the results script's closing table reads this JSON
    (tmp_path / "a.json").write_text(r.stdout)
    script = Path(__file__).resolve().parents[1] / "examples" / "postgrasp" / "compare_paper.py"
    table = subprocess.run(
        [sys.executable, str(script), str(tmp_path / "a.json")],
        capture_output=True,
        text=True,
        check=True,
    ).stdout
    rows = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()}
    report = tmp_path / "r.md"
    subprocess.run([sys.executable, str(script), str(tmp_path / "a.json"), str(report)], check=True)
    text = report.read_text()
    assert text.index("## Comparison with the paper") < text.index("## Provenance")
    assert "| 200 | 68% [" in rows["drop"] and "0.125 (above target)" in rows["drop"]
    assert "| 85% [" in rows["drop"]  # the top half and quarter: the 0.85 grasps
    assert "| 40 |" in rows["place"] and "0.000" in rows["place"]
    assert "| 0 | – |" in rows["insert"]
    sections = analyse(load_runs([str(tmp_path / "runs")]))
    write_outputs(sections, report=tmp_path / "r.html")
    html = (tmp_path / "r.html").read_text()
    assert html.count("data:image/png;base64,") >= 2 and "ECE" in html


# -- real runs ----------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def real(tmp_path_factory) -> Path:
    return predicted_runs(tmp_path_factory) / "runs"


def test_predicted_runs_made_by_collect_task_are_calibrated_in_analyse(real):
    (path,) = sorted(real.glob("*collect-task*.mcap"))
    trials = read_run(path).trials
    judged = [t for t in trials if t["success"] is not None]
    sections = analyse(load_runs([str(real)]))
    section = section_of(sections, "collect-task")
    if not judged:  # no grasp held in any trial: nothing to calibrate, and no entry
        assert "calibration" not in section.data
        return
    entry = section.data["calibration"]["drop"]
    p = np.array([t["predicted"] for t in judged])
    y = np.array([t["success"] for t in judged], dtype=float)
    assert entry["n"] == len(judged) and entry["successes"] == int(y.sum())
    assert entry["ece"] == pytest.approx(cal.expected_calibration_error(p, y))
    assert entry["mean_predicted"] == pytest.approx(p.mean())
    assert entry["curve"]["kept"][0] == 1.0
    assert entry["curve"]["success_rate"][0] == pytest.approx(y.mean())
    assert entry["curve"]["threshold"][-1] == pytest.approx(p.max())


def test_fit_runs_show_their_held_out_figures_and_std_curve(real, tmp_path):
    (sensing,) = sorted(real.glob("*fit-sensing*.mcap"))
    (task,) = sorted(real.glob("*fit-task*.mcap"))
    sections = analyse(load_runs([str(real)]))
    fs = section_of(sections, "fit-sensing").data["models"][0]
    run = read_run(sensing)
    assert fs["heldout"]["loglik"] == pytest.approx(run.summary["heldout"]["loglik"])
    for key in ("hdr50", "hdr90"):
        flags = [t[f"in_{key}"] for t in run.trials]
        c = fs["coverage"][key]
        assert c["n"] == len(flags) == run.summary["test"] and c["inside"] == sum(flags)
        assert c["rate"] == pytest.approx(run.summary["heldout"][f"coverage{key[3:]}"], abs=1e-6)
        assert tuple(c["ci"]) == pytest.approx(stats.wilson(sum(flags), len(flags)))
    ft = section_of(sections, "fit-task").data
    run = read_run(task)
    assert ft["std_curve"]["drop"] == [
        {k: t[k] for k in ("trials", "mean_std", "mean_phi")} for t in run.trials
    ]
    assert ft["models"][0]["mean_std"] == pytest.approx(run.summary["mean_std"])
    written = write_outputs(sections, plots_dir=tmp_path / "figs")
    names = {Path(p).stem for p in written["figures"]}
    assert {"fit-sensing-coverage", "fit-task-std"} <= names


def test_all_failures_or_all_successes_draw_and_bound_their_rates(tmp_path):
    from manipcli.analysis import plots

    folder = tmp_path / "runs"
    folder.mkdir()
    rng = np.random.default_rng(2)
    for task, ok in (("insert", False), ("drop", True)):
        recs = [record(task, float(p), ok) for p in rng.uniform(0.02, 0.3, 37)]
        syn.write_run(folder / f"{task}.mcap", "collect-task", recs)
    section = section_of(analyse(load_runs([str(folder)])), "collect-task")
    for task, rate in (("insert", 0.0), ("drop", 1.0)):
        e = section.data["calibration"][task]
        c, b = e["curve"], e["bins"]
        assert all(r == rate for r in c["success_rate"])
        assert all(lo <= rate <= hi for lo, hi in zip(c["lo"], c["hi"], strict=True))
        for n, obs, lo, hi in zip(b["count"], b["observed"], b["lo"], b["hi"], strict=True):
            assert (obs is None) == (n == 0) and (n == 0 or lo <= obs <= hi)
    for figure in section.figures:
        assert plots.render(figure, dpi=40).startswith(PNG)


def test_task_trials_grasps_are_counted_as_blind_grasps(tmp_path):
    """The singulation table of task runs: held trials per grasp attempt, with the empty
    and several counts from each trial's ``attempt_held`` (numbers known by hand)."""
    folder = tmp_path / "runs"
    folder.mkdir()
    recs = []
    # 30 trials held on the 3rd attempt after one empty and one double grasp, 10 held at
    # once, 5 never held in 4 attempts (all empty): 30·3 + 10 + 5·4 = 120 grasps, 40 held
    for _ in range(30):
        recs.append({**record("place", None, True, "perturb"), "attempts": 3,
                     "attempt_held": [0, 2, 1]})  # fmt: skip
    for _ in range(10):
        recs.append({**record("place", None, False, "perturb"), "attempts": 1,
                     "attempt_held": [1]})  # fmt: skip
    for _ in range(5):
        recs.append({**record("place", None, None, "perturb"), "attempts": 4,
                     "attempt_held": [0, 0, 0, 0]})  # fmt: skip
    syn.write_run(folder / "place.mcap", "collect-task", recs)
    section = section_of(analyse(load_runs([str(folder)])), "collect-task")
    (entry,) = section.data["singulation"].values()
    assert entry == {"grasps": 120, "held": 40, "rate": pytest.approx(1 / 3), "empty": 50,
                     "multiple": 30}  # fmt: skip
    table = next(t for t in section.tables if "blind grasps" in t.title)
    assert table.rows[0][1] == "120" and table.rows[0][3:] == ["50", "30"]
