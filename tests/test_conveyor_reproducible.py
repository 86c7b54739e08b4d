"""Same command, same seed: the same picks on one worker and on two.

Time is honest, so per-pick outcomes follow the machine's speed unless the latency model
(``conveyor.perception_latency``, ``conveyor.planning_latency``) is larger than every
measured time; with one that is, a pick must not depend on the worker it ran on nor on
the picks that worker ran before it (with one worker, pick 1 runs after pick 0 in the same
process; with two, each in a fresh one).
"""

from manipcli.runs.reader import read_run

MODEL = (
    "--set",
    "conveyor.perception_latency=0.5",
    "--set",
    "conveyor.planning_latency=2.0",
    "--set",
    "conveyor.planning_time=1.0",
    "--set",
    "conveyor.image_width=320",
    "--set",
    "conveyor.image_height=240",
)
SAME = ("object", "spawn", "outcome", "cause", "arm", "grasp", "seconds", "final_position")


def _picks(manip, tmp_path, workers: str) -> list[dict]:
    r = manip(
        "simulate-conveyor",
        "--mode",
        "static",
        "--picks",
        "2",
        "--objects",
        "tallbottle,spritzer",
        "--seed",
        "5",
        "--workers",
        workers,
        "--runs-dir",
        f"runs-{workers}",
        *MODEL,
        "--json",
    )
    assert r.returncode == 0, r
    out = []
    for t in read_run(tmp_path / r.json()["run"]).trials:
        # the latency model was not exceeded, else the run is honest and may differ
        assert max(t["perception_ms"]) < 500.0
        assert all(a.get("planning_ms", 0.0) < 2000.0 for a in t["attempts"])
        pick = {k: t.get(k) for k in SAME}
        pick["attempts"] = [(a["arm"], a["t"], a.get("feasible")) for a in t["attempts"]]
        out.append(pick)
    return out


def test_static_picks_are_the_same_on_one_and_two_workers(manip, tmp_path):
    one = _picks(manip, tmp_path, "1")
    two = _picks(manip, tmp_path, "2")
    assert len(one) == len(two) == 2
    assert [p["object"] for p in one] == ["tallbottle", "spritzer"]
    for a, b in zip(one, two, strict=True):
        assert a["attempts"], a  # it was seen and planned for
        assert a == b
