"""Matplotlib drawings of analysed runs. Each function fills a given ``Figure``.

The functions take the plain data of ``Section.data`` (lists and dicts), not runs, so
kinds can reuse them. ``render`` draws a ``results.Figure`` to PNG bytes with the Agg
backend (no display is needed).
"""

from __future__ import annotations

import io
import math
from typing import Any

import numpy as np

BELIEF_PANELS = 8


def render(figure, dpi: int = 110) -> bytes:
    """PNG bytes of a ``results.Figure``."""
    import matplotlib

    matplotlib.use("Agg", force=True)
    from matplotlib.figure import Figure as MplFigure

    fig = MplFigure(figsize=figure.size, layout="constrained")
    fig.suptitle(figure.title, fontsize="medium")
    figure.draw(fig)
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=dpi, metadata={"Software": None})
    return buf.getvalue()


def _label(value: Any) -> str:
    return f"{value:g}" if isinstance(value, float) else str(value)


def _series(groups: list[dict], keys: list[str]) -> tuple[list[str], dict[str, dict[str, dict]]]:
    """Categories on x (objects when there are several) and series of the other keys."""
    x_key = "object" if "object" in keys and len(keys) > 1 else None
    rest = [k for k in keys if k != x_key]
    cats: list[str] = []
    series: dict[str, dict[str, dict]] = {}
    for g in groups:
        cat = (
            _label(g["label"][x_key])
            if x_key
            else ", ".join(_label(g["label"][k]) for k in rest) or "all"
        )
        name = (
            ", ".join(f"{k}={_label(g['label'][k])}" for k in rest if g["label"].get(k) is not None)
            if x_key
            else ""
        )
        if cat not in cats:
            cats.append(cat)
        series.setdefault(name, {})[cat] = g
    return cats, series


def success_rates(fig, groups: list[dict], keys: list[str], level: str) -> None:
    """Bars of success rate with their interval, by object (x) and the other keys (colour)."""
    ax = fig.subplots()
    cats, series = _series([g for g in groups if g.get("n")], keys)
    width = 0.8 / max(1, len(series))
    x = np.arange(len(cats))
    for i, (name, by_cat) in enumerate(series.items()):
        rates, lo, hi, pos = [], [], [], []
        for j, cat in enumerate(cats):
            g = by_cat.get(cat)
            if g is None:
                continue
            rates.append(100 * g["success_rate"])
            lo.append(100 * (g["success_rate"] - g["ci"][0]))
            hi.append(100 * (g["ci"][1] - g["success_rate"]))
            pos.append(x[j] + (i - (len(series) - 1) / 2) * width)
        ax.bar(pos, rates, width * 0.9, yerr=[lo, hi], capsize=3, label=name or None)
    ax.set_xticks(
        x, cats, rotation=20 if len(cats) > 4 else 0, ha="right" if len(cats) > 4 else "center"
    )
    ax.set_ylim(0, 105)
    ax.set_xlabel("object" if "object" in keys and len(keys) > 1 else ", ".join(keys))
    ax.set_ylabel(f"success rate (%), {level} interval")
    ax.grid(axis="y", alpha=0.3)
    if len(series) > 1 or next(iter(series), ""):
        ax.legend(fontsize="small")


ALONG_LINE = ("target_success",)  # keys that move a point along its line, not a new line

#: a chart draws at most this many series (bars of one colour, lines, histograms): beyond
#: it the legend no longer fits and the colours repeat, so the generic charts are left out
#: (the tables give every group) and timing histograms pool the groups
MAX_SERIES = 12
#: at most this many groups' bars in one failures chart (one labelled bar per group)
MAX_BARS = 30


def series_count(groups: list[dict], keys: list[str]) -> int:
    """How many series ``success_rates`` would draw for these groups."""
    return len(_series([g for g in groups if g.get("n")], keys)[1])


def _lines(groups: list[dict], keys: list[str]) -> dict[str, list[dict]]:
    """``success_vs_actions``'s lines: name → the groups on it (those with actions)."""
    line_keys = [k for k in keys if k not in ALONG_LINE]
    lines: dict[str, list[dict]] = {}
    for g in groups:
        if not g.get("n") or not g.get("actions", {}).get("n"):
            continue
        name = ", ".join(
            f"{k}={_label(g['label'][k])}" for k in line_keys if g["label"].get(k) is not None
        )
        lines.setdefault(name, []).append(g)
    return lines


