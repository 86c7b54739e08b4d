"""JSON schemas of run-file channels.

``foxglove/`` holds Foxglove's published JSON schemas (from the npm package
@foxglove/schemas 2.1.0, MIT licence, unchanged) for the spatial channels;
``manip/`` holds manip's own schemas for trial records and summaries.
"""

from __future__ import annotations

import json
from functools import cache
from pathlib import Path

HERE = Path(__file__).parent


def _file(name: str) -> Path:
    family, _, short = name.partition(".")
    if family not in ("foxglove", "manip") or not short:
        raise KeyError(f"unknown schema {name!r}")
    path = HERE / family / f"{short}.json"
    if not path.exists():
        raise KeyError(f"unknown schema {name!r}")
    return path


@cache
def schema_bytes(name: str) -> bytes:
    """The schema ``name`` (``foxglove.SceneUpdate``, ``manip.Trial``) as JSON bytes."""
    return _file(name).read_bytes()


def schema(name: str) -> dict:
    return json.loads(schema_bytes(name))


def names() -> list[str]:
    return sorted(f"{p.parent.name}.{p.stem}" for p in HERE.glob("*/*.json"))
