"""The third-party example plugin in examples/: installed, it is listed and usable by name."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "manip-example-hand"


@pytest.fixture(scope="module")
def installed(tmp_path_factory):
    """pip-install the example into a private folder (the test environment stays as it was)."""
    target = tmp_path_factory.mktemp("site")
    subprocess.run(
        [
            sys.executable,
            "-m",
            "pip",
            "install",
            "--quiet",
            "--no-deps",
            "--target",
            str(target),
            str(EXAMPLE),
        ],
        check=True,
        capture_output=True,
    )
    return {"PYTHONPATH": str(target)}


def test_listed_by_manip_plugins(manip, installed):
    r = manip("plugins", "--json", env=installed)
    assert r.returncode == 0, r
    found = [p for p in r.json()["plugins"] if p["name"] == "wide-jaw"]
    assert found and found[0]["kind"] == "hands"
    assert found[0]["distribution"] == "manip-example-hand" and found[0]["version"] == "0.1.0"
    assert "wide-jaw" not in manip("plugins", "--json").stdout  # only once installed


def test_usable_by_name_with_its_own_config(manip, installed):
    assert manip("model-object", "peg", "--primitive", "box 0.1 0.05 0.12").returncode == 0
    r = manip(
        "record-grasp",
        "peg",
        "--hand",
        "wide-jaw",
        "--sample",
        "4",
        "--verify",
        "--set",
        "plugins.hands.wide-jaw.grasp_force=30",
        "--json",
        env=installed,
    )
    assert r.returncode == 0, r
    assert r.json()["hand"] == "wide-jaw" and r.json()["kept"]
    bad = manip(
        "record-grasp",
        "peg",
        "--hand",
        "wide-jaw",
        "--sample",
        "1",
        "--set",
        "plugins.hands.wide-jaw.grasp_forse=30",
        env=installed,
    )
    assert bad.returncode == 2 and "plugins.hands.wide-jaw.grasp_force" in bad.stderr


def test_passes_the_hand_conformance_check(installed):
    code = (
        "from manip_example_hand.hand import WideJawHand\n"
        "from manipcli.testing import check_hand\n"
        "check_hand(WideJawHand)\n"
    )
    env = {**os.environ, **installed}
    subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True)
