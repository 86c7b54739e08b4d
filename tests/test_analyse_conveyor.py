"""manip analyse on simulate-conveyor runs: mode × planner groups, the run figures, failures
by cause, localization by object, and the plots the conveyor report needs.

The runs are synthetic (RunWriter, records shaped as ``manipcli.sim.conveyor_episode``
writes them, with random values); a real run is analysed in test_conveyor_cli.py.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from analyse_helpers import writer

from manipcli.analysis import Options, analyse, load_runs, write_outputs
from manipcli.sim.conveyor_episode import CAUSES

PNG = b"\x89PNG\r\n\x1a\n"
OBJECTS = ["candlestick", "tallbottle", "shoe"]


def conveyor_run(folder: Path, mode: str, planner: str, picks: int, seed: int) -> list[dict]:
    """A simulate-conveyor-like run of ``picks`` picks; its records."""
    rng = np.random.default_rng(seed)
    speed = 0.0 if mode == "static" else 0.33
    config = {
        "seed": 0,
        "conveyor": {
            "planner": planner,
            "belt_speed": 0.33,
            "planning_time": 0.5 if planner == "arastar" else 0.2,
        },
    }
    argv = ["--mode", mode, "--planner", planner, "--picks", str(picks)]
    w = writer(folder, "simulate-conveyor", argv, config)
    records = []
    for i in range(picks):
        ok = bool(rng.uniform() < 0.7)
        rec = {
            "object": OBJECTS[i % len(OBJECTS)],
            "mode": mode,
            "planner": planner,
            "belt_speed": speed,
            "outcome": "success" if ok else "failure",
            "cause": None if ok else str(rng.choice(CAUSES)),
            "perception_ms": [float(x) for x in rng.gamma(3.0, 4.0, int(rng.integers(3, 30)))],
            "planning_ms": [float(x) for x in rng.gamma(2.0, 20.0, int(rng.integers(1, 3)))],
            "localization_error_mm": [float(x) for x in rng.gamma(2.0, 0.6, 5)],
            "belt_speed_estimate": float(speed + rng.normal(0, 0.003)),
            "seconds": float(rng.uniform(5, 9)),
            "place": {"planning_ms": float(rng.uniform(50, 200))},
            "timing_error_ms": float(rng.normal(0, 3)),
        }
        records.append(rec)
        w.trial(i, rec, "manip.Trial")
    w.finish(0, {"mode": mode, "planner": planner, "picks": picks})
    return records


@pytest.fixture
def conditions(tmp_path):
    runs = tmp_path / "runs"
    made = {}
    for k, (mode, planner) in enumerate(
        [("static", "ompl"), ("static", "arastar"), ("dynamic", "ompl"), ("dynamic", "arastar")]
    ):
        made[(mode, planner)] = conveyor_run(runs / f"{mode}-{planner}", mode, planner, 12, k)
    return runs, made


def test_groups_are_mode_by_planner_with_the_run_figures(conditions, tmp_path):
    runs, made = conditions
    (section,) = analyse(load_runs([str(runs)]), Options())
    data = section.data
    assert section.kind == "simulate-conveyor"
    # objects pooled; belt speed (from the mode) and planning time (per planner) are notes
    assert data["keys"] == ["mode", "planner"]
    assert any(n.startswith("belt_speed follows") for n in section.notes)
    assert any(n.startswith("conveyor.planning_time follows") for n in section.notes)
    by_label = {(g["label"]["mode"], g["label"]["planner"]): g for g in data["groups"]}
    assert set(by_label) == set(made)
    for cond, recs in made.items():
        g = by_label[cond]
        ok = [r for r in recs if r["outcome"] == "success"]
        assert (g["n"], g["successes"]) == (len(recs), len(ok))
        assert g["ci"][0] <= g["success_rate"] <= g["ci"][1]
        causes = {}
        for r in recs:
            if r["cause"]:
                causes[r["cause"]] = causes.get(r["cause"], 0) + 1
        assert g["failures"] == dict(sorted(causes.items(), key=lambda kv: (-kv[1], kv[0])))
        # the pipeline's timings only, pooled over every frame and planner call
        assert list(g["timings"]) == [
            "perception_ms",
            "planning_ms",
            "place.planning_ms",
            "seconds",
        ]
        assert g["timings"]["perception_ms"]["n"] == sum(len(r["perception_ms"]) for r in recs)
    figures = {(f["label"]["mode"], f["label"]["planner"]): f for f in data["figures"]}
    for cond, recs in made.items():
        f = figures[cond]
        ok = [r for r in recs if r["outcome"] == "success"]
        assert f["seconds_per_pick"] == pytest.approx(np.mean([r["seconds"] for r in ok]), abs=1e-3)
        plan = [v for r in recs for v in r["planning_ms"]]
        assert f["planning_ms"]["median"] == pytest.approx(np.median(plan), abs=1e-3)
        speeds = [r["belt_speed_estimate"] for r in recs]
        assert f["belt_speed_estimate"]["mean"] == pytest.approx(np.mean(speeds), abs=1e-3)
    # the two comparisons the paper makes: planners in one mode, modes with one planner
    compared = {(c["key"], tuple(c["same"].values())) for c in data["comparisons"]}
    assert compared == {
        ("mode", ("arastar",)),
        ("mode", ("ompl",)),
        ("planner", ("dynamic",)),
        ("planner", ("static",)),
    }


def test_localization_by_object_and_the_report(conditions, tmp_path):
    runs, made = conditions
    (section,) = analyse(load_runs([str(runs)]), Options())
    rows = {
        (o["object"], o["label"]["mode"], o["label"]["planner"]): o
        for o in section.data["by_object"]
    }
    for (mode, planner), recs in made.items():
        for name in OBJECTS:
            mine = [r for r in recs if r["object"] == name]
            o = rows[(name, mode, planner)]
            loc = [v for r in mine for v in r["localization_error_mm"]]
            assert o["picks"] == len(mine)
            assert o["successes"] == sum(r["outcome"] == "success" for r in mine)
            assert o["localization_error_mm"]["mean"] == pytest.approx(np.mean(loc))
    titles = [t.title for t in section.tables]
    assert any("failures by cause" in t for t in titles)
    assert any("run figures" in t for t in titles)
    assert any("against the paper" in t for t in titles)
    assert any("by object" in t for t in titles)
    report = tmp_path / "report" / "results.md"
    written = write_outputs([section], report=report)
    names = {Path(p).name for p in written["figures"]}
    assert {
        "simulate-conveyor-success.png",
        "simulate-conveyor-failures.png",
        "simulate-conveyor-timings.png",
        "simulate-conveyor-localization.png",
    } <= names
    assert all(Path(p).read_bytes().startswith(PNG) for p in written["figures"])
    text = report.read_text()
    assert "localization error by object" in text and "| dynamic | arastar |" in text


def test_by_object_splits_the_groups(conditions):
    runs, _ = conditions
    (section,) = analyse(load_runs([str(runs)]), Options(by=("mode", "planner", "object")))
    assert section.data["keys"] == ["mode", "planner", "object"]
    assert len(section.data["groups"]) == 4 * len(OBJECTS)
