"""The shared config: sources in priority order, provenance, unknown keys, bad values."""

from __future__ import annotations

from pathlib import Path

import pytest
from pydantic import BaseModel, ConfigDict

from manipcli.config import ManipConfig, Section, resolve
from manipcli.errors import BadInput


def test_defaults_come_from_the_models(tmp_path):
    r = resolve(env={}, cwd=tmp_path)
    assert r.config == ManipConfig()
    assert r.source_of("seed") == "default"


def test_sources_override_in_order(tmp_path):
    (tmp_path / "manip.toml").write_text("seed = 1\n[executor]\nworkers = 3\nname = 'dask'\n")
    env = {"MANIP_SEED": "2", "MANIP_EXECUTOR__WORKERS": "4"}
    r = resolve(sets=["seed=3"], env=env, cwd=tmp_path)
    assert (r.config.seed, r.config.executor.workers, r.config.executor.name) == (3, 4, "dask")
    assert r.source_of("seed") == "--set"
    assert r.source_of("executor.workers") == "env:MANIP_EXECUTOR__WORKERS"
    assert r.source_of("executor.name").startswith("file:")
    r = resolve(sets=["seed=3"], options={"seed": 9}, env=env, cwd=tmp_path)
    assert r.config.seed == 9 and r.source_of("seed") == "option"


def test_explicit_config_file_replaces_manip_toml(tmp_path):
    (tmp_path / "manip.toml").write_text("seed = 1\n")
    other = tmp_path / "other.toml"
    other.write_text("seed = 5\n")
    assert resolve(config_file=other, env={}, cwd=tmp_path).config.seed == 5


def test_unknown_key_names_the_closest_valid_one(tmp_path):
    with pytest.raises(BadInput) as err:
        resolve(sets=["executor.worker=2"], env={}, cwd=tmp_path)
    assert "executor.worker" in str(err.value) and "executor.workers" in err.value.fix
    with pytest.raises(BadInput) as err:
        resolve(env={"MANIP_SEEDS": "1"}, cwd=tmp_path)
    assert "'seeds'" in str(err.value) and "seed" in err.value.fix
    (tmp_path / "manip.toml").write_text("[record_grasp]\npregrasp_ofset = 0.2\n")
    with pytest.raises(BadInput) as err:
        resolve(env={}, cwd=tmp_path)
    assert "record_grasp.pregrasp_offset" in err.value.fix and "file:" in str(err.value)


def test_bad_values_are_rejected_with_their_source(tmp_path):
    with pytest.raises(BadInput) as err:
        resolve(sets=["seed=-1"], env={}, cwd=tmp_path)
    assert "seed" in str(err.value) and "--set" in str(err.value)
    with pytest.raises(BadInput):
        resolve(sets=["executor.workers=abc"], env={}, cwd=tmp_path)
    with pytest.raises(BadInput):
        resolve(sets=["noequals"], env={}, cwd=tmp_path)
    with pytest.raises(BadInput):
        resolve(sets=["a..b=1"], env={}, cwd=tmp_path)


def test_a_bad_value_of_a_union_field_names_the_field_and_its_source(tmp_path):
    # pydantic appends the union member it tried ("fit.power.constrained-float")
    with pytest.raises(BadInput) as err:
        resolve(sets=["fit.power=-2"], env={}, cwd=tmp_path)
    assert "'fit.power'" in str(err.value) and "(from --set)" in str(err.value)


def test_broken_toml_is_bad_input(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = = 1\n")
    with pytest.raises(BadInput, match="not valid TOML"):
        resolve(config_file=bad, env={}, cwd=tmp_path)
    with pytest.raises(BadInput, match="does not exist"):
        resolve(config_file=tmp_path / "missing.toml", env={}, cwd=tmp_path)


def test_set_values_parse_as_toml_literals(tmp_path):
    r = resolve(
        sets=["record_grasp.postgrasp_lifts=[0.1, 0.2]", "library.objects_dir=my objects"],
        env={},
        cwd=tmp_path,
    )
    assert r.config.record_grasp.postgrasp_lifts == [0.1, 0.2]
    assert r.config.library.objects_dir == Path("my objects")


class _PluginConfig(BaseModel):
    model_config = ConfigDict(extra="forbid")
    force: float = 10.0


def test_plugin_sections_are_validated_by_the_plugin_model(tmp_path):
    r = resolve(sets=["plugins.hands.grip.force=20"], env={}, cwd=tmp_path)
    assert r.plugin_config("hands", "grip", _PluginConfig).force == 20.0
    r = resolve(sets=["plugins.hands.grip.forse=20"], env={}, cwd=tmp_path)
    with pytest.raises(BadInput) as err:
        r.plugin_config("hands", "grip", _PluginConfig)
    assert "plugins.hands.grip.force" in err.value.fix


def _fields(model: type[BaseModel], prefix: str = ""):
    for name, field in model.model_fields.items():
        yield f"{prefix}{name}", field
        ann = field.annotation
        if isinstance(ann, type) and issubclass(ann, Section):
            yield from _fields(ann, f"{prefix}{name}.")


def test_every_config_key_is_documented():
    """Like datasette's settings test: the docs cannot drift from the code."""
    docs = (Path(__file__).resolve().parents[1] / "docs" / "config.md").read_text()
    for key, field in _fields(ManipConfig):
        ann = field.annotation
        if not (isinstance(ann, type) and issubclass(ann, Section)):
            assert field.description, f"config key {key} has no description"
            assert f"`{key}`" in docs, f"config key {key} is missing from docs/config.md"
    from manipcli.config import reference_markdown

    assert reference_markdown() in docs, (
        "docs/config.md is stale: regenerate with python -m manipcli.config"
    )
