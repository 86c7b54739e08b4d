"""Every extension point is documented, and its documented methods exist (datasette-style)."""

from __future__ import annotations

import inspect
from pathlib import Path

import pytest

from manipcli import plugins, testing
from manipcli.extension_points import EXTENSION_POINTS

DOCS = (Path(__file__).resolve().parents[1] / "docs" / "plugins.md").read_text()


@pytest.mark.parametrize("kind", sorted(EXTENSION_POINTS))
def test_extension_point_is_documented_with_every_method(kind):
    point = EXTENSION_POINTS[kind]
    assert f"`{kind}` (entry-point group `{point.group}`)" in DOCS
    section = DOCS.split(f"### `{kind}`")[1].split("\n### ")[0]
    public = [
        n
        for n, v in inspect.getmembers(point.interface, inspect.isfunction)
        if not n.startswith("_")
    ]
    for name in public:
        assert f"`{name}(" in section, f"{kind}: method {name} is not documented in docs/plugins.md"
    assert point.check.split(":")[1] in section


@pytest.mark.parametrize("kind", sorted(EXTENSION_POINTS))
def test_every_kind_has_a_conformance_check(kind):
    point = EXTENSION_POINTS[kind]
    assert callable(getattr(testing, point.check.split(":")[1]))
    assert point.group == plugins.GROUP_PREFIX + kind
    assert kind in plugins.KINDS


def test_registered_plugins_are_listed_and_unregistered():
    class Fake:
        name = "fake-exec"

    plugins.register("executors", "fake-exec", Fake)
    try:
        assert "fake-exec" in plugins.names("executors")
        assert any(p.name == "fake-exec" for p in plugins.installed())
    finally:
        plugins.unregister("executors", "fake-exec")
    assert "fake-exec" not in plugins.names("executors")


def test_unknown_plugin_suggests_the_closest():
    from manipcli.errors import BadInput

    with pytest.raises(BadInput) as err:
        plugins.plugin_class("executors", "lokal")
    assert "local" in err.value.fix
