"""``simulate-conveyor`` runs: pick success, timings and failures by mode and planner."""

from __future__ import annotations

from manipcli.analysis.kinds import register
from manipcli.analysis.trials import TrialKind


@register
class SimulateConveyor(TrialKind):
    name = "simulate-conveyor"
    title = "conveyor picks (simulate-conveyor)"
    commands = ("simulate-conveyor",)
    conditions = ("mode", "planner", "object", "belt_speed")
    config_section = "conveyor."
