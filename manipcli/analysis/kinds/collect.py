"""``collect grasps`` and ``collect task`` runs (post-grasp framework).

Grasp runs: how often a blind grasp singulates one object (success = ``held``; the
failure names the other outcomes). Task runs: success by task and policy. The
calibration of predicted runs is issue 5's view, to be added here.
"""

from __future__ import annotations

from manipcli.analysis.kinds import register
from manipcli.analysis.trials import TrialKind


@register
class CollectGrasps(TrialKind):
    name = "collect-grasps"
    title = "blind grasps from the bin (collect grasps)"
    commands = ("collect-grasps",)
    success_fields = ("held",)
    conditions = ("object", "hand")
    config_section = "postgrasp."


@register
class CollectTask(TrialKind):
    name = "collect-task"
    title = "post-grasp task trials (collect task)"
    commands = ("collect-task",)
    conditions = ("task", "policy", "object", "hand")
    config_section = "postgrasp."
