"""``simulate-tactile`` runs: grasp success by object, strategy, depth and uncertainty."""

from __future__ import annotations

from manipcli.analysis.kinds import register
from manipcli.analysis.trials import TrialKind


@register
class SimulateTactile(TrialKind):
    name = "simulate-tactile"
    title = "tactile grasping (simulate-tactile)"
    commands = ("simulate-tactile",)
    conditions = ("object", "strategy", "depth", "uncertainty", "target_success", "hand")
    config_section = "tactile.simulate."
