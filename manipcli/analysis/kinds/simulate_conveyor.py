"""``simulate-conveyor`` runs: pick success, timings and failures by mode and planner.

A pick's record (``manipcli.sim.conveyor_episode``) says ``outcome`` (``success`` or
``failure``) and ``cause``; the kind reads them as the success and failure fields. Picks
are grouped by mode × planner (objects pooled, as the paper's tables; ``--by object``
splits them), and a key that follows from the others (``belt_speed`` from the mode, a
``conveyor.planning_time`` set per planner) is reported once in a note instead of
splitting the comparisons. On top of the generic tables the kind gives, per group, the
figures of the command's own summary (``manipcli.cli.simulate_conveyor.summarize``: ci95,
seconds per pick, perception, planning, localization, belt speed estimate), those against
the paper's, success by object, localization error by object, and their plots.
"""

from __future__ import annotations

import dataclasses
from typing import Any

import numpy as np

from manipcli.analysis import stats
from manipcli.analysis.kinds import register
from manipcli.analysis.results import Figure, Options, Section, Table
from manipcli.analysis.trials import Group, TrialKind, _fmt_value, _hashable, fmt_num, fmt_rate

#: the pipeline's timings, in this order, when the records have them
TIMINGS = ("perception_ms", "planning_ms", "place.planning_ms", "seconds")

#: the conveyor paper's figures (section V): success, seconds per pick, perception mean
#: per frame, planning mean, localization mean
PAPER = {
    "static": {"success_rate": 0.91, "seconds_per_pick": 6.7},
    "dynamic": {"success_rate": 0.87},
    "perception_ms": 53.0,
    "planning_ms": 182.0,
    "localization_error_mm": 5.3,
}


def _with_success(lr):
    """The run with each pick's ``success`` (from its ``outcome``) beside its record."""
    trials = [
        {**t, "success": t["outcome"] == "success"} if "outcome" in t and "success" not in t else t
        for t in lr.trials
    ]
    return dataclasses.replace(lr, trials=trials)


