"""``model-object`` runs: the facts of each object model written."""

from __future__ import annotations

from manipcli.analysis.kinds import Kind, register
from manipcli.analysis.results import Options, Section, Table
from manipcli.analysis.trials import runs_table, truncation_notes


@register
class ModelObject(Kind):
    name = "model-object"
    commands = ("model-object",)
    arguments = ("name",)

    def summarise(self, runs: list, options: Options) -> Section:
        section = Section(self.name, "object models (model-object)", runs)
        section.tables.append(runs_table(runs, "model-object runs"))
        section.notes.extend(truncation_notes(runs))
        objects = []
        for lr in runs:
            facts = next((m.data for m in lr.run.iter_topic("/manip/object")), None)
            facts = dict(facts or lr.run.summary or {})
            if not facts:
                continue
            facts.setdefault("name", lr.params.get("name", "?"))
            objects.append({"run": lr.name, **facts})
        rows = [
            [
                str(o.get("name")),
                f"{o['mass']:.3g}" if isinstance(o.get("mass"), (int, float)) else "–",
                " × ".join(f"{100 * e:.1f}" for e in o.get("extents", [])) or "–",
                str(o.get("symmetry", "–")),
                str(o.get("stable_poses", "–")),
                str(o.get("input_hash", ""))[:12],
            ]
            for o in objects
        ]
        if rows:
            section.tables.append(
                Table(
                    "model-object: objects",
                    [
                        "object",
                        "mass (kg)",
                        "extents (cm)",
                        "symmetry",
                        "stable poses",
                        "input hash",
                    ],
                    rows,
                )
            )
        section.data["objects"] = objects
        return section