def line_count(groups: list[dict], keys: list[str]) -> int:
    """How many lines ``success_vs_actions`` would draw for these groups."""
    return len(_lines(groups, keys))


def success_vs_actions(
    fig, groups: list[dict], keys: list[str], annotate: str | None = None
) -> None:
    """Each group's success rate against its mean number of actions.

    Groups that differ only in a key of ``ALONG_LINE`` (the target success rate, as in the
    tactile paper's Fig. 9) are joined by one line; the other keys name the lines (a key
    a group does not have, such as rrg-goal's depth, is left out of its name).
    ``annotate``: a key whose value labels each point.
    """
    ax = fig.subplots()
    lines = _lines(groups, keys)
    for name, gs in lines.items():
        gs = sorted(gs, key=lambda g: g["actions"]["mean"])
        xs = [g["actions"]["mean"] for g in gs]
        ys = [100 * g["success_rate"] for g in gs]
        err = [
            [100 * (g["success_rate"] - g["ci"][0]) for g in gs],
            [100 * (g["ci"][1] - g["success_rate"]) for g in gs],
        ]
        ax.errorbar(xs, ys, yerr=err, marker="o", capsize=3, label=name or None)
        if annotate:
            for g, x, y in zip(gs, xs, ys, strict=True):
                value = g["label"].get(annotate)
                if value is not None:
                    ax.annotate(
                        _label(value), (x, y), textcoords="offset points", xytext=(4, 4),
                        fontsize="x-small",
                    )  # fmt: skip
    ax.set_xlabel("mean number of actions")
    ax.set_ylabel("success rate (%)")
    ax.set_ylim(0, 105)
    ax.grid(alpha=0.3)
    if any(lines):
        ax.legend(fontsize="small")


def failures(fig, groups: list[dict]) -> None:
    """Stacked horizontal bars: each group's failures split by cause."""
    ax = fig.subplots()
    causes = sorted({c for g in groups for c in g.get("failures", {})})
    names = [g["name"] for g in groups]
    left = np.zeros(len(groups))
    for cause in causes:
        counts = np.array([g.get("failures", {}).get(cause, 0) for g in groups], dtype=float)
        ax.barh(names, counts, left=left, label=cause)
        left += counts
    ax.invert_yaxis()
    ax.set_xlabel("failed trials")
    ax.legend(fontsize="small")
    ax.grid(axis="x", alpha=0.3)


def timing_histograms(
    fig, values: dict[str, dict[str, list[float]]], units: dict[str, str]
) -> None:
    """One panel per timing field; one step histogram per group, on a log axis if wide."""
    axes = fig.subplots(len(values), 1, squeeze=False)[:, 0]
    for ax, (key, by_group) in zip(axes, values.items(), strict=True):
        pooled = np.array([v for vs in by_group.values() for v in vs if math.isfinite(v)])
        if pooled.size == 0:
            continue
        lo, hi = float(pooled.min()), float(pooled.max())
        log = lo > 0 and hi / lo > 30
        bins = np.geomspace(lo, hi, 30) if log else np.linspace(lo, hi if hi > lo else lo + 1, 30)
        for name, vs in by_group.items():
            if vs:
                ax.hist(
                    vs, bins=bins, histtype="step", linewidth=1.5, label=f"{name} (n={len(vs)})"
                )
        if log:
            ax.set_xscale("log")
        ax.set_xlabel(f"{key} ({units.get(key, '')})")
        ax.set_ylabel("count")
        ax.grid(alpha=0.3)
        if len(by_group) > 1:
            ax.legend(fontsize="x-small")


# -- belief snapshots --------------------------------------------------------------------------


def _entity_trial(entity: dict) -> int | None:
    for item in entity.get("metadata", []) or []:
        if item.get("key") == "trial":
            try:
                return int(item.get("value"))
            except (TypeError, ValueError):
                return None
    ident = str(entity.get("id", ""))
    for prefix in ("trial/", "trial-"):
        if ident.startswith(prefix):
            head = ident[len(prefix) :].split("/", 1)[0]
            if head.isdigit():
                return int(head)
    return None


