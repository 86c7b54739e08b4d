"""``fit-sensing`` and ``fit-task`` runs: the post-grasp models' own figures of merit.

A fit run's summary holds the model's figures; its trials are, for fit-sensing, one record
per held-out grasp (``loglik``, ``log_posterior``, ``in_hdr50``, ``in_hdr90``) and, for
fit-task, one per point of the predictive-std curve (``trials``, ``mean_std``,
``mean_phi``). Shown here:

- fit-sensing: held-out mean log P(z|x) and log P(x|z), the coverage of the posterior's
  50% and 90% regions with binomial intervals over the held-out grasps (calibrated:
  about 0.5 and 0.9), the median MAP error and the fit time; a coverage figure;
- fit-task: per task the trials, success rate, φ(0), the perturbation box and the mean
  predictive std, and the std against the number of trials (the paper's stopping
  criterion, Fig. 4 bottom) as a table and a figure.
"""

from __future__ import annotations

from typing import Any

from manipcli.analysis import stats
from manipcli.analysis.kinds import Kind, register
from manipcli.analysis.results import Figure, Options, Section, Table
from manipcli.analysis.trials import _as_bool, fmt_num, fmt_rate, runs_table, truncation_notes

NOMINAL = {"hdr50": 0.5, "hdr90": 0.9}


def _num(value: Any, scale: float = 1.0, digits: int = 3) -> str:
    if isinstance(value, (int, float)) and not isinstance(value, bool):
        return fmt_num(float(value) * scale, digits)
    return "–"


@register
class FitSensing(Kind):
    name = "fit-sensing"
    commands = ("fit-sensing",)

    def summarise(self, runs: list, options: Options) -> Section:
        section = Section(self.name, "sensing models (fit-sensing)", runs)
        section.tables.append(runs_table(runs, "fit-sensing runs"))
        section.notes.extend(truncation_notes(runs))
        level = f"{100 * options.confidence:g}%"
        models, rows = [], []
        for lr in runs:
            s = dict(lr.run.summary or {})
            heldout = dict(s.get("heldout") or {})
            coverage = {}
            for key in NOMINAL:
                flags = [_as_bool(t.get(f"in_{key}")) for t in lr.trials]
                flags = [f for f in flags if f is not None]
                k, n = sum(flags), len(flags)
                lo, hi = stats.interval(k, n, options.confidence, options.interval)
                coverage[key] = {
                    "n": n,
                    "inside": k,
                    "rate": k / n if n else None,
                    "ci": [lo, hi],
                    "nominal": NOMINAL[key],
                }
            model = {
                "run": lr.name,
                "model": s.get("model"),
                "grasps": s.get("grasps"),
                "held": s.get("held"),
                "train": s.get("train"),
                "test": s.get("test"),
                "grid": s.get("grid"),
                "bandwidth": s.get("bandwidth"),
                "fit_seconds": s.get("fit_seconds"),
                "heldout": heldout,
                "coverage": coverage,
            }
            models.append(model)
            cells = []
            for key in NOMINAL:
                c = coverage[key]
                cells.append(fmt_rate(c["rate"], *c["ci"]) if c["n"] else "–")
            rows.append(
                [
                    lr.name,
                    f"{s.get('train', '–')} / {s.get('test', '–')}",
                    _num(heldout.get("loglik")),
                    _num(heldout.get("log_posterior")),
                    *cells,
                    _num(heldout.get("map_error_r"), 1000),
                    _num(heldout.get("map_error_theta")),
                    _num(s.get("fit_seconds")),
                ]
            )
        section.data["models"] = models
        if rows:
            section.tables.append(
                Table(
                    "fit-sensing: held-out figures",
                    [
                        "run",
                        "fitted / held out",
                        "mean log P(z|x)",
                        "mean log P(x|z)",
                        f"in 50% region [{level}]",
                        f"in 90% region [{level}]",
                        "median MAP error r (mm)",
                        "θ (rad)",
                        "fit (s)",
                    ],
                    rows,
                    caption="coverage: how often the true x of a held-out grasp lies in the "
                    "posterior's 50% / 90% highest-density region (calibrated: 50% / 90%)",
                )
            )
        if any(m["coverage"]["hdr50"]["n"] for m in models):
            section.figures.append(
                Figure(
                    "fit-sensing-coverage",
                    f"posterior coverage of the held-out grasps ({level} intervals)",
                    lambda fig: _coverage(fig, models),
                )
            )
        return section


