"""Where object models and grasp databases are found and written.

Search order for a name: the user's folders (``library.objects_path`` /
``library.grasps_path``, relative to the working directory; by default ``objects/``
and ``grasps/``), then the folders of every installed object-source plugin, the
built-in library last. New models and grasps are written to ``library.objects_dir``
and ``library.grasps_dir`` (default ``objects/`` and ``grasps/`` in the working
directory), so a user never writes into the installed package.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from manipcli.errors import BadInput, unknown

if TYPE_CHECKING:
    from manipcli.config import ResolvedConfig
    from manipcli.objects.model import ObjectModel

BUILTIN_SOURCE = "builtin"


def _sources(resolved: ResolvedConfig) -> list:
    from manipcli import plugins

    names = [n for n in plugins.names("objects") if n != BUILTIN_SOURCE]
    if BUILTIN_SOURCE in plugins.names("objects"):
        names.append(BUILTIN_SOURCE)
    return [plugins.load("objects", n, resolved) for n in names]


def object_dirs(resolved: ResolvedConfig) -> list[Path]:
    """Folders that hold object models, in search order."""
    dirs = [Path(p) for p in resolved.config.library.objects_path]
    for source in _sources(resolved):
        dirs.extend(Path(p) for p in source.object_dirs())
    return dirs


def grasp_dirs(resolved: ResolvedConfig) -> list[Path]:
    """Folders that hold grasp databases, in search order."""
    dirs = [Path(p) for p in resolved.config.library.grasps_path]
    for source in _sources(resolved):
        dirs.extend(Path(p) for p in source.grasp_dirs())
    return dirs


def object_names(resolved: ResolvedConfig) -> list[str]:
    found: set[str] = set()
    for d in object_dirs(resolved):
        if d.is_dir():
            found.update(p.parent.name for p in d.glob("*/model.toml"))
    return sorted(found)


def find_object_dir(name: str, resolved: ResolvedConfig) -> Path:
    for d in object_dirs(resolved):
        if (d / name / "model.toml").exists():
            return d / name
    raise unknown_object(name, resolved)


def unknown_object(name: str, resolved: ResolvedConfig) -> BadInput:
    err = unknown("object", name, object_names(resolved))
    hint = err.fix + "; " if err.fix and "did you mean" in err.fix else ""
    make = f"`manip model-object {name} --mesh FILE` (or --primitive, --composite)"
    return BadInput(err.problem, f"{hint}model it first with {make}")


def find_object(name: str, resolved: ResolvedConfig) -> ObjectModel:
    """The object model called ``name``, from the first folder that has it."""
    from manipcli.objects.model import load_model

    return load_model(find_object_dir(name, resolved))


def find_grasps(name: str, resolved: ResolvedConfig) -> Path | None:
    """The grasp database of object ``name``, or None if no folder has one."""
    for d in grasp_dirs(resolved):
        if (d / f"{name}.toml").exists():
            return d / f"{name}.toml"
    return None


def grasps_write_path(name: str, resolved: ResolvedConfig) -> Path:
    return Path(resolved.config.library.grasps_dir) / f"{name}.toml"
