"""`manip record-grasp` end to end: sampling, verification in pybullet, the database, runs."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import jsonschema
import numpy as np
import pytest
from cli_helpers import assert_bad_input
from mcap.reader import make_reader

from manipcli.runs import schemas
from manipcli.runs.reader import read_run


def validate_run_file(path):
    """Every message opens with the stock reader; spatial ones validate against Foxglove."""
    counts = {}
    with open(path, "rb") as f:
        for schema, channel, message in make_reader(f).iter_messages():
            data = json.loads(message.data)
            jsonschema.validate(data, json.loads(schema.data))
            if schema.name.startswith("foxglove."):
                jsonschema.validate(data, schemas.schema(schema.name))
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
    return counts


@pytest.fixture
def peg(manip, tmp_path):
    r = manip("model-object", "peg", "--primitive", "box 0.05 0.05 0.12")
    assert r.returncode == 0, r
    return "peg"


def test_sample_and_verify_keeps_grasps_and_explains_rejections(manip, tmp_path, peg):
    r = manip(
        "record-grasp",
        peg,
        "--hand",
        "parallel-jaw",
        "--sample",
        "8",
        "--verify",
        "--grasp",
        "0.3 0 0.06 3.14159 0 0",  # far beside the object: closes on air
        "--grasp",
        "0 0 0.03 3.14159 0 0",  # the palm would end inside the object: blocked
        "--grasp",
        "0 0 -0.05 3.14159 0 0",  # even the pregrasp puts the palm inside the object
        "--workers",
        "2",
        "--json",
    )
    assert r.returncode == 0, r
    out = r.json()
    n = out["candidates"]
    assert 3 + 6 <= n <= 3 + 8  # sampling may find fewer distinct placements than asked
    reasons = {x["name"]: x["reason"] for x in out["rejected"]}
    assert reasons.get("g0") == "no contact"
    assert reasons.get("g1") == "collision on approach"
    assert reasons.get("g2") == "collision at pregrasp"
    kept = {g["name"] for g in out["kept"]}
    assert len(kept) >= n - 3 - 2 and all(name.startswith("sampled-") for name in kept)
    assert len(kept) + len(out["rejected"]) == n
    # the database holds exactly the kept grasps, verified
    listed = manip("record-grasp", peg, "--list", "--json").json()
    assert {g["name"] for g in listed["grasps"]} == kept
    assert all(g["verified"] for g in listed["grasps"])
    # the run streams one verification record per candidate and validates
    run = read_run(tmp_path / out["run"])
    assert run.complete and len(run.trials) == n
    assert {t["grasp"] for t in run.trials if t["kept"]} == kept
    counts = validate_run_file(tmp_path / out["run"])
    assert counts["/grasps/scene"] == 1 and counts["/manip/trials"] == n


def test_results_do_not_depend_on_workers_or_executor(manip, tmp_path, peg):
    def outcome(*extra):
        r = manip(
            "record-grasp",
            peg,
            "--hand",
            "parallel-jaw",
            "--sample",
            "6",
            "--verify",
            "--seed",
            "5",
            "--runs-dir",
            "r",
            "--set",
            "library.grasps_dir='g'",
            *extra,
            "--json",
        )
        assert r.returncode == 0, r
        trials = read_run(tmp_path / r.json()["run"]).trials
        return [(t["grasp"], t["kept"], t["reason"], round(t["slip_mm"], 6)) for t in trials]

    one = outcome("--workers", "1")
    assert one == outcome("--workers", "2")
    assert one == outcome("--executor", "dask", "--workers", "2")
    assert one != outcome("--workers", "1", "--seed", "6")


def test_every_run_file_opens_and_validates(manip, tmp_path, peg):
    manip("record-grasp", peg, "--hand", "parallel-jaw", "--sample", "3", "--verify")
    manip("plugins")
    files = sorted((tmp_path / "runs").glob("*.mcap"))
    assert len(files) == 3
    for path in files:
        validate_run_file(path)
        assert read_run(path).complete


def test_bad_input(manip, tmp_path, peg):
    assert_bad_input(manip("record-grasp", "pegg", "--list"), "peg")
    assert_bad_input(
        manip("record-grasp", peg, "--hand", "paralel-jaw", "--sample", "2"), "parallel-jaw"
    )
    assert_bad_input(manip("record-grasp", peg, "--sample", "2"), "--hand")
    assert_bad_input(manip("record-grasp", peg, "--hand", "parallel-jaw"), "--sample")
    assert_bad_input(
        manip("record-grasp", peg, "--hand", "parallel-jaw", "--grasp", "1 2 nan 0 0 0")
    )
    assert_bad_input(manip("record-grasp", peg, "--hand", "parallel-jaw", "--grasp", "1 2 3"))
    assert_bad_input(
        manip(
            "record-grasp",
            peg,
            "--hand",
            "parallel-jaw",
            "--sample",
            "2",
            "--scheduler",
            "127.0.0.1:1",
        ),
        "--executor dask",
    )
    assert not (tmp_path / "grasps").exists()


#: more grasps than the run can verify before it is interrupted, however fast the machine
#: (with 60, a quick machine finished them all between two polls of the run file)
SAMPLES = 400


def test_interrupted_run_keeps_finished_trials(tmp_path, manip, peg):
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "manipcli",
            "record-grasp",
            peg,
            "--hand",
            "parallel-jaw",
            "--sample",
            str(SAMPLES),
            "--verify",
            "--workers",
            "1",
        ],
        cwd=tmp_path,
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    deadline = time.time() + 120
    path = None
    while time.time() < deadline:
        files = list((tmp_path / "runs").glob("*record-grasp*.mcap"))
        if files and len(read_run(files[0]).trials) >= 2:
            path = files[0]
            break
        time.sleep(0.2)
    assert path is not None, "no trial finished in time"
    proc.send_signal(signal.SIGINT)
    proc.communicate(timeout=60)
    assert proc.returncode == 130
    run = read_run(path)
    assert run.exit_status == 130 and 2 <= len(run.trials) < SAMPLES
    assert not (tmp_path / "grasps").exists()  # the database is written only on success


def test_goal_region_auto_measures_the_pose_error_a_grasp_tolerates(manip, tmp_path, peg):
    from manipcli.grasps.database import load_database

    top = "0 0 0.15 3.14159 0 0"  # from above, the fingers across the peg's top 2.4 cm
    r = manip("record-grasp", peg, "--hand", "parallel-jaw", "--grasp", top, "--verify", "--json")
    assert r.returncode == 0 and r.json()["kept"], r
    r = manip("record-grasp", peg, "--hand", "parallel-jaw", "--goal-region", "auto", "--json")
    assert r.returncode == 0, r
    out = r.json()
    region, box = out["goal_region"], out["measured"]["g0"]["box"]
    assert min(box) > 0 and out["grasp"] == "g0"
    got = (region["x"], region["y"], region["theta"])
    assert got == pytest.approx(tuple(0.8 * b for b in box))  # the margin inside the box
    # the database now carries it
    g = load_database(tmp_path / "grasps" / "peg.toml").for_hand("parallel-jaw")[0]
    assert (g.goal_region.x, g.goal_region.y, g.goal_region.theta) == pytest.approx(got)
    # the evidence is in the run: the last eight verifications are the box's corners and held;
    # no single-axis error within the box failed; and the search found where holding stops
    trials = read_run(tmp_path / out["run"]).trials
    corners = {tuple(round(abs(v), 9) for v in t["error"]) for t in trials[-8:]}
    assert corners == {tuple(round(b, 9) for b in box)} and all(t["kept"] for t in trials[-8:])
    for t in trials:
        axes = [a for a, v in enumerate(t["error"]) if v != 0]
        if len(axes) == 1 and abs(t["error"][axes[0]]) <= box[axes[0]] + 1e-9:
            assert t["kept"], t
    assert any(not t["kept"] for t in trials)


def test_goal_region_bad_input(manip, tmp_path, peg):
    hand = ["--hand", "parallel-jaw"]
    assert_bad_input(
        manip("record-grasp", peg, *hand, "--goal-region", "0,0.01,0.1"), "half-widths"
    )
    assert_bad_input(manip("record-grasp", peg, *hand, "--goal-region", "0.01,0.01,0"), "θ")
    assert_bad_input(
        manip("record-grasp", peg, *hand, "--goal-region", "auto", "--sample", "3"), "combined"
    )
    assert_bad_input(
        manip("record-grasp", peg, *hand, "--goal-region", "auto"), "no verified grasp"
    )


def test_preshape_is_recorded_with_the_grasp_and_played_by_the_verification(manip, tmp_path, peg):
    from manipcli.grasps.database import load_database

    top = "0 0 0.2 3.14159 0 0"  # barrett from above the 12 cm peg
    shape = "spread=1.5708,f3_prox=1.5708,f3_dist=0.5236"
    r = manip("record-grasp", peg, "--hand", "barrett", "--grasp", top, "--preshape", shape)
    assert r.returncode == 0, r
    g = load_database(tmp_path / "grasps" / "peg.toml").for_hand("barrett")[0]
    assert g.preshape == pytest.approx({"spread": 1.5708, "f3_prox": 1.5708, "f3_dist": 0.5236})
    # the verification plays it: the spread stays at 90° as the fingers close
    r = manip(
        "record-grasp",
        peg,
        "--hand",
        "barrett",
        "--grasp",
        top,
        "--preshape",
        shape,
        "--verify",
        "--json",
    )
    assert r.returncode == 0, r
    (trial,) = read_run(tmp_path / r.json()["run"]).trials
    assert trial["encoders"][0] == pytest.approx(1.5708, abs=0.02), trial
    r = manip("record-grasp", peg, "--hand", "barrett", "--grasp", top, "--verify", "--json")
    (trial,) = read_run(tmp_path / r.json()["run"]).trials
    assert trial["encoders"][0] == pytest.approx(0.0, abs=0.02), trial


def test_preshape_bad_input(manip, tmp_path, peg):
    args = ["record-grasp", peg, "--hand", "barrett", "--grasp", "0 0 0.2 3.14159 0 0"]
    assert_bad_input(manip(*args, "--preshape", "spred=1"), "spread")
    assert_bad_input(manip(*args, "--preshape", "spread"), "joint=radians")
    assert_bad_input(manip(*args, "--preshape", "spread=x"), "joint=radians")
    assert_bad_input(manip(*args, "--preshape", "spread=4"), "range")
    assert_bad_input(manip("record-grasp", peg, "--list", "--preshape", "spread=1"), "--list")
    assert not (tmp_path / "grasps").exists()


def test_goal_region_map_makes_the_tolerated_errors_the_region(manip, tmp_path, peg):
    from manipcli.grasps.database import load_database

    top = "0 0 0.15 3.14159 0 0"
    r = manip("record-grasp", peg, "--hand", "parallel-jaw", "--grasp", top, "--verify", "--json")
    assert r.returncode == 0 and r.json()["kept"], r
    cells = ["--set", "record_grasp.error_set_cells=3x3x3"]
    hand = ["--hand", "parallel-jaw"]
    r = manip("record-grasp", peg, *hand, "--goal-region", "map", *cells, "--json")
    assert r.returncode == 0, r
    out = r.json()
    share = out["measured"]["g0"]["tolerated_share"]
    assert 0 < share < 1  # some tried errors held, the outermost did not
    region = load_database(tmp_path / "grasps" / "peg.toml").for_hand("parallel-jaw")[0].goal_region
    s = region.tolerated
    assert s.ok.shape == (3, 3, 3) and s.ok.mean() == pytest.approx(share, abs=1e-3)
    assert region.contains(0.0, 0.0, 0.0) and s.ok[1, 1, 1]
    # each tried error's verdict is the run's: the trials of the grid are its last 27
    trials = read_run(tmp_path / out["run"]).trials[-27:]
    for t in trials:
        e = t["error"]
        axes = (s.x, s.y, s.theta)
        i = [int(np.argmin(np.abs(np.asarray(a) - v))) for a, v in zip(axes, e, strict=True)]
        assert s.ok[tuple(i)] == bool(t["kept"]), t
    bad = ["--set", "record_grasp.error_set_cells=5x5"]
    assert_bad_input(
        manip("record-grasp", peg, "--hand", "parallel-jaw", "--goal-region", "map", *bad),
        "error_set_cells",
    )


def test_error_theta_max_sets_how_far_the_yaw_sweep_goes(manip, tmp_path, peg):
    from manipcli.config import RecordGraspConfig
    from manipcli.grasps.tolerance import MAX_HALF

    # the default is the search's own cap: regions measured without the key are unchanged
    assert RecordGraspConfig().error_theta_max == MAX_HALF[2]
    top = "0 0 0.15 3.14159 0 0"
    r = manip("record-grasp", peg, "--hand", "parallel-jaw", "--grasp", top, "--verify", "--json")
    assert r.returncode == 0 and r.json()["kept"], r
    wide = ["--set", "record_grasp.error_theta_max=0.75"]  # under the C4 peg's π/4
    r = manip(
        "record-grasp", peg, "--hand", "parallel-jaw", "--goal-region", "auto", *wide, "--json"
    )
    assert r.returncode == 0, r
    trials = read_run(tmp_path / r.json()["run"]).trials
    yaw_alone = [abs(t["error"][2]) for t in trials if t["error"][0] == t["error"][1] == 0.0]
    # the sweep's six steps reach 0.75 rad, in steps of 0.125
    assert max(yaw_alone) == pytest.approx(0.75)
    assert 0.125 in [round(v, 6) for v in yaw_alone]
