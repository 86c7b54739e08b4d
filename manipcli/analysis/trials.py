"""The analysis of runs made of trial records: success, failures, actions and timings.

``TrialKind`` is the generic kind and the base of every kind whose runs hold trials.
Trials are grouped by *condition*: the values of the kind's condition keys (``object``,
``strategy``…, read from the trial record first, then from the run's parameters) and
of every config value that differs between the runs. Keys whose value is the same
everywhere are reported once, as common to all groups. Groups are compared like with
like: two groups are compared when they differ in exactly one key.
"""

from __future__ import annotations

import itertools
import json
import math
from dataclasses import dataclass, field
from typing import Any

from manipcli.analysis import plots, stats
from manipcli.analysis.kinds import Kind, register
from manipcli.analysis.load import LoadedRun, _lookup, _resolve, argv_options, flatten
from manipcli.analysis.results import Figure, Options, Section, Table

MAX_COMPARISONS = 60


@dataclass
class Group:
    """The trials of one condition, pooled over every run that has it."""

    label: dict[str, Any]
    trials: list[dict[str, Any]] = field(default_factory=list)  # flat records
    runs: list[str] = field(default_factory=list)
    #: run → (the run whose trials it repeats, how many): a trial is drawn from its run's
    #: seed and its index, so two runs of one command (``draw_identity``) on one seed hold
    #: the same trials, and each is counted once
    repeats: dict[str, tuple[str, int]] = field(default_factory=dict)

    def name(self, keys: list[str] | None = None) -> str:
        keys = list(self.label) if keys is None else keys
        return ", ".join(f"{k}={_fmt_value(self.label[k])}" for k in keys) or "all"


#: command-line options that change how a run is carried out or kept, never what its
#: trials draw or do (``--seed`` is compared as the run's seed, ``--set`` and ``--config``
#: through the resolved config)
NOT_DRAWING = {
    "trials", "workers", "executor", "scheduler", "runs_dir", "json", "quiet", "verbose",
    "seed", "set", "config",
}  # fmt: skip


def draw_identity(lr: LoadedRun) -> str:
    """What a run's trials are drawn from besides their seed and index: its command, its
    positionals and options (less ``NOT_DRAWING``), its resolved config (less the runs'
    folder, the executor, the number of trials) and manip's version. Two runs that share it
    and their seed hold the same trial at each index."""
    options, positionals = argv_options(list(lr.run.argv))
    options = {k: v for k, v in options.items() if k not in NOT_DRAWING}
    config = {
        k: v
        for k, v in flatten(lr.run.config or {}).items()
        if not k.startswith(("seed", "runs.", "executor.", "analyse."))
        and k.rsplit(".", 1)[-1] != "trials"
    }
    version = lr.run.versions.get("manip", "?")
    parts = [lr.run.command, positionals, options, config, version]
    return json.dumps(parts, sort_keys=True, default=str)


def _fmt_value(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:g}"
    if isinstance(value, (list, dict)):
        return json.dumps(value, separators=(",", ":"))
    return str(value)


def _hashable(value: Any) -> Any:
    return json.dumps(value, sort_keys=True) if isinstance(value, (list, dict)) else value


def fmt_rate(rate: float, lo: float, hi: float) -> str:
    return f"{100 * rate:.1f}% [{100 * lo:.1f}, {100 * hi:.1f}]"


def fmt_p(p: float | None) -> str:
    if p is None or not math.isfinite(p):
        return "–"
    return "<0.0001" if p < 1e-4 else f"{p:.4f}" if p < 0.01 else f"{p:.3f}"


def fmt_num(x: float | None, digits: int = 3) -> str:
    if x is None or not math.isfinite(x):
        return "–"
    return f"{x:.{digits}g}"


def _as_bool(value: Any) -> bool | None:
    if isinstance(value, bool):
        return value
    if isinstance(value, (int, float)) and value in (0, 1):
        return bool(value)
    return None


