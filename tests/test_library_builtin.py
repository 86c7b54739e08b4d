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
WITHOUT_GRASPS = {"bowl", "marker"}


def test_only_the_documented_objects_lack_grasps(resolved):
    assert {n for n in SPECS if find_grasps(n, resolved) is None} == WITHOUT_GRASPS


@pytest.mark.parametrize("name", sorted(set(SPECS) - WITHOUT_GRASPS))
def test_grasps_were_recorded_for_this_model(resolved, name):
    db = load_database(find_grasps(name, resolved))
    assert not db.is_stale(find_object(name, resolved).input_hash)
    assert db.grasps and all(g.verified and g.hand == "parallel-jaw" for g in db.grasps)


def test_builtin_object_source_conforms():
    from manip_plugins.objects.library import LibraryObjectSource

    from manipcli.testing import check_object_source

    check_object_source(LibraryObjectSource)
