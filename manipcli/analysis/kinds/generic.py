"""The generic kind: runs of commands that have no kind of their own (see ``trials``)."""

from manipcli.analysis.trials import TrialKind

__all__ = ["TrialKind"]