@register
class SimulateConveyor(TrialKind):
    name = "simulate-conveyor"
    title = "conveyor picks (simulate-conveyor)"
    commands = ("simulate-conveyor",)
    conditions = ("mode", "planner", "belt_speed")
    config_section = "conveyor."
    failure_fields = ("cause", *TrialKind.failure_fields)
    #: keys never folded into a note, even when another key determines them
    primary = ("mode", "planner")

    def timing_fields(self, flats: list[dict]) -> dict[str, str]:
        found = super().timing_fields(flats)
        ours = {k: found[k] for k in TIMINGS if k in found}
        return ours or found

    # -- grouping: keys that follow from the others become notes ---------------------------
    def group(self, runs, options: Options):
        groups, common, keys = super().group(runs, options)
        self.follows: dict[str, list[tuple[Group, Any]]] = {}
        if options.by:
            return groups, common, keys
        for key in reversed(list(keys)):
            rest = [k for k in keys if k != key]
            if key in self.primary or not rest:
                continue
            by_rest: dict[tuple, set] = {}
            for g in groups:
                by_rest.setdefault(tuple(_hashable(g.label[k]) for k in rest), set()).add(
                    _hashable(g.label[key])
                )
            if all(len(v) == 1 for v in by_rest.values()):
                self.follows[key] = [(g, g.label.pop(key)) for g in groups]
                keys = rest
        order = {k: i for i, k in enumerate(self.conditions)}
        self.follows = dict(sorted(self.follows.items(), key=lambda kv: order.get(kv[0], 99)))
        self.final_keys = keys
        return groups, common, keys

    # -- the summary -----------------------------------------------------------------------
    def summarise(self, runs, options: Options) -> Section:
        runs = [_with_success(lr) for lr in runs]
        section = super().summarise(runs, options)
        for key, pairs in getattr(self, "follows", {}).items():
            named = {g.name(self.final_keys): v for g, v in pairs}
            section.notes.append(
                f"{key} follows the groups: "
                + "; ".join(f"{name}: {_fmt_value(v)}" for name, v in named.items())
            )
        flats = [t for g in section.groups for t in g.trials]
        if not flats or not all("outcome" in t for t in flats):
            return section  # not the records simulate-conveyor writes
        from manipcli.cli.simulate_conveyor import summarize

        keys = section.data["keys"]
        figures = [
            {"label": g.label, "name": g.name(keys), **summarize(g.trials)} for g in section.groups
        ]
        section.data["figures"] = figures
        section.tables.append(self.figures_table(figures, keys))
        section.tables.append(self.paper_table(figures, keys))
        by_object = self.by_object(section.groups, keys, options)
        section.data["by_object"] = by_object
        section.tables.append(self.object_table(by_object, keys, options))
        section.figures = self.figures(section, options)
        return section

    def figures_table(self, figures: list[dict], keys: list[str]) -> Table:
        cols = [
            *keys,
            "picks",
            "successes",
            "s/pick",
            "perception ms mean / p95 / max",
            "planning ms median / mean / p95",
            "localization mm",
            "belt speed m/s",
        ]
        rows = []
        for f in figures:
            pm, pl, bs = f["perception_ms"], f["planning_ms"], f["belt_speed_estimate"]
            rows.append(
                [
                    *(_fmt_value(f["label"][k]) for k in keys),
                    str(f["picks"]),
                    f"{f['successes']} ({100 * f['success_rate']:.0f}%)",
                    fmt_num(f["seconds_per_pick"]),
                    " / ".join(fmt_num(pm[q]) for q in ("mean", "p95", "max")),
                    " / ".join(fmt_num(pl[q]) for q in ("median", "mean", "p95")),
                    fmt_num(f["localization_error_mm"]["mean"]),
                    "–" if bs["mean"] is None else f"{bs['mean']:.4f} ± {bs['std']:.4f}",
                ]
            )
        return Table(
            f"{self.name}: the run figures by group",
            cols,
            rows,
            caption="as the command's summary (its ci95 is the success table's interval): "
            "seconds per pick over the successful picks (object placed → arm back at its "
            "waiting configuration, simulated time); "
            "perception per processed frame, rendering excluded; planning per planner "
            "call, shortcutting included; localization = distance of the picked object's "
            "detections to its true position; belt speed = the tracker's running estimate "
            "after the last frame that saw the object before the grasp (mean ± std over "
            "picks; runs before 2026-12-17: at the decision or after the last frame)",
        )

    def paper_table(self, figures: list[dict], keys: list[str]) -> Table:
        cols = [
            *keys,
            "success (paper)",
            "s/pick (paper)",
            "perception ms",
            "planning ms",
            "localization mm",
        ]
        rows = []
        for f in figures:
            paper = PAPER.get(str(f["label"].get("mode", f.get("mode"))), {})

            def pair(ours, theirs, pct=False):
                if ours is None:
                    return "–"
                text = f"{100 * ours:.0f}%" if pct else fmt_num(ours)
                if theirs is None:
                    return text
                return text + (f" ({100 * theirs:.0f}%)" if pct else f" ({fmt_num(theirs)})")

            rows.append(
                [
                    *(_fmt_value(f["label"][k]) for k in keys),
                    pair(f["success_rate"], paper.get("success_rate"), pct=True),
                    pair(f["seconds_per_pick"], paper.get("seconds_per_pick")),
                    pair(f["perception_ms"]["mean"], PAPER["perception_ms"]),
                    pair(f["planning_ms"]["mean"], PAPER["planning_ms"]),
                    pair(f["localization_error_mm"]["mean"], PAPER["localization_error_mm"]),
                ]
            )
        return Table(
            f"{self.name}: against the paper (its figures in brackets)",
            cols,
            rows,
            caption="paper: PR2, section V (91% static at 6.7 s per pick, 87% on the belt; "
            "perception 53 ms per frame with a GPU, planning 182 ms mean, localization "
            "5.3 mm); planning here is the mean of every planner call",
        )

    def by_object(self, groups: list[Group], keys: list[str], options: Options) -> list[dict]:
        """Per object and group: picks, successes with their interval, localization error."""
        out = []
        for g in groups:
            objects = sorted({t["object"] for t in g.trials})
            for name in objects:
                picks = [t for t in g.trials if t["object"] == name]
                s = sum(t["outcome"] == "success" for t in picks)
                lo, hi = stats.interval(s, len(picks), options.confidence, options.interval)
                loc = [v for t in picks for v in t.get("localization_error_mm") or []]
                out.append(
                    {
                        "object": name,
                        "label": g.label,
                        "name": g.name(keys),
                        "picks": len(picks),
                        "successes": s,
                        "ci": [lo, hi],
                        "localization_error_mm": stats.spread(loc),
                        "localization_values": [float(v) for v in loc],
                    }
                )
        return out

    def object_table(self, by_object: list[dict], keys: list[str], options: Options) -> Table:
        level = f"{100 * options.confidence:g}%"
        cols = [
            "object",
            *keys,
            "picks",
            f"success [{level} {options.interval}]",
            "detections",
            "localization mm mean / median / p95",
        ]
        rows = []
        for o in sorted(by_object, key=lambda o: o["object"]):
            loc = o["localization_error_mm"]
            rows.append(
                [
                    o["object"],
                    *(_fmt_value(o["label"][k]) for k in keys),
                    str(o["picks"]),
                    f"{o['successes']}/{o['picks']} "
                    + fmt_rate(o["successes"] / o["picks"], *o["ci"]),
                    str(loc["n"]),
                    " / ".join(fmt_num(loc.get(q)) for q in ("mean", "p50", "p95"))
                    if loc["n"]
                    else "–",
                ]
            )
        return Table(f"{self.name}: by object", cols, rows)

    # -- figures ---------------------------------------------------------------------------
    def figures(self, section: Section, options: Options) -> list[Figure]:
        out = super().figures(section, options)
        by_object = section.data.get("by_object")
        if by_object and any(o["localization_values"] for o in by_object):
            out.append(
                Figure(
                    f"{self.name}-localization",
                    f"{self.name}: localization error by object",
                    lambda fig: localization_by_object(fig, by_object),
                    size=(7.0, 4.0),
                )
            )
        return out


