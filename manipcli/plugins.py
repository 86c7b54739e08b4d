"""Discovery and loading of plugins through entry points (see ``extension_points``).

Plugins are found by name without being imported; a plugin is imported only when a
command uses it. Tests register in-process plugins with ``register`` (and remove them
with ``unregister``), so they never depend on what happens to be installed.
"""

from __future__ import annotations

from dataclasses import dataclass
from importlib import metadata
from typing import TYPE_CHECKING, Any

from manipcli.errors import BadInput, unknown

if TYPE_CHECKING:
    from manipcli.config import ResolvedConfig

KINDS = ("hands", "objects", "planners", "tasks", "executors", "strategies")
GROUP_PREFIX = "manip."

_registered: dict[str, dict[str, Any]] = {kind: {} for kind in KINDS}


@dataclass(frozen=True)
class PluginInfo:
    kind: str
    name: str
    distribution: str
    version: str
    target: str


def register(kind: str, name: str, cls: Any) -> None:
    """Register a plugin class in this process (for tests and notebooks)."""
    _check_kind(kind)
    _registered[kind][name] = cls


def unregister(kind: str, name: str) -> None:
    _registered[_check_kind(kind)].pop(name, None)


def _check_kind(kind: str) -> str:
    if kind not in KINDS:
        raise unknown("plugin kind", kind, KINDS)
    return kind


def _entry_points(kind: str) -> dict[str, metadata.EntryPoint]:
    found: dict[str, metadata.EntryPoint] = {}
    for ep in metadata.entry_points(group=GROUP_PREFIX + kind):
        found.setdefault(ep.name, ep)
    return found


def names(kind: str) -> list[str]:
    """Every plugin name of ``kind``: installed entry points and registered ones."""
    _check_kind(kind)
    return sorted(set(_entry_points(kind)) | set(_registered[kind]))


def installed() -> list[PluginInfo]:
    """Every plugin, with the distribution that provides it and its version."""
    out: list[PluginInfo] = []
    for kind in KINDS:
        for name, ep in sorted(_entry_points(kind).items()):
            dist = ep.dist.name if ep.dist is not None else "?"
            version = ep.dist.version if ep.dist is not None else "?"
            out.append(PluginInfo(kind, name, dist, version, ep.value))
        for name, cls in sorted(_registered[kind].items()):
            target = f"{getattr(cls, '__module__', '?')}:{getattr(cls, '__qualname__', '?')}"
            out.append(PluginInfo(kind, name, "(registered in process)", "-", target))
    return out


def plugin_class(kind: str, name: str) -> Any:
    """The class of plugin ``name`` of ``kind``; ``BadInput`` if there is none."""
    _check_kind(kind)
    if name in _registered[kind]:
        cls = _registered[kind][name]
    else:
        eps = _entry_points(kind)
        if name not in eps:
            raise unknown(kind[:-1] if kind != "objects" else "object source", name, names(kind))
        try:
            cls = eps[name].load()
        except Exception as exc:  # noqa: BLE001 - a broken plugin must not crash the CLI
            raise BadInput(
                f"{kind[:-1]} plugin '{name}' failed to load ({type(exc).__name__}: {exc})",
                f"reinstall or fix the distribution that provides {eps[name].value}",
            ) from None
    if not getattr(cls, "name", ""):
        cls.name = name
    return cls


def load(kind: str, name: str, resolved: ResolvedConfig | None = None, **kwargs: Any) -> Any:
    """An instance of plugin ``name``, its config section validated by its own model."""
    cls = plugin_class(kind, name)
    if resolved is not None:
        config = resolved.plugin_config(kind, name, cls.Config)
    else:
        config = cls.Config()
    return cls(config, **kwargs)


def class_for(kind: str, name: str, target: str | None = None) -> type:
    """Plugin class ``name`` of ``kind``, or, when no entry point has that name, the class
    at ``target`` ("module:QualName"): how a worker process finds a plugin that the parent
    registered at run time (a test's, say) and that has no entry point."""
    import importlib

    from manipcli.errors import BadInput

    try:
        return plugin_class(kind, name)
    except BadInput:
        if not target:
            raise
        module, _, qualname = target.partition(":")
        obj: Any = importlib.import_module(module)
        for part in qualname.split("."):
            obj = getattr(obj, part)
        return obj


def target_of(cls: type) -> str:
    """The "module:QualName" of a class, for ``class_for``."""
    return f"{cls.__module__}:{cls.__qualname__}"


def versions() -> dict[str, str]:
    """Distribution name → version of every distribution that provides a plugin."""
    return {info.distribution: info.version for info in installed() if info.version != "-"}
