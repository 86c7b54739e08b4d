"""``simulate-tactile`` runs: grasp success by object, strategy, depth and uncertainty.

Besides the generic views (every condition in one chart), the tactile paper's figures
when the runs hold them:

- **Figures 7 and 8**, ``simulate-tactile-success-<uncertainty>``: one chart per
  uncertainty level, success rate with its interval per object (x) and strategy (bars),
  at one target success rate (0.9, the paper's, when present; else the most common);
  strategy variants run on no more than half of the objects (the drill's extra depths
  for Figure 9) are left to the next figure;
- **Figure 9**, ``simulate-tactile-success-vs-actions-<object>-<uncertainty>``: for an
  object and uncertainty level whose runs vary the target success rate, success against
  the mean number of actions, one line per strategy (and depth) through its targets,
  each point labelled with its target.

The lookahead depth is a condition of the strategies that have one (it is read from the
trial's ``strategy_config``, not from the run's ``--depth``, which rrg-goal ignores), so
rrg-goal runs with and without ``--depth`` pool.
"""

from __future__ import annotations

from typing import Any

from manipcli.analysis import plots
from manipcli.analysis.kinds import register
from manipcli.analysis.results import Figure, Options, Section
from manipcli.analysis.trials import TrialKind, _hashable

PAPER_TARGET = 0.9  # the tactile paper's target success rate (Figures 7 and 8)
SPLIT = ("uncertainty", "hand")  # one paper figure per value of these
ALONG = "target_success"  # Figure 9 varies it along each line


def _slug(value: Any) -> str:
    text = plots._label(value) if not isinstance(value, (list, dict)) else str(_hashable(value))
    return "".join(c if c.isalnum() or c in ".-" else "-" for c in text).strip("-") or "none"


@register
class SimulateTactile(TrialKind):
    name = "simulate-tactile"
    title = "tactile grasping (simulate-tactile)"
    commands = ("simulate-tactile",)
    conditions = ("object", "strategy", "depth", "uncertainty", "target_success", "hand")
    config_section = "tactile.simulate."
    #: how many trials a run has, and whether it drew beliefs, define no condition (the
    #: results script runs Figure 9 with its own trial count: its groups still pool)
    ignored_config = (
        *TrialKind.ignored_config,
        "tactile.simulate.trials",
        "tactile.simulate.snapshots",
    )

    def _run_condition(self, params: dict[str, Any], key: str) -> tuple[bool, Any]:
        if key == "depth":  # only a strategy's own (trial field strategy_config.depth)
            return False, None
        return super()._run_condition(params, key)

    def figures(self, section: Section, options: Options) -> list[Figure]:
        out = super().figures(section, options)
        data = section.data
        groups = [g for g in data.get("groups") or [] if g.get("n")]
        keys = data.get("keys") or []
        if not groups or not data.get("fields", {}).get("success"):
            return out
        level = f"{100 * options.confidence:g}% {options.interval}"
        paper = self.success_by_object(groups, keys, level)
        if data["fields"].get("actions"):
            paper += self.success_vs_actions(groups, keys)
        # the paper's charts after the generic success chart (left out when too crowded)
        at = next((i + 1 for i, f in enumerate(out) if f.name == f"{self.name}-success"), 0)
        return out[:at] + paper + out[at:]

    # -- Figures 7 and 8 ----------------------------------------------------------------
    def success_by_object(self, groups: list[dict], keys: list[str], level: str) -> list[Figure]:
        """One success chart per uncertainty level (and hand), at one target success."""
        if "object" not in keys or not any(k in keys for k in (*SPLIT, ALONG)):
            return []  # the generic chart already is this one
        split = [k for k in SPLIT if k in keys]
        series_keys = [k for k in keys if k not in ("object", ALONG, *split)]
        out = []
        for values, subset in _split(groups, split).items():
            if ALONG in keys:
                targets = [g["label"][ALONG] for g in subset]
                target = (
                    PAPER_TARGET
                    if PAPER_TARGET in targets
                    else max(set(targets), key=targets.count)
                )
                subset = [g for g in subset if g["label"][ALONG] == target]
            else:
                target = None
            objects = {_hashable(g["label"]["object"]) for g in subset}
            by_series: dict[tuple, set] = {}
            for g in subset:
                s = tuple(_hashable(g["label"][k]) for k in series_keys)
                by_series.setdefault(s, set()).add(_hashable(g["label"]["object"]))
            common = {s for s, objs in by_series.items() if 2 * len(objs) > len(objects)}
            subset = [
                g for g in subset if tuple(_hashable(g["label"][k]) for k in series_keys) in common
            ]
            where = ", ".join(f"{k}={plots._label(v)}" for k, v in zip(split, values, strict=True))
            if target is not None:
                where += f"{', ' if where else ''}target success {plots._label(target)}"
            stem = "-".join(_slug(v) for v in values) or "all"
            out.append(
                Figure(
                    f"{self.name}-success-{stem}",
                    f"success rate by object ({where}), {level} intervals",
                    lambda fig, gs=subset, k=["object", *series_keys]: plots.success_rates(
                        fig, gs, k, level.split(" ")[0]
                    ),
                    size=(max(7.0, 0.9 * len(objects) + 2.0), 4.0),
                )
            )
        return out

    # -- Figure 9 -----------------------------------------------------------------------
    def success_vs_actions(self, groups: list[dict], keys: list[str]) -> list[Figure]:
        """Success against mean actions for each object and uncertainty whose runs vary the
        target success, one line per strategy (and depth) with at least two targets."""
        if ALONG not in keys:
            return []
        split = [k for k in ("object", *SPLIT) if k in keys]
        line_keys = [k for k in keys if k not in (ALONG, *split)]
        out = []
        for values, subset in _split(groups, split).items():
            lines: dict[tuple, list[dict]] = {}
            for g in subset:
                lines.setdefault(tuple(_hashable(g["label"][k]) for k in line_keys), []).append(g)
            kept = [
                g for gs in lines.values() if len({g["label"][ALONG] for g in gs}) > 1 for g in gs
            ]
            if not kept:
                continue
            where = ", ".join(f"{k}={plots._label(v)}" for k, v in zip(split, values, strict=True))
            stem = "-".join(_slug(v) for v in values) or "all"
            out.append(
                Figure(
                    f"{self.name}-success-vs-actions-{stem}",
                    f"success rate against mean number of actions, target success varied ({where})",
                    lambda fig, gs=kept: plots.success_vs_actions(
                        fig, gs, [*line_keys, ALONG], annotate=ALONG
                    ),
                )
            )
        return out


def _split(groups: list[dict], keys: list[str]) -> dict[tuple, list[dict]]:
    """Groups by their values of ``keys`` (in first-seen order)."""
    out: dict[tuple, list[dict]] = {}
    for g in groups:
        out.setdefault(tuple(_hashable(g["label"].get(k)) for k in keys), []).append(g)
    return out
