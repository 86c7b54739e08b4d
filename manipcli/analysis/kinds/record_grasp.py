"""``record-grasp`` runs: which sampled grasps held when lifted, and how much they slipped."""

from __future__ import annotations

from manipcli.analysis import stats
from manipcli.analysis.kinds import register
from manipcli.analysis.results import Options, Section, Table
from manipcli.analysis.trials import TrialKind, _fmt_value, fmt_num


@register
class RecordGrasp(TrialKind):
    name = "record-grasp"
    title = "grasp verification (record-grasp)"
    commands = ("record-grasp",)
    arguments = ("object",)
    success_fields = ("kept",)
    failure_fields = ("reason",)
    conditions = ("object", "hand")

    def summarise(self, runs: list, options: Options) -> Section:
        section = super().summarise(runs, options)
        if not section.data.get("groups"):
            return section
        groups, keys = section.groups, section.data["keys"]
        rows, slips = [], []
        for g in groups:
            held = [t for t in g.trials if t.get("kept") and "slip_mm" in t]
            s = stats.spread(t["slip_mm"] for t in held)
            slips.append({"name": g.name(keys), "slip_mm": s})
            if s.get("n"):
                cells = [_fmt_value(g.label[k]) for k in keys] if keys else ["all"]
                rows.append([*cells, str(s["n"]), *(fmt_num(s[q]) for q in ("p50", "p90", "max"))])
        section.data["slip"] = slips
        if rows:
            section.tables.append(
                Table(
                    "record-grasp: slip of the grasps kept (mm)",
                    [*(keys or ["group"]), "kept", "median", "p90", "max"],
                    rows,
                )
            )
        return section