def belief_snapshots(
    runs: list, trial: int | None
) -> tuple[str, int | None, list[tuple[int, dict]]]:
    """(run name, trial, [(log time ns, entity)]) of the belief snapshots of one trial.

    Snapshots are ``foxglove.SceneUpdate`` messages on a topic whose name contains
    ``belief``; an entity belongs to trial ``i`` by its metadata ``trial=i`` or an id
    ``trial/i/...``. Without ``trial`` the first trial that has snapshots is shown;
    snapshots that name no trial are all shown.
    """
    if trial is None:
        # by default the first trial whose belief changed (more than one snapshot)
        first = None
        for lr in runs:
            snaps = _belief_entities(lr)
            for t in sorted({t for _, t, _ in snaps if t is not None}):
                picked = [(ns, e) for ns, tt, e in snaps if tt == t]
                if len(picked) > 1:
                    return lr.name, t, picked
                first = first or (lr.name, t, picked)
        if first is not None:
            return first
    return _trial_snapshots(runs, trial)


def _belief_entities(lr) -> list[tuple[int, int | None, dict]]:
    return [
        (m.log_time_ns, _entity_trial(entity), entity)
        for m in lr.run.messages
        if m.schema == "foxglove.SceneUpdate" and "belief" in m.topic
        for entity in m.data.get("entities", [])
    ]


def _trial_snapshots(
    runs: list, trial: int | None
) -> tuple[str, int | None, list[tuple[int, dict]]]:
    for lr in runs:
        snaps = _belief_entities(lr)
        if not snaps:
            continue
        trials = sorted({t for _, t, _ in snaps if t is not None})
        if trial is not None and trials and trial not in trials:
            continue
        chosen = trial if trial is not None else (trials[0] if trials else None)
        picked = [(ns, e) for ns, t, e in snaps if chosen is None or t == chosen]
        return lr.name, chosen, picked
    return "", None, []


def _primitive_points(entity: dict) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(n, 3) positions, (n, 4) colours and (n,) sizes of an entity's primitives."""
    pos, col, size = [], [], []
    for kind in ("spheres", "cubes", "cylinders", "arrows"):
        for p in entity.get(kind, []) or []:
            q = p.get("pose", {}).get("position", {})
            pos.append([q.get("x", 0.0), q.get("y", 0.0), q.get("z", 0.0)])
            c = p.get("color", {})
            col.append([c.get("r", 0.2), c.get("g", 0.4), c.get("b", 0.8), c.get("a", 1.0)])
            s = p.get("size", {}) or p.get("scale", {})
            size.append(max(float(s.get("x", 0.01)), float(s.get("y", 0.01))))
    for p in entity.get("lines", []) or []:
        c = p.get("color", {})
        for q in p.get("points", []) or []:
            pos.append([q.get("x", 0.0), q.get("y", 0.0), q.get("z", 0.0)])
            col.append([c.get("r", 0.2), c.get("g", 0.4), c.get("b", 0.8), c.get("a", 1.0)])
            size.append(float(p.get("thickness", 0.005)))
    if not pos:
        return np.zeros((0, 3)), np.zeros((0, 4)), np.zeros(0)
    return np.asarray(pos, float), np.clip(np.asarray(col, float), 0, 1), np.asarray(size, float)


def belief_snapshots_figure(runs: list, options, stem: str):
    """A ``results.Figure`` of one trial's belief snapshots, or None if the runs have none."""
    from manipcli.analysis.results import Figure

    run_name, trial, snaps = belief_snapshots(runs, options.trial)
    snaps = [(ns, e) for ns, e in snaps if _primitive_points(e)[0].size]
    if not snaps:
        return None
    if len(snaps) > BELIEF_PANELS:
        idx = np.linspace(0, len(snaps) - 1, BELIEF_PANELS).round().astype(int)
        snaps = [snaps[i] for i in idx]
    t0 = snaps[0][0]

    def draw(fig) -> None:
        cols = min(4, len(snaps))
        rows = math.ceil(len(snaps) / cols)
        axes = fig.subplots(rows, cols, squeeze=False).ravel()
        allpts = np.concatenate([_primitive_points(e)[0] for _, e in snaps])
        pad = 0.05 * max(np.ptp(allpts[:, 0]), np.ptp(allpts[:, 1]), 1e-3)
        for ax, (ns, entity) in zip(axes, snaps, strict=False):
            pts, colours, sizes = _primitive_points(entity)
            ax.scatter(
                pts[:, 0], pts[:, 1], c=colours, s=np.clip(sizes * 4000, 4, 80), linewidths=0
            )
            meta = {m.get("key"): m.get("value") for m in entity.get("metadata", []) or []}
            step = meta.get("step") or meta.get("action")
            ax.set_title(
                f"{'step ' + str(step) if step is not None else entity.get('id', '')}\n"
                f"+{(ns - t0) / 1e9:.2f} s",
                fontsize="small",
            )
            ax.set_xlim(allpts[:, 0].min() - pad, allpts[:, 0].max() + pad)
            ax.set_ylim(allpts[:, 1].min() - pad, allpts[:, 1].max() + pad)
            ax.set_aspect("equal")
            ax.tick_params(labelsize="x-small")
        for ax in axes[len(snaps) :]:
            ax.set_visible(False)

    n = len(snaps)
    return Figure(
        f"{stem}-belief-trial-{trial if trial is not None else 'all'}",
        f"belief of trial {trial} (x, y in m)\n{run_name}",
        draw,
        size=(max(5.0, min(4, n) * 2.4 + 0.4), math.ceil(n / 4) * 2.6 + 0.5),
    )


