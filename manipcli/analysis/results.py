"""What an analysis produces: tables, figures and JSON, independent of how they are shown."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any


@dataclass
class Table:
    """A table of already formatted cells; ``rows[i][j]`` belongs to ``columns[j]``."""

    title: str
    columns: list[str]
    rows: list[list[str]]
    caption: str = ""


@dataclass
class Figure:
    """A figure to draw on demand: ``draw(fig)`` fills a matplotlib ``Figure``.

    ``name`` is the PNG file's stem; ``size`` is (width, height) in inches.
    """

    name: str
    title: str
    draw: Callable[[Any], None]
    size: tuple[float, float] = (7.0, 4.0)


@dataclass
class Options:
    """How to analyse: interval level and method, grouping keys, the trial to show."""

    confidence: float = 0.95
    interval: str = "wilson"
    by: tuple[str, ...] = ()
    trial: int | None = None  # trial index whose belief snapshots to draw (default: first)


@dataclass
class Section:
    """The analysis of every run of one kind."""

    kind: str
    title: str
    runs: list[Any]  # LoadedRun
    tables: list[Table] = field(default_factory=list)
    figures: list[Figure] = field(default_factory=list)
    data: dict[str, Any] = field(default_factory=dict)
    notes: list[str] = field(default_factory=list)
    #: the trial groups behind the tables (``trials.Group``), for kinds that add views
    groups: list[Any] = field(default_factory=list)

    def as_json(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "runs": [lr.name for lr in self.runs],
            "notes": self.notes,
            **self.data,
        }
