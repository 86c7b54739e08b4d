"""The built-in object library: the models in the repository's objects/ folder."""

from __future__ import annotations

from pathlib import Path

from manipcli.extension_points import ObjectSource


def _package_dir(package: str) -> Path:
    from importlib import util

    spec = util.find_spec(package)
    if spec is None or not spec.submodule_search_locations:
        return Path("/nonexistent") / package
    return Path(next(iter(spec.submodule_search_locations)))


class LibraryObjectSource(ObjectSource):
    """Objects of the three papers, modelled with real dimensions (objects/README.md)."""

    name = "builtin"

    def object_dirs(self) -> list[Path]:
        return [_package_dir("manip_objects")]

    def grasp_dirs(self) -> list[Path]:
        return [_package_dir("manip_grasps")]