def _numbers(value: Any) -> list[float] | None:
    """A number or a list of numbers as a list of floats; None for anything else."""
    if isinstance(value, bool) or value is None:
        return None
    if isinstance(value, (int, float)):
        return [float(value)]
    if (
        isinstance(value, list)
        and value
        and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
    ):
        return [float(v) for v in value]
    return None


def run_status(lr: LoadedRun) -> str:
    run = lr.run
    if run.truncated:
        return f"truncated ({run.truncation_error})"
    return "complete" if run.exit_status == 0 else f"exit {run.exit_status}"


def runs_table(runs: list[LoadedRun], title: str) -> Table:
    rows = []
    for lr in runs:
        kept = f"{len(lr.trials)}" + (
            f" (of {len(lr.trials) + lr.filtered_out})" if lr.filtered_out else ""
        )
        rows.append([lr.name, " ".join(lr.run.argv), kept, run_status(lr)])
    return Table(title, ["run", "command line", "trials", "status"], rows)


def truncation_notes(runs: list[LoadedRun]) -> list[str]:
    """Notes on runs cut short (read up to their last complete chunk) and runs that failed."""
    notes = []
    for lr in runs:
        run = lr.run
        if run.truncated:
            notes.append(
                f"{lr.name} was cut short ({run.truncation_error}): read up to its last "
                f"complete chunk, {len(run.trials)} trials recovered"
            )
        elif run.exit_status not in (0, None):
            notes.append(f"{lr.name} ended with exit status {run.exit_status}")
    return notes


