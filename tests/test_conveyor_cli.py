"""``manip simulate-conveyor``: a short dynamic run end to end, its run file, its errors."""

import json

import jsonschema
import pytest
from cli_helpers import assert_bad_input
from mcap.reader import make_reader

from manipcli.cli.simulate_conveyor import summarize, wilson
from manipcli.runs import schemas
from manipcli.runs.reader import read_run

SMALL = ("--set", "conveyor.image_width=320", "--set", "conveyor.image_height=240")


def test_short_dynamic_run_picks_from_the_moving_belt(manip, tmp_path):
    """One candlestick on the belt at 0.33 m/s, seen only by the rendered camera."""
    r = manip(
        "simulate-conveyor",
        "--mode",
        "dynamic",
        "--picks",
        "1",
        "--objects",
        "candlestick",
        "--workers",
        "1",
        *SMALL,
        "--json",
    )
    assert r.returncode == 0, r
    out = r.json()
    assert out["picks"] == 1 and out["mode"] == "dynamic" and out["planner"] == "ompl"
    assert out["successes"] + sum(out["failures"].values()) == 1
    # it was seen, tracked and planned for: perception from rendered frames only
    assert out["perception_ms"]["mean"] > 0
    assert out["localization_error_mm"]["mean"] < 5.0
    assert out["belt_speed_estimate"]["mean"] == pytest.approx(0.33, rel=0.05)
    assert out["planning_ms"]["median"] is not None
    assert out["failures"]["not_detected"] == 0
    run = read_run(tmp_path / out["run"])
    (trial,) = run.trials
    rec = trial
    assert rec["object"] == "candlestick" and rec["attempts"]
    # the chosen pick passed the paper's test t_pred > t_now + d_pregrasp + d_grasp
    chosen = [a for a in rec["attempts"] if a.get("feasible")]
    assert (
        chosen
        and chosen[0]["t_pred"] > chosen[0]["t"] + chosen[0]["d_pregrasp"] + chosen[0]["d_grasp"]
    )
    # the hand reached the grasp pose within a few ms of the predicted arrival
    assert abs(rec["timing_error_ms"]) < 20.0
    counts = {}
    with open(tmp_path / out["run"], "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            data = json.loads(message.data)
            if schema.name.startswith("foxglove."):
                jsonschema.validate(data, schemas.schema(schema.name))
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    assert counts.get("/conveyor/cloud", 0) >= 1
    assert counts.get("/conveyor/tracks", 0) >= 3
    assert counts.get("/conveyor/plan", 0) == 1
    # manip analyse reads the run back with the command's own figures
    a = manip("analyse", out["run"], "--json")
    assert a.returncode == 0, a
    section = a.json()["kinds"]["simulate-conveyor"]
    (group,) = section["groups"]
    assert (group["n"], group["successes"]) == (1, out["successes"])
    (figures,) = section["figures"]
    for key in ("ci95", "seconds_per_pick", "perception_ms", "planning_ms", "failures"):
        assert figures[key] == out[key], key
    (obj,) = section["by_object"]
    assert obj["object"] == "candlestick"
    assert obj["localization_error_mm"]["mean"] == pytest.approx(
        out["localization_error_mm"]["mean"], abs=1e-3
    )


def test_bad_inputs_are_one_line_errors(manip):
    assert_bad_input(manip("simulate-conveyor", "--mode", "sideways"), "mode", "sideways")
    assert_bad_input(
        manip("simulate-conveyor", "--planner", "nosuch", "--picks", "1"), "planner", "nosuch"
    )
    assert_bad_input(
        manip("simulate-conveyor", "--planner", "ompl:Dijkstra", "--picks", "1"), "Dijkstra"
    )
    assert_bad_input(manip("simulate-conveyor", "--objects", "unicorn", "--picks", "1"), "unicorn")
    place = ("--set", "conveyor.place_planner=nosuch", "--picks", "1")
    assert_bad_input(manip("simulate-conveyor", *place), "planner", "nosuch")


def test_summary_figures_from_records():
    recs = [
        {
            "object": "a",
            "outcome": "success",
            "cause": None,
            "seconds": 6.0,
            "perception_ms": [10.0, 20.0],
            "planning_ms": [5.0],
            "localization_error_mm": [1.0],
            "belt_speed_estimate": 0.33,
        },
        {
            "object": "b",
            "outcome": "failure",
            "cause": "bounced",
            "seconds": 3.0,
            "perception_ms": [30.0],
            "planning_ms": [15.0, 25.0],
            "localization_error_mm": [3.0],
            "belt_speed_estimate": 0.32,
        },
    ]
    s = summarize(recs)
    assert s["picks"] == 2 and s["successes"] == 1 and s["success_rate"] == 0.5
    assert s["seconds_per_pick"] == 6.0  # successful picks only
    assert s["perception_ms"]["mean"] == 20.0 and s["perception_ms"]["max"] == 30.0
    assert s["perception_ms"]["per_object"] == {"a": 15.0, "b": 30.0}
    assert s["planning_ms"]["median"] == 15.0
    assert s["localization_error_mm"]["mean"] == 2.0
    assert s["failures"]["bounced"] == 1 and s["failures"]["dropped"] == 0
    lo, hi = wilson(95, 100)
    assert lo < 0.95 < hi and 0.88 < lo < 0.9
