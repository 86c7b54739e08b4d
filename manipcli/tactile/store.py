"""Where WRT sets and observation tables live, and making sure they are current.

Layout under the config's ``tactile.tables_dir`` (default ``wrt/``)::

    <object>/<hand>/wrts.toml                 the WRT set (schema_version, object hash)
    <object>/<hand>/<grid tag>/<wrt>.npz      one table per WRT, per grid

A belief and the tables it is updated with must share their grid steps, and the paper's
two uncertainty levels use grids of different steps (31 cells over ±3σ: 2 mm and 1 cm),
so each grid has its own folder, named by its cells and steps, e.g.
``31x31x25_10.0mm_7.50deg``. A table whose inputs changed is recomputed; one that did
not is kept (its input hash, see ``manipcli.tactile.precompute``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

from manipcli.tactile.grid import GridSpec
from manipcli.tactile.precompute import precompute_all, table_path
from manipcli.tactile.wrt import WRT, WRTSet, generate_wrts, load_wrts, save_wrts


def grid_tag(spec: GridSpec) -> str:
    """A folder name that identifies the grid's cells and steps."""
    n = "x".join(str(v) for v in spec.n)
    sx = spec.step[0] * 1e3
    st = math.degrees(spec.step[2])
    return f"{n}_{sx:.1f}mm_{st:.2f}deg"


def object_dir(root: Path | str, obj: str, hand: str) -> Path:
    return Path(root) / obj / hand


def tables_dir(root: Path | str, obj: str, hand: str, spec: GridSpec) -> Path:
    return object_dir(root, obj, hand) / grid_tag(spec)


def current_wrts(
    root: Path | str, model: Any, hand: Any, database: Any, config: Any
) -> tuple[list[WRT], Path]:
    """Generate the object's WRTs, write the set file (always: it is cheap), return both."""
    wrts = generate_wrts(model, hand, database, config)
    path = save_wrts(
        WRTSet(object=model.name, object_hash=model.input_hash, hand=hand.name, wrts=wrts),
        object_dir(root, model.name, hand.name) / "wrts.toml",
    )
    return wrts, path


def ensure_tables(
    root: Path | str,
    model: Any,
    hand: Any,
    wrts: list[WRT],
    spec: GridSpec,
    progress: Callable[[int, int, str], None] | None = None,
    *,
    force: bool = False,
    executor: Any | None = None,
) -> list[tuple[str, float, Path]]:
    """Every WRT's table on ``spec``, computed only where missing or stale (one WRT per
    ``executor`` item when one is given; the tables do not depend on it).

    [(wrt name, seconds spent computing (0 if kept), table path)].
    """
    out = tables_dir(root, model.name, hand.name, spec)
    return precompute_all(model, hand, wrts, spec, out, progress, force=force, executor=executor)


def load_set(root: Path | str, obj: str, hand: str) -> WRTSet:
    return load_wrts(object_dir(root, obj, hand) / "wrts.toml")


__all__ = [
    "current_wrts",
    "ensure_tables",
    "grid_tag",
    "load_set",
    "object_dir",
    "table_path",
    "tables_dir",
]
