"""``collect grasps`` and ``collect task`` runs (post-grasp framework).

Grasp runs: how often a blind grasp singulates one object (success = ``held``; the
failure names the other outcomes). Task runs: success by task and policy, and for the
trials of ``--policy predicted`` (the paper's validation, Fig. 6) the calibration of the
predicted probability and the effect of an abort threshold:

- a reliability diagram: the judged trials binned by predicted probability (``N_BINS``
  equal-width bins over [0, 1]); per bin the mean prediction, the observed success rate
  and its binomial interval (``--confidence``, ``--interval``);
- the expected calibration error ECE = Σ_b (n_b / n) |observed_b − predicted_b|, with the
  ECE sampling alone would give a perfectly calibrated predictor with these bin counts
  and predictions (``ece_if_calibrated``: ECE is biased upward at finite n);
- the threshold curve: keeping only grasps predicted at or above a rising threshold, the
  success rate among the kept against the fraction kept (Fig. 6 bottom), with intervals.

The figures come from ``manipcli.postgrasp.calibration``; JSON: ``calibration``, one
entry per task (keyed by the task, or by the group's name when predicted groups differ
in more than the task).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from manipcli.analysis import plots, stats
from manipcli.analysis.kinds import register
from manipcli.analysis.results import Figure, Options, Section, Table
from manipcli.analysis.trials import TrialKind, _as_bool, _fmt_value, fmt_rate

N_BINS = 10
#: fractions of the grasps kept at which the threshold table reads the curve
KEPT_FRACTIONS = (1.0, 0.75, 0.5, 0.25, 0.1)


@register
class CollectGrasps(TrialKind):
    name = "collect-grasps"
    title = "blind grasps from the bin (collect grasps)"
    commands = ("collect-grasps",)
    success_fields = ("held",)
    conditions = ("object", "hand")
    config_section = "postgrasp."


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _predicted_pairs(trials: list[dict]) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """(predicted, outcome, raw) of the judged trials that carry a predicted probability;
    raw: their ``predicted_raw`` (before the task model's recalibration) when every one
    records it and some differ from ``predicted``, else None."""
    p, y, raw = [], [], []
    for t in trials:
        pred, ok = t.get("predicted"), _as_bool(t.get("success"))
        if _number(pred) and ok is not None:
            p.append(float(pred))
            y.append(ok)
            r = t.get("predicted_raw")
            raw.append(float(r) if _number(r) else None)
    if not raw or any(r is None for r in raw) or np.allclose(raw, p, rtol=0, atol=1e-12):
        raw_arr = None
    else:
        raw_arr = np.asarray(raw, dtype=float)
    return np.asarray(p, dtype=float), np.asarray(y, dtype=float), raw_arr


def _clean(values) -> list:
    out = []
    for v in np.asarray(values, dtype=float).tolist():
        out.append(None if isinstance(v, float) and not math.isfinite(v) else v)
    return out


def calibration_entry(predicted, outcome, options: Options, n_bins: int = N_BINS) -> dict:
    """The calibration figures of one group of predicted trials (JSON-ready)."""
    from manipcli.postgrasp import calibration as cal

    intervals = {"wilson": cal.wilson_interval, "clopper-pearson": cal.clopper_pearson_interval}

    p, y = np.asarray(predicted, dtype=float), np.asarray(outcome, dtype=float)
    bins = cal.calibration_bins(
        p, y, n_bins, confidence=options.confidence, method=options.interval
    )
    curve = cal.threshold_curve(p, y)
    n_kept = np.asarray(curve["n_kept"], dtype=int)
    kept_successes = np.rint(np.asarray(curve["success_rate"]) * n_kept).astype(int)
    lo, hi = intervals[options.interval](kept_successes, n_kept, options.confidence)
    # at 0 or n successes the vectorised bounds may miss the rate by a rounding error
    rate = np.asarray(curve["success_rate"], dtype=float)
    lo, hi = np.minimum(lo, rate), np.maximum(hi, rate)
    used = bins["count"] > 0
    bins["lo"] = np.where(used, np.minimum(bins["lo"], np.nan_to_num(bins["observed"])), 0.0)
    bins["hi"] = np.where(used, np.maximum(bins["hi"], np.nan_to_num(bins["observed"])), 1.0)
    if_calibrated = sum(
        int(c) * stats.binomial_mean_abs_deviation(int(c), float(m))
        for c, m in zip(bins["count"][used], bins["predicted"][used], strict=True)
    ) / max(len(p), 1)
    return {
        "n": int(len(p)),
        "successes": int(y.sum()),
        "success_rate": float(y.mean()) if len(y) else None,
        "mean_predicted": float(p.mean()) if len(p) else None,
        "ece": cal.expected_calibration_error(p, y, n_bins) if len(p) else None,
        "ece_if_calibrated": float(if_calibrated),
        "n_bins": n_bins,
        "bins": {
            k: (np.asarray(v).tolist() if k in ("count", "successes") else _clean(v))
            for k, v in bins.items()
        },
        "curve": {
            **{k: np.asarray(v).tolist() for k, v in curve.items()},
            "successes": kept_successes.tolist(),
            "lo": np.asarray(lo, dtype=float).tolist(),
            "hi": np.asarray(hi, dtype=float).tolist(),
        },
    }


def curve_at(curve: dict, fraction: float) -> int:
    """Index of the curve point with the highest threshold that keeps at least ``fraction``."""
    kept = np.asarray(curve["kept"], dtype=float)
    ok = np.nonzero(kept >= fraction - 1e-12)[0]
    return int(ok[-1]) if ok.size else 0


@register
class CollectTask(TrialKind):
    name = "collect-task"
    title = "post-grasp task trials (collect task)"
    commands = ("collect-task",)
    conditions = ("task", "policy", "object", "hand")
    config_section = "postgrasp."

    def summarise(self, runs: list, options: Options) -> Section:
        section = super().summarise(runs, options)
        self.singulation(section, options)
        entries = self.calibration(section, options)
        if not entries:
            return section
        section.data["calibration"] = entries
        level = f"{100 * options.confidence:g}%"
        rows, bin_rows, thr_rows = [], [], []
        for key, e in entries.items():
            rows.append(
                [
                    key,
                    str(e["n"]),
                    f"{e['mean_predicted']:.3f}",
                    fmt_rate(
                        e["success_rate"],
                        *stats.interval(
                            e["successes"], e["n"], options.confidence, options.interval
                        ),
                    ),
                    f"{e['ece']:.3f}",
                    "–" if e.get("ece_raw") is None else f"{e['ece_raw']:.3f}",
                    f"{e['ece_if_calibrated']:.3f}",
                ]
            )
            b = e["bins"]
            for i, count in enumerate(b["count"]):
                if count:
                    bin_rows.append(
                        [
                            key,
                            f"{b['edges'][i]:.1f}–{b['edges'][i + 1]:.1f}",
                            str(count),
                            f"{b['predicted'][i]:.3f}",
                            fmt_rate(b["observed"][i], b["lo"][i], b["hi"][i]),
                        ]
                    )
            c = e["curve"]
            for fraction in KEPT_FRACTIONS:
                i = curve_at(c, fraction)
                thr_rows.append(
                    [
                        key,
                        f"{100 * fraction:g}%",
                        f"{c['threshold'][i]:.3f}",
                        f"{c['n_kept'][i]} ({100 * c['kept'][i]:.0f}%)",
                        fmt_rate(c["success_rate"][i], c["lo"][i], c["hi"][i]),
                        f"{100 * c['recall'][i]:.0f}%",
                    ]
                )
        section.tables += [
            Table(
                "collect-task: calibration of the predicted success (--policy predicted)",
                [
                    "task",
                    "judged trials",
                    "mean predicted",
                    f"observed success [{level} {options.interval}]",
                    "ECE",
                    "ECE before recalibration",
                    "ECE if calibrated",
                ],
                rows,
                caption=f"ECE over {N_BINS} equal-width bins of predicted probability; "
                "'before recalibration': the ECE of the same trials' raw predictions (Eq. 6) "
                "when the task model was recalibrated (`fit-task --calibrate`), '–' when "
                "not; "
                "'if calibrated': the ECE sampling alone gives a perfectly calibrated "
                "predictor with the same bins (binomial, at each bin's mean prediction)",
            ),
            Table(
                "collect-task: reliability (predicted against observed success per bin)",
                [
                    "task",
                    "predicted in",
                    "trials",
                    "mean predicted",
                    f"observed [{level} {options.interval}]",
                ],
                bin_rows,
            ),
            Table(
                "collect-task: success rate as the abort threshold rises",
                [
                    "task",
                    "keep at least",
                    "threshold",
                    "kept",
                    f"success of the kept [{level} {options.interval}]",
                    "successes kept",
                ],
                thr_rows,
                caption="threshold: the highest that keeps at least that fraction of the "
                "judged grasps (grasps predicted below it are aborted)",
            ),
        ]
        section.figures += self.calibration_figures(entries, options)
        return section

    def singulation(self, section: Section, options: Options) -> None:
        """The blind grasps the task trials made (every attempt a grasp from a fresh bin,
        as in ``collect grasps``): how many, and how often one object was held; the
        empty and multiple counts from ``attempt_held`` where the trials record it."""
        keys = section.data.get("keys", [])
        rows, data = [], {}
        for g in section.groups:
            attempts = [int(t.get("attempts") or 0) for t in g.trials]
            grasps = sum(attempts)
            if not grasps:
                continue
            held = sum(1 for t in g.trials if _as_bool(t.get("held")))
            per = [t.get("attempt_held") for t in g.trials]
            known = all(
                isinstance(a, list) and len(a) == n for a, n in zip(per, attempts, strict=True)
            )
            empty = sum(a.count(0) for a in per) if known else None
            multiple = sum(sum(1 for k in a if k > 1) for a in per) if known else None
            name = g.name(keys)
            data[name] = {
                "grasps": grasps,
                "held": held,
                "rate": held / grasps,
                "empty": empty,
                "multiple": multiple,
            }
            lo, hi = stats.interval(held, grasps, options.confidence, options.interval)
            rows.append(
                [
                    name,
                    str(grasps),
                    fmt_rate(held / grasps, lo, hi),
                    "–" if empty is None else str(empty),
                    "–" if multiple is None else str(multiple),
                ]
            )
        if not rows:
            return
        level = f"{100 * options.confidence:g}%"
        section.data["singulation"] = data
        section.tables.append(
            Table(
                "collect-task: the blind grasps of the task trials",
                [
                    "group",
                    "grasps",
                    f"one object held [{level} {options.interval}]",
                    "empty",
                    "several",
                ],
                rows,
                caption="each attempt of a task trial is a blind grasp from a freshly "
                "refilled bin, as in `collect grasps`; its held grasp is sensing data too "
                "(`fit-sensing` takes task runs)",
            )
        )

    def calibration(self, section: Section, options: Options) -> dict[str, dict[str, Any]]:
        """Calibration entries of the groups that hold predicted trials, keyed by task."""
        from manipcli.postgrasp.calibration import expected_calibration_error as ece

        keys = [k for k in section.data.get("keys", []) if k != "policy"]
        found = []
        for g in section.groups:
            p, y, raw = _predicted_pairs(g.trials)
            if len(p):
                found.append((g, p, y, raw))
        if not found:
            return {}
        varying = [k for k in keys if len({_fmt_value(g.label.get(k)) for g, *_ in found}) > 1]
        by_task = varying in ([], ["task"]) and all("task" in g.label for g, *_ in found)
        out: dict[str, dict[str, Any]] = {}
        for g, p, y, raw in found:
            key = _fmt_value(g.label["task"]) if by_task else g.name(varying or keys)
            entry = calibration_entry(p, y, options)
            # a recalibrated task model: the ECE its raw predictions (Eq. 6) would have had
            entry["ece_raw"] = None if raw is None else float(ece(raw, y, N_BINS))
            out[key] = {"task": g.label.get("task"), "label": g.label, "name": key, **entry}
        return out

    def calibration_figures(self, entries: dict, options: Options) -> list[Figure]:
        level = f"{100 * options.confidence:g}%"
        items = list(entries.values())
        return [
            Figure(
                "collect-task-calibration",
                f"predicted against observed success ({level} {options.interval} intervals)",
                lambda fig: plots.reliability_diagrams(fig, items, level),
                size=(3.3 * len(items) + 0.8, 3.9),
            ),
            Figure(
                "collect-task-threshold",
                "success rate against the fraction of grasps kept as the abort threshold rises",
                lambda fig: plots.threshold_curves(fig, items, level),
            ),
        ]
