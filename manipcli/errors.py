"""Errors that the command line turns into exit statuses.

``BadInput`` is everything the user can fix (a malformed file, an unknown name, a
contradictory option): the CLI prints its message as one line and exits with status 2.
Anything else escaping a command is an internal failure (status 1).
"""

from __future__ import annotations


class BadInput(Exception):
    """User-fixable problem. The message names the problem and, after "; ", the fix."""

    def __init__(self, problem: str, fix: str | None = None) -> None:
        self.problem = problem
        self.fix = fix
        super().__init__(f"{problem}; {fix}" if fix else problem)


def closest(name: str, choices: list[str] | tuple[str, ...] | set[str]) -> str | None:
    """The valid choice closest to a misspelt ``name``, or None if nothing is close."""
    import difflib

    hits = difflib.get_close_matches(name, sorted(choices), n=1, cutoff=0.5)
    return hits[0] if hits else None


def unknown(kind: str, name: str, choices: list[str] | set[str] | tuple[str, ...]) -> BadInput:
    """A ``BadInput`` for an unknown name, suggesting the closest valid one."""
    near = closest(name, choices)
    if near:
        fix = f"did you mean '{near}'?"
    elif choices:
        fix = "choose one of: " + ", ".join(sorted(choices))
    else:
        fix = f"no {kind} is available"
    return BadInput(f"unknown {kind} '{name}'", fix)
