"""manip's benchmark figures: ``python -m benchmarks --json [--only NAME]``.

Each figure is a function registered with ``@figure(name, unit)`` that returns one
measurement; the runner repeats it and reports the median. Benchmarks are not tests:
tests check behaviour, benchmarks measure it. Compare figures taken in one run: the
machines are shared and noisy.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass


@dataclass(frozen=True)
class Figure:
    name: str
    unit: str
    fn: Callable[[], float]
    repeat: int
    doc: str


FIGURES: dict[str, Figure] = {}


def figure(
    name: str, unit: str, repeat: int = 5
) -> Callable[[Callable[[], float]], Callable[[], float]]:
    """Register ``fn() -> value`` as the benchmark figure ``name`` (median of ``repeat``)."""

    def register(fn: Callable[[], float]) -> Callable[[], float]:
        FIGURES[name] = Figure(name, unit, fn, repeat, (fn.__doc__ or "").strip().splitlines()[0])
        return fn

    return register
