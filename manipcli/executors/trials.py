"""Trials: independent units of work whose randomness depends only on (run seed, index).

A trial function is a picklable top-level function ``fn(trial: Trial) -> dict`` (the
dict must be JSON-serialisable: it is streamed into the run file as it finishes).
``trial.rng()`` is the trial's own generator, so results are identical whatever the
executor, the number of workers, or the order in which trials finish.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np


def trial_rng(seed: int, index: int) -> np.random.Generator:
    """The generator of trial ``index`` in a run with ``seed``: a function of both only."""
    return np.random.default_rng(np.random.SeedSequence([int(seed), int(index)]))


@dataclass(frozen=True)
class Trial:
    """One unit of work: its position in the run, the run seed, and its inputs."""

    index: int
    seed: int
    payload: Any = field(default=None)

    def rng(self) -> np.random.Generator:
        return trial_rng(self.seed, self.index)
