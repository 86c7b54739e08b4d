"""The registry of run kinds: one small module per kind, found by name.

Every module in this package that calls ``register`` on import adds a kind. To teach
``manip analyse`` a new command, add ``manipcli/analysis/kinds/<command>.py``::

    from manipcli.analysis.kinds import register
    from manipcli.analysis.trials import TrialKind

    @register
    class SimulateTactile(TrialKind):
        name = "simulate-tactile"
        commands = ("simulate-tactile",)
        conditions = ("object", "strategy", "depth", "uncertainty")

and override ``summarise`` or ``figures`` (calling ``super()``) to add views. Third-party
packages register kinds with the entry-point group ``manip.analysis_kinds`` (each entry
point names a ``Kind`` subclass). Runs of a command with no kind of its own get the
generic kind, which understands trial records with ``success``, failure and timing fields.
"""

from __future__ import annotations

import importlib
import pkgutil
from functools import cache
from typing import Any

from manipcli.analysis.results import Options, Section

ENTRY_POINT_GROUP = "manip.analysis_kinds"
_KINDS: dict[str, type[Kind]] = {}


class Kind:
    """What ``manip analyse`` knows about the runs of some commands."""

    name: str = "generic"
    #: the ``manip`` commands whose runs are of this kind
    commands: tuple[str, ...] = ()
    #: names of the command's positional arguments, in order (``("object",)``)
    arguments: tuple[str, ...] = ()

    def summarise(self, runs: list[Any], options: Options) -> Section:
        """Tables and JSON for ``runs`` (``LoadedRun``s of this kind, already filtered)."""
        raise NotImplementedError

    def figures(self, section: Section, options: Options) -> list:
        """The figures the data supports (``results.Figure``); none by default."""
        return []


def register(cls: type[Kind]) -> type[Kind]:
    """Class decorator: add a kind (a later registration of the same name replaces it)."""
    _KINDS[cls.name] = cls
    return cls


@cache
def _discover() -> None:
    for info in pkgutil.iter_modules(__path__):
        importlib.import_module(f"{__name__}.{info.name}")
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        register(ep.load())


def kinds() -> dict[str, type[Kind]]:
    """Every registered kind by name."""
    _discover()
    return dict(_KINDS)


def kind_for(run: Any) -> Kind:
    """The kind of a run, by its command; the generic kind if none claims it."""
    for cls in kinds().values():
        if run.command in cls.commands:
            return cls()
    return _KINDS["generic"]()


def get(name: str) -> Kind:
    return kinds()[name]()
