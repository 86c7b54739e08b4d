"""The built-in library as installed: every model loads, is fresh, and its grasps match it."""

from __future__ import annotations

from pathlib import Path

import pytest

from manipcli.config import ModelObjectConfig, resolve
from manipcli.grasps.database import load_database
from manipcli.library import find_grasps, find_object, object_names
from manipcli.objects.build import recompute_input_hash

REPO = Path(__file__).resolve().parents[1]
SPECS = sorted(p.parent.name for p in (REPO / "objects").glob("*/source.toml"))


@pytest.fixture(scope="module")
def resolved(tmp_path_factory):
    # an empty working directory: only the installed library is found
    return resolve(env={}, cwd=tmp_path_factory.mktemp("cwd"))


def test_every_spec_has_a_built_model(resolved):
    assert len(SPECS) == 17
    assert set(SPECS) <= set(object_names(resolved))


@pytest.mark.parametrize("name", SPECS)
def test_model_is_fresh(resolved, name):
    """A model rebuilt from its own source would have the same input hash: not stale."""
    model = find_object(name, resolved)
    assert recompute_input_hash(model, ModelObjectConfig()) == model.input_hash, (
        f"objects/{name} is stale: run `bash objects/rebuild.sh {name}`"
    )


# objects/README.md says why no parallel-jaw grasp holds these two
WITHOUT_PARALLEL_JAW = {"bowl", "marker"}


def _hands(resolved, name):
    path = find_grasps(name, resolved)
    return set() if path is None else {g.hand for g in load_database(path).grasps}


def test_only_the_documented_objects_lack_parallel_jaw_grasps(resolved):
    lacking = {n for n in SPECS if "parallel-jaw" not in _hands(resolved, n)}
    assert lacking == WITHOUT_PARALLEL_JAW


# the tactile paper's ten objects (objects/README.md): each needs a Barrett goal grasp so that
# precompute-wrt and simulate-tactile accept it
TACTILE = {"box", "can", "cup", "teacup", "drill", "pitcher", "cooler", "bottle", "bowl", "mug"}


def test_every_object_has_a_verified_barrett_goal_grasp(resolved):
    """precompute-wrt and simulate-tactile refuse an object without one (the marker's,
    lying flat 1.9 cm tall, is a two-finger pinch with a preshape: objects/README.md)."""

    def has_barrett(name):
        path = find_grasps(name, resolved)
        return path is not None and any(g.verified for g in load_database(path).for_hand("barrett"))

    lacking = {n for n in SPECS if not has_barrett(n)}
    assert not lacking
    assert set(SPECS) >= TACTILE


@pytest.mark.parametrize("name", SPECS)
def test_grasps_were_recorded_for_this_model(resolved, name):
    path = find_grasps(name, resolved)
    if path is None:
        assert name in WITHOUT_PARALLEL_JAW
        return
    db = load_database(path)
    assert not db.is_stale(find_object(name, resolved).input_hash)
    assert db.grasps and all(g.verified for g in db.grasps)
    assert {g.hand for g in db.grasps} <= {"parallel-jaw", "barrett"}


def test_builtin_object_source_conforms():
    from manip_plugins.objects.library import LibraryObjectSource
    from manipcli.testing import check_object_source

    check_object_source(LibraryObjectSource)