# -- calibration of predicted success (post-grasp framework, Fig. 6) ---------------------------


def reliability_diagrams(fig, entries: list[dict], level: str) -> None:
    """One column per entry: observed success against mean predicted probability per bin
    (top), and how many grasps each bin holds (bottom).

    ``entries`` are the calibration entries of the collect-task kind (``name``, ``ece``,
    ``n``, ``bins`` with ``edges``, ``count``, ``predicted``, ``observed``, ``lo``, ``hi``).
    """
    axes = fig.subplots(
        2, len(entries), squeeze=False, sharex="col", gridspec_kw={"height_ratios": [3, 1]}
    )
    for j, e in enumerate(entries):
        ax, hist = axes[0, j], axes[1, j]
        b = e["bins"]
        edges = np.asarray(b["edges"], dtype=float)
        count = np.asarray(b["count"], dtype=float)
        used = count > 0
        pred = np.asarray([np.nan if v is None else v for v in b["predicted"]], dtype=float)
        obs = np.asarray([np.nan if v is None else v for v in b["observed"]], dtype=float)
        lo, hi = np.asarray(b["lo"], dtype=float), np.asarray(b["hi"], dtype=float)
        ax.plot([0, 1], [0, 1], color="0.5", linestyle="--", linewidth=1)
        ax.fill_between(pred[used], lo[used], hi[used], alpha=0.25)
        ax.errorbar(
            pred[used],
            obs[used],
            yerr=[np.maximum(obs[used] - lo[used], 0), np.maximum(hi[used] - obs[used], 0)],
            marker="o",
            capsize=3,
        )
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.set_title(f"{e['name']}\nn={e['n']}, ECE={e['ece']:.3f}", fontsize="small")
        ax.grid(alpha=0.3)
        hist.bar(0.5 * (edges[:-1] + edges[1:]), count, width=np.diff(edges) * 0.9, color="0.6")
        hist.set_xlabel("predicted P(success)")
        hist.grid(axis="y", alpha=0.3)
    axes[0, 0].set_ylabel(f"observed success\n({level} interval)")
    axes[1, 0].set_ylabel("grasps")


def threshold_curves(fig, entries: list[dict], level: str) -> None:
    """Success rate among the grasps kept against the fraction kept, one line per entry.

    Raising the abort threshold moves each line from the right (everything kept, the
    base success rate) to the left; the band is the rate's binomial interval.
    """
    ax = fig.subplots()
    for e in entries:
        c = e["curve"]
        kept = 100 * np.asarray(c["kept"], dtype=float)
        rate = 100 * np.asarray(c["success_rate"], dtype=float)
        (line,) = ax.step(kept, rate, where="post", label=f"{e['name']} (n={e['n']})")
        ax.fill_between(
            kept,
            100 * np.asarray(c["lo"], dtype=float),
            100 * np.asarray(c["hi"], dtype=float),
            step="post",
            alpha=0.15,
            color=line.get_color(),
        )
    ax.set_xlim(100, 0)
    ax.set_ylim(0, 105)
    ax.set_xlabel("grasps kept (%), as the abort threshold rises")
    ax.set_ylabel(f"success rate of the kept (%), {level} interval")
    ax.grid(alpha=0.3)
    ax.legend(fontsize="small")
