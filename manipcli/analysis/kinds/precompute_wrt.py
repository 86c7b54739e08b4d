"""``precompute-wrt`` runs: one record per WRT observation table, with its cost."""

from __future__ import annotations

from manipcli.analysis.kinds import register
from manipcli.analysis.results import Options, Section, Table
from manipcli.analysis.trials import TrialKind, fmt_num


@register
class PrecomputeWrt(TrialKind):
    name = "precompute-wrt"
    title = "WRT observation tables (precompute-wrt)"
    commands = ("precompute-wrt",)
    arguments = ("object",)
    conditions = ("object", "hand", "grid")

    def summarise(self, runs: list, options: Options) -> Section:
        section = super().summarise(runs, options)
        rows = []
        for lr in runs:
            obj, hand = lr.params.get("object", "?"), lr.params.get("hand", "?")
            for t in lr.trials:
                rows.append(
                    [
                        str(obj),
                        str(hand),
                        str(t.get("wrt", "?")),
                        str(t.get("kind", "?")),
                        fmt_num(t.get("seconds")),
                        f"{t.get('bytes', 0) / 1e6:.2f}",
                        "computed" if t.get("recomputed") else "current, kept",
                    ]
                )
        if rows:
            section.tables.append(
                Table(
                    "precompute-wrt: tables",
                    ["object", "hand", "WRT", "kind", "seconds", "MB", "status"],
                    rows,
                )
            )
        section.data["tables"] = len(rows)
        return section