def localization_by_object(fig, by_object: list[dict]) -> None:
    """Box plots of the localization error (mm) per object, one box per mode beside it
    (perception does not depend on the planner: its groups are pooled)."""
    ax = fig.subplots()
    objects = sorted({o["object"] for o in by_object})
    pooled: dict[str, dict[str, list[float]]] = {}
    for o in by_object:
        mode = f"mode={o['label']['mode']}" if "mode" in o["label"] else o["name"]
        pooled.setdefault(mode, {}).setdefault(o["object"], []).extend(o["localization_values"])
    names = sorted(pooled)
    width = 0.8 / max(1, len(names))
    for i, name in enumerate(names):
        data, pos = [], []
        for j, obj in enumerate(objects):
            values = pooled[name].get(obj)
            if values:
                data.append(values)
                pos.append(j + (i - (len(names) - 1) / 2) * width)
        if not data:
            continue
        box = ax.boxplot(
            data,
            positions=pos,
            widths=width * 0.85,
            patch_artist=True,
            showfliers=True,
            flierprops={"markersize": 2},
        )
        colour = f"C{i}"
        for patch in box["boxes"]:
            patch.set_facecolor(colour)
            patch.set_alpha(0.6)
        ax.plot([], [], color=colour, linewidth=6, alpha=0.6, label=name)
    ax.set_xticks(np.arange(len(objects)), objects, rotation=20, ha="right")
    ax.set_ylabel("localization error (mm)")
    ax.grid(axis="y", alpha=0.3)
    if len(names) > 1 or names[0] != "all":
        ax.legend(fontsize="small")