def _coverage(fig, models: list[dict]) -> None:
    import numpy as np

    ax = fig.subplots()
    keys = list(NOMINAL)
    width = 0.8 / max(1, len(models))
    x = np.arange(len(keys))
    for i, m in enumerate(models):
        rates = [100 * (m["coverage"][k]["rate"] or 0.0) for k in keys]
        err = [
            [r - 100 * m["coverage"][k]["ci"][0] for r, k in zip(rates, keys, strict=True)],
            [100 * m["coverage"][k]["ci"][1] - r for r, k in zip(rates, keys, strict=True)],
        ]
        pos = x + (i - (len(models) - 1) / 2) * width
        ax.bar(pos, rates, width * 0.9, yerr=err, capsize=3, label=m["run"])
    for j, k in enumerate(keys):
        ax.hlines(100 * NOMINAL[k], j - 0.45, j + 0.45, colors="k", linestyles="--")
    ax.set_xticks(x, [f"{100 * NOMINAL[k]:g}% region" for k in keys])
    ax.set_ylim(0, 105)
    ax.set_ylabel("held-out grasps inside (%); dashed: nominal")
    ax.grid(axis="y", alpha=0.3)
    if len(models) > 1:
        ax.legend(fontsize="x-small")


@register
class FitTask(Kind):
    name = "fit-task"
    commands = ("fit-task",)

    def summarise(self, runs: list, options: Options) -> Section:
        section = Section(self.name, "task requirements (fit-task)", runs)
        section.tables.append(runs_table(runs, "fit-task runs"))
        section.notes.extend(truncation_notes(runs))
        models, rows, curve_rows = [], [], []
        for lr in runs:
            s = dict(lr.run.summary or {})
            task = s.get("task") or lr.params.get("task", "?")
            curve = [
                {k: t.get(k) for k in ("trials", "mean_std", "mean_phi")}
                for t in lr.trials
                if isinstance(t.get("trials"), int)
            ] or list(s.get("std_curve") or [])
            extent = s.get("extent") or [None, None]
            models.append(
                {
                    "run": lr.name,
                    "task": task,
                    "model": s.get("model"),
                    "trials": s.get("trials"),
                    "success_rate": s.get("success_rate"),
                    "phi_at_zero": s.get("phi_at_zero"),
                    "extent": extent,
                    "mean_std": s.get("mean_std"),
                    "fit_seconds": s.get("fit_seconds"),
                    "std_curve": curve,
                }
            )
            rows.append(
                [
                    str(task),
                    str(s.get("trials", "–")),
                    _num(s.get("success_rate")),
                    _num(s.get("phi_at_zero")),
                    f"±{_num(extent[0], 1000)} mm × ±{_num(extent[1])} rad",
                    _num(s.get("mean_std")),
                    _num(s.get("fit_seconds")),
                ]
            )
            for point in curve:
                curve_rows.append(
                    [
                        str(task),
                        str(point.get("trials")),
                        _num(point.get("mean_std")),
                        _num(point.get("mean_phi")),
                    ]
                )
        section.data["models"] = models
        section.data["std_curve"] = {str(m["task"]): m["std_curve"] for m in models}
        if rows:
            section.tables.append(
                Table(
                    "fit-task: task requirements φ(ε)",
                    [
                        "task",
                        "trials",
                        "success rate",
                        "φ(0)",
                        "perturbation box",
                        "mean predictive std",
                        "fit (s)",
                    ],
                    rows,
                )
            )
        if curve_rows:
            section.tables.append(
                Table(
                    "fit-task: mean predictive std against the number of trials",
                    ["task", "trials", "mean predictive std", "mean φ over the box"],
                    curve_rows,
                    caption="the GP refitted on the first n trials; its mean predictive std "
                    "over the perturbation box flattening out says more trials add little "
                    "(the paper's stopping criterion, Fig. 4 bottom)",
                )
            )
            section.figures.append(
                Figure(
                    "fit-task-std",
                    "mean predictive std of φ against the number of trials",
                    lambda fig: _std_curves(fig, models),
                )
            )
        return section


def _std_curves(fig, models: list[dict]) -> None:
    from matplotlib.ticker import NullLocator

    ax = fig.subplots()
    for m in models:
        pts = [p for p in m["std_curve"] if p.get("trials") and p.get("mean_std") is not None]
        if pts:
            ax.plot(
                [p["trials"] for p in pts],
                [p["mean_std"] for p in pts],
                marker="o",
                label=str(m["task"]),
            )
    ax.set_xscale("log")
    ticks = sorted({int(p["trials"]) for m in models for p in m["std_curve"] if p.get("trials")})
    if ticks:  # the curve's own trial counts, as plain numbers
        ax.set_xticks(ticks, [str(t) for t in ticks], fontsize="small")
        ax.xaxis.set_minor_locator(NullLocator())
    ax.set_xlabel("trials")
    ax.set_ylabel("mean predictive std of φ")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize="small")