@register
class TrialKind(Kind):
    """Generic: any run whose trial records carry success, failure, action or timing fields."""

    name = "generic"
    title = "runs"
    #: trial fields read as the outcome (first one present wins), bool
    success_fields: tuple[str, ...] = ("success", "succeeded", "ok")
    #: trial fields naming why a trial failed
    failure_fields: tuple[str, ...] = ("failure", "failure_reason", "failure_cause", "reason")
    #: trial fields counting the actions taken (an int, or a list whose length counts)
    action_fields: tuple[str, ...] = ("n_actions", "num_actions", "actions")
    #: keys that define a condition, read from the trial, then from the run's parameters
    conditions: tuple[str, ...] = (
        "object",
        "hand",
        "strategy",
        "depth",
        "uncertainty",
        "task",
        "policy",
        "mode",
        "planner",
        "target_success",
        "belt_speed",
    )
    #: the config section a condition may also be read from (``"tactile."``): a run's
    #: config holds every command's settings, so a condition read from anywhere in it
    #: would label a collect run with the tactile strategy; empty: options, summary only
    config_section: str = ""
    #: config prefixes that never define a condition (replicates differ only in these)
    ignored_config: tuple[str, ...] = ("seed", "runs.", "executor.", "library.", "analyse.")
    #: a trial field is a timing when its name ends with one of these (value: unit)
    timing_suffixes: dict[str, str] = {"_ms": "ms", "_seconds": "s", "seconds": "s", "_s": "s"}

    # -- field discovery -------------------------------------------------------------------
    def _first_field(self, flats: list[dict], names: tuple[str, ...], test) -> str | None:
        for name in names:
            if any(name in f and test(f[name]) for f in flats):
                return name
        return None

    def success_field(self, flats: list[dict]) -> str | None:
        return self._first_field(flats, self.success_fields, lambda v: _as_bool(v) is not None)

    def failure_field(self, flats: list[dict]) -> str | None:
        return self._first_field(
            flats, self.failure_fields, lambda v: isinstance(v, str) or v is None
        )

    def action_field(self, flats: list[dict]) -> str | None:
        return self._first_field(
            flats,
            self.action_fields,
            lambda v: isinstance(v, list) or (isinstance(v, int) and not isinstance(v, bool)),
        )

    def timing_fields(self, flats: list[dict]) -> dict[str, str]:
        """Timing field → unit, for fields that hold numbers (or lists of numbers)."""
        out: dict[str, str] = {}
        for f in flats:
            for key, value in f.items():
                if key in out:
                    continue
                leaf = key.rsplit(".", 1)[-1]
                for suffix, unit in self.timing_suffixes.items():
                    if leaf.endswith(suffix) and _numbers(value) is not None:
                        out[key] = unit
                        break
        return dict(sorted(out.items()))

    @staticmethod
    def n_actions(value: Any) -> float | None:
        if isinstance(value, list):
            return float(len(value))
        if isinstance(value, (int, float)) and not isinstance(value, bool):
            return float(value)
        return None

    # -- grouping ------------------------------------------------------------------------
    def varying_config(self, runs: list[LoadedRun]) -> list[str]:
        """Config leaves whose values differ between runs (those may explain a difference)."""
        configs = [flatten(lr.run.config or {}) for lr in runs]
        keys = sorted(set().union(*configs)) if configs else []
        out = []
        for key in keys:
            # a config value that is a condition already (tactile.target_success) is not a second
            if key.startswith(self.ignored_config) or key.rsplit(".", 1)[-1] in self.conditions:
                continue
            # a key a run does not record (a setting added after it was made) is unknown
            # there, not different: only the runs that record it are compared
            values = {_hashable(c[key]) for c in configs if key in c}
            if len(values) > 1:
                out.append(key)
        return out

    def _run_condition(self, params: dict[str, Any], key: str) -> tuple[bool, Any]:
        """A condition from the run: an option or summary value (plain names), else a config
        value in the kind's own ``config_section``."""
        if key in params:
            return True, params[key]
        if self.config_section:
            own = {k: v for k, v in params.items() if k.startswith(self.config_section)}
            return _lookup(own, key)
        return False, None

    def group(self, runs: list[LoadedRun], options: Options) -> tuple[list[Group], dict, list]:
        """Groups of trials, the keys common to all of them, and the grouping keys."""
        candidates = (
            list(options.by) if options.by else [*self.conditions, *self.varying_config(runs)]
        )
        rows: list[tuple[dict[str, Any], dict[str, Any], str, tuple[str, int, int]]] = []
        for lr in runs:
            flats = lr.flat_trials()
            identity = draw_identity(lr)
            # resolve each key once per run: a trial field's full name, else a run parameter
            fields = set().union(*flats) if flats else set()
            in_trial: dict[str, str] = {}
            in_run: dict[str, Any] = {}
            for key in candidates:
                found, name = _resolve(fields, key)
                if found:
                    in_trial[key] = name
                found, value = self._run_condition(lr.params, key)
                if found:
                    in_run[key] = value
            for flat, index in zip(flats, lr.indices, strict=True):
                label = {}
                for key in candidates:
                    if key in in_trial and in_trial[key] in flat:
                        label[key] = flat[in_trial[key]]
                    elif key in in_run:
                        label[key] = in_run[key]
                rows.append((label, flat, lr.name, (identity, lr.run.seed, index)))
        present = [k for k in candidates if any(k in r[0] for r in rows)]
        missing = [k for k in options.by if k not in present]
        if missing and rows:
            from manipcli.errors import BadInput

            raise BadInput(
                f"--by {missing[0]}: no {self.name} trial or run has that key",
                "group by a trial field or a run parameter, e.g. --by hand",
            )
        values = {k: {_hashable(r[0].get(k)) for r in rows} for k in present}
        keys = [k for k in present if len(values[k]) > 1 or k in options.by]
        common = {k: rows[0][0].get(k) for k in present if k not in keys}
        if not keys:  # one condition: label it with what it is
            keys, common = present, {}
        groups: dict[tuple, Group] = {}
        first: dict[tuple, str] = {}  # (group, identity, seed, index) → the run that has it
        for label, flat, run_name, draw in rows:
            key = tuple(_hashable(label.get(k)) for k in keys)
            g = groups.get(key)
            if g is None:
                g = groups[key] = Group({k: label.get(k) for k in keys})
            if run_name not in g.runs:
                g.runs.append(run_name)
            earlier = first.setdefault((key, *draw), run_name)
            if earlier != run_name:
                _, count = g.repeats.get(run_name, (earlier, 0))
                g.repeats[run_name] = (earlier, count + 1)
                continue
            g.trials.append(flat)
        ordered = sorted(groups.values(), key=lambda g: [str(_hashable(g.label[k])) for k in keys])
        return ordered, common, keys

    # -- summary --------------------------------------------------------------------------
    def summarise(self, runs: list[LoadedRun], options: Options) -> Section:
        section = Section(self.name, self.title if self.name != "generic" else "other runs", runs)
        generic = self.name == "generic"
        section.tables.append(runs_table(runs, "other runs" if generic else f"{self.name} runs"))
        section.notes.extend(truncation_notes(runs))
        all_flats = [f for lr in runs for f in lr.flat_trials()]
        if not all_flats:
            section.data["groups"] = []
            return section
        groups, common, keys = self.group(runs, options)
        section.groups = groups
        success = self.success_field(all_flats)
        failure = self.failure_field(all_flats)
        actions = self.action_field(all_flats)
        timings = self.timing_fields(all_flats)
        section.data.update(
            {
                "keys": keys,
                "common": common,
                "fields": {
                    "success": success,
                    "failure": failure,
                    "actions": actions,
                    "timings": timings,
                },
                "confidence": options.confidence,
                "interval": options.interval,
            }
        )
        section.data["groups"] = [
            self.group_stats(g, success, failure, actions, timings, options) for g in groups
        ]
        section.notes.extend(
            f"{name}: {count} trials repeat {earlier}'s (the same command and seed, "
            f"the same trial indices): counted once"
            for g in groups
            for name, (earlier, count) in g.repeats.items()
        )
        if common:
            section.notes.append(
                "common to all trials: "
                + ", ".join(f"{k}={_fmt_value(v)}" for k, v in common.items())
            )
        if success:
            section.tables.append(self.success_table(section, keys, options))
        comparisons = self.compare(groups, section.data["groups"], keys, success, timings)
        section.data["comparisons"] = comparisons
        if comparisons:
            section.tables.append(self.comparison_table(comparisons, success, timings))
        if timings:
            section.tables.append(self.timing_table(groups, section.data["groups"], keys, timings))
        if failure and any(gs.get("failures") for gs in section.data["groups"]):
            section.tables.append(self.failure_table(groups, section.data["groups"], keys))
        section.figures = self.figures(section, options)
        return section

    def group_stats(self, g, success, failure, actions, timings, options) -> dict[str, Any]:
        out: dict[str, Any] = {
            "label": g.label,
            "name": g.name(),
            "runs": g.runs,
            "trials": len(g.trials),
            "repeated": sum(count for _, count in g.repeats.values()),
        }
        if success:
            outcomes = [_as_bool(t.get(success)) for t in g.trials]
            outcomes = [o for o in outcomes if o is not None]
            n, s = len(outcomes), sum(outcomes)
            lo, hi = stats.interval(s, n, options.confidence, options.interval)
            out.update(
                {"n": n, "successes": s, "success_rate": s / n if n else None, "ci": [lo, hi]}
            )
            if failure:
                causes: dict[str, int] = {}
                for t in g.trials:
                    if _as_bool(t.get(success)) is False:
                        cause = t.get(failure) or "unknown"
                        causes[str(cause)] = causes.get(str(cause), 0) + 1
                out["failures"] = dict(sorted(causes.items(), key=lambda kv: (-kv[1], kv[0])))
        if actions:
            pairs = [
                (self.n_actions(t.get(actions)), _as_bool(t.get(success)) if success else None)
                for t in g.trials
            ]
            counts = [a for a, _ in pairs if a is not None]
            out["actions"] = stats.spread(counts)
            if success:
                by_count: dict[int, list[int]] = {}
                for a, ok in pairs:
                    if a is not None and ok is not None:
                        by_count.setdefault(int(a), [0, 0])
                        by_count[int(a)][0] += int(ok)
                        by_count[int(a)][1] += 1
                out["success_by_actions"] = {str(k): v for k, v in sorted(by_count.items())}
        out["timings"] = {
            key: stats.spread(v for t in g.trials for v in (_numbers(t.get(key)) or []))
            for key in timings
        }
        return out

    def success_table(self, section: Section, keys: list[str], options: Options) -> Table:
        level = f"{100 * options.confidence:g}%"
        fields = section.data["fields"]
        cols = [
            *(keys or ["group"]),
            "trials",
            "successes",
            f"success [{level} {options.interval}]",
        ]
        if fields["actions"]:
            cols.append("mean actions")
        rows = []
        for gs in section.data["groups"]:
            cells = [_fmt_value(gs["label"][k]) for k in keys] if keys else ["all"]
            rate = gs["success_rate"]
            cells += [
                str(gs["n"]),
                str(gs["successes"]),
                fmt_rate(rate, *gs["ci"]) if rate is not None else "–",
            ]
            if fields["actions"]:
                cells.append(fmt_num(gs["actions"].get("mean")))
            rows.append(cells)
        return Table(f"{self.name}: success ({fields['success']})", cols, rows)

    def compare(self, groups, group_stats, keys, success, timings) -> list[dict[str, Any]]:
        out: list[dict[str, Any]] = []
        for (i, a), (j, b) in itertools.combinations(enumerate(groups), 2):
            differ = [k for k in keys if _hashable(a.label[k]) != _hashable(b.label[k])]
            if len(differ) != 1:
                continue
            same = {k: a.label[k] for k in keys if k not in differ}
            item: dict[str, Any] = {
                "key": differ[0],
                "a": a.label[differ[0]],
                "b": b.label[differ[0]],
                "same": same,
            }
            sa, sb = group_stats[i], group_stats[j]
            if success and sa.get("n") and sb.get("n"):
                item["success"] = stats.compare_rates(
                    sa["successes"], sa["n"], sb["successes"], sb["n"]
                ).as_dict()
            item["timings"] = {}
            for key in timings:
                va = [v for t in a.trials for v in (_numbers(t.get(key)) or [])]
                vb = [v for t in b.trials for v in (_numbers(t.get(key)) or [])]
                p = stats.mann_whitney(va, vb)
                if p is not None:
                    item["timings"][key] = {
                        "median_a": sa["timings"][key].get("p50"),
                        "median_b": sb["timings"][key].get("p50"),
                        "p_value": p,
                        "test": "mann-whitney-u",
                    }
            out.append(item)
            if len(out) >= MAX_COMPARISONS:
                break
        # the key compared first, then what is held the same
        keyed = {k: i for i, k in enumerate(keys)}
        out.sort(key=lambda c: (keyed[c["key"]], [str(_hashable(v)) for v in c["same"].values()]))
        return out

    def comparison_table(self, comparisons, success, timings) -> Table:
        cols = ["a vs b", "same"]
        if success:
            cols += ["success a", "success b", "a − b", "p"]
        timing = next(iter(timings), None)
        if timing:
            cols += [f"{timing} median a", "median b", "p (timing)"]
        rows = []
        for c in comparisons:
            same = ", ".join(f"{k}={_fmt_value(v)}" for k, v in c["same"].items()) or "–"
            cells = [f"{c['key']}: {_fmt_value(c['a'])} vs {_fmt_value(c['b'])}", same]
            if success:
                s = c.get("success")
                if s:
                    cells += [
                        f"{100 * s['rate_a']:.1f}%",
                        f"{100 * s['rate_b']:.1f}%",
                        f"{100 * s['difference']:+.1f} pp",
                        fmt_p(s["p_value"]),
                    ]
                else:
                    cells += ["–"] * 4
            if timing:
                t = c["timings"].get(timing)
                cells += (
                    [fmt_num(t["median_a"]), fmt_num(t["median_b"]), fmt_p(t["p_value"])]
                    if t
                    else ["–"] * 3
                )
            rows.append(cells)
        tests = "Fisher's exact test (two-proportion z test above 1,000 trials)" if success else ""
        if timing:
            tests += ("; " if tests else "") + "timings: Mann–Whitney U"
        return Table(
            f"{self.name}: comparisons (groups that differ in one key)",
            cols,
            rows,
            caption=f"two-sided p-values; {tests}",
        )

    def timing_table(self, groups, group_stats, keys, timings) -> Table:
        cols = [*(keys or ["group"]), "timing", "n", "median", "p90", "p95", "max", "mean"]
        rows = []
        for g, gs in zip(groups, group_stats, strict=True):
            cells = [_fmt_value(g.label[k]) for k in keys] if keys else ["all"]
            for key, unit in timings.items():
                s = gs["timings"][key]
                if not s.get("n"):
                    continue
                rows.append(
                    [
                        *cells,
                        f"{key} ({unit})",
                        str(s["n"]),
                        *(fmt_num(s[q]) for q in ("p50", "p90", "p95", "max", "mean")),
                    ]
                )
        return Table(f"{self.name}: timings", cols, rows)

    def failure_table(self, groups, group_stats, keys) -> Table:
        causes = sorted({c for gs in group_stats for c in gs.get("failures", {})})
        cols = [*(keys or ["group"]), "failures", *causes]
        rows = []
        for g, gs in zip(groups, group_stats, strict=True):
            f = gs.get("failures", {})
            cells = [_fmt_value(g.label[k]) for k in keys] if keys else ["all"]
            rows.append([*cells, str(sum(f.values())), *(str(f.get(c, 0)) for c in causes)])
        return Table(f"{self.name}: failures by cause", cols, rows)

    # -- figures ---------------------------------------------------------------------------
    def figures(self, section: Section, options: Options) -> list[Figure]:
        data = section.data
        groups = data.get("groups") or []
        if not groups:
            return []
        fields = data["fields"]
        keys = data["keys"]
        out: list[Figure] = []
        stem = self.name
        level = f"{100 * options.confidence:g}%"
        if fields["success"] and any(g.get("n") for g in groups):
            if plots.series_count(groups, keys) <= plots.MAX_SERIES:
                out.append(
                    Figure(
                        f"{stem}-success",
                        f"{self.name}: success rate with {level} {options.interval} intervals",
                        lambda fig: plots.success_rates(fig, groups, keys, level),
                    )
                )
            if (
                fields["actions"]
                and any(g.get("actions", {}).get("n") for g in groups)
                and plots.line_count(groups, keys) <= plots.MAX_SERIES
            ):
                out.append(
                    Figure(
                        f"{stem}-success-vs-actions",
                        f"{self.name}: success rate against number of actions",
                        lambda fig: plots.success_vs_actions(fig, groups, keys),
                    )
                )
            if (
                fields["failure"]
                and any(g.get("failures") for g in groups)
                and len(groups) <= plots.MAX_BARS
            ):
                out.append(
                    Figure(
                        f"{stem}-failures",
                        f"{self.name}: failures by cause",
                        lambda fig: plots.failures(fig, groups),
                    )
                )
        timed = [
            k for k in fields["timings"] if any(g["timings"][k].get("n", 0) > 1 for g in groups)
        ]
        if timed:
            values = self.timing_values(section.groups, keys, timed)
            out.append(
                Figure(
                    f"{stem}-timings",
                    f"{self.name}: timing histograms",
                    lambda fig: plots.timing_histograms(fig, values, fields["timings"]),
                    size=(7.0, 2.6 * len(timed) + 0.6),
                )
            )
        belief = plots.belief_snapshots_figure(section.runs, options, stem)
        if belief is not None:
            out.append(belief)
        return out

    def timing_values(self, groups, keys, timed) -> dict[str, dict[str, list[float]]]:
        """timing field → group name → pooled values (one "all groups" entry when there
        are more groups than one chart can tell apart, ``plots.MAX_SERIES``)."""
        values = {
            key: {
                g.name(keys): [v for t in g.trials for v in (_numbers(t.get(key)) or [])]
                for g in groups
            }
            for key in timed
        }
        if len(groups) <= plots.MAX_SERIES:
            return values
        return {
            key: {f"all {len(groups)} groups": [v for vs in by.values() for v in vs]}
            for key, by in values.items()
        }
