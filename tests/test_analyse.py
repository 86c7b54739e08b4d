"""manip analyse's core: statistics, grouping and comparison, filters, figures, truncated runs."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from analyse_helpers import spatial_run, tactile_run
from scipy.stats import fisher_exact

from manipcli.analysis import Options, analyse, load_runs, plots, stats, write_outputs
from manipcli.errors import BadInput

PNG = b"\x89PNG\r\n\x1a\n"


# -- statistics ------------------------------------------------------------------------------


def test_binomial_intervals_match_published_values():
    # 8 of 10 at 95%: Wilson (0.490, 0.943), Clopper–Pearson (0.444, 0.975) (Newcombe 1998)
    assert stats.wilson(8, 10) == pytest.approx((0.4902, 0.9433), abs=5e-4)
    assert stats.clopper_pearson(8, 10) == pytest.approx((0.4439, 0.9748), abs=5e-4)
    assert stats.wilson(0, 20)[0] == 0.0 and stats.wilson(20, 20)[1] == 1.0
    assert stats.clopper_pearson(0, 20) == pytest.approx((0.0, 0.1684), abs=5e-4)


def test_wilson_interval_covers_at_its_level():
    import numpy as np

    rng = np.random.default_rng(7)
    p, n = 0.3, 60
    hits = rng.binomial(n, p, 3000)
    covered = np.mean([lo <= p <= hi for lo, hi in (stats.wilson(int(k), n, 0.9) for k in hits)])
    assert 0.87 < covered < 0.93


def test_rate_difference_uses_fisher_exact_and_z_for_large_samples():
    # Fisher's lady tasting tea: 3 of 4 against 1 of 4, two-sided p = 0.4857
    d = stats.compare_rates(3, 4, 1, 4)
    assert d.test == "fisher-exact" and d.p_value == pytest.approx(0.4857, abs=1e-4)
    assert d.difference == pytest.approx(0.5)
    big = stats.compare_rates(600, 1000, 540, 1000)
    assert big.test == "two-proportion-z" and big.p_value == pytest.approx(0.0069, abs=5e-4)


def test_spread_percentiles_ignore_non_finite():
    s = stats.spread([1, 2, 3, 4, float("nan"), 100])
    assert s["n"] == 5 and s["p50"] == 3 and s["max"] == 100
    assert stats.spread([]) == {"n": 0}


# -- kinds still to come, written as their branches write them ------------------------------------


def test_strategies_compared_with_actions_timings_failures_and_beliefs(tmp_path):
    runs = tmp_path / "runs"
    tactile_run(runs, "open-loop", [True] * 3 + [False] * 9, seed=1)
    tactile_run(runs, "rrg-goal", [True] * 11 + [False] * 1, seed=2)
    tactile_run(runs, "rrg-goal", [True] * 6, seed=3)
    (section,) = analyse(load_runs([str(runs)]), Options(confidence=0.9))
    assert section.kind == "simulate-tactile"
    data = section.data
    assert data["keys"] == ["strategy"]
    assert data["common"] == {"object": "drill", "uncertainty": "high", "target_success": 0.9}
    assert data["fields"]["actions"] == "n_actions" and "selection_ms" in data["fields"]["timings"]
    ol, rg = data["groups"]
    assert (ol["n"], ol["successes"], rg["n"], rg["successes"]) == (12, 3, 18, 17)
    (cmp,) = data["comparisons"]
    assert cmp["success"]["p_value"] == pytest.approx(fisher_exact([[3, 9], [17, 1]]).pvalue)
    assert sum(ol["failures"].values()) == 9
    # list-valued timings are pooled over every action of every trial
    n_selections = sum(
        len(t["selection_ms"])
        for lr in section.runs
        for t in lr.trials
        if t["strategy"] == "rrg-goal"
    )
    assert rg["timings"]["selection_ms"]["n"] == n_selections
    names = {f.name for f in section.figures}
    assert {
        "simulate-tactile-success",
        "simulate-tactile-success-vs-actions",
        "simulate-tactile-failures",
        "simulate-tactile-timings",
    } <= names
    assert any(n.startswith("simulate-tactile-belief-trial-") for n in names)
    # by default the first trial whose belief changed: open-loop trials have one snapshot
    run_name, trial, snaps = plots.belief_snapshots(section.runs, None)
    assert len(snaps) > 1 and "open-loop" not in str(
        next(lr.run.argv for lr in section.runs if lr.name == run_name)
    )


def test_runs_of_one_command_on_one_seed_count_each_trial_once(tmp_path):
    # a trial is drawn from its run's command, seed and index: the same command redone
    # with more trials (on more workers) repeats the shorter run's, and pooling both would
    # count them twice
    runs = tmp_path / "runs"
    outcomes = [True] * 8 + [False] * 4
    short = tactile_run(runs, "rrg-goal", outcomes[:6], seed=2)
    longer = tactile_run(runs, "rrg-goal", outcomes, seed=2, extra_argv=("--workers", "2"))
    tactile_run(runs, "rrg-goal", [False] * 3, seed=3)
    tactile_run(runs, "open-loop", [True] * 6, seed=2)  # another condition: not a repeat
    # an option that is no condition key but changes the trials: pooled, not a repeat
    tactile_run(runs, "rrg-goal", [False] * 2, seed=2, extra_argv=("--max-actions", "3"))
    (section,) = analyse(load_runs([str(runs)]), Options())
    ol, rg = section.data["groups"]
    assert (rg["n"], rg["successes"], rg["repeated"]) == (17, 8, 6)
    assert (ol["n"], ol["repeated"]) == (6, 0)
    assert len(rg["runs"]) == 4
    assert f"{longer.name}: 6 trials repeat {short.name}'s" in " ".join(section.notes)


def test_belief_snapshots_of_a_chosen_trial(tmp_path):
    tactile_run(tmp_path / "runs", "rrg-goal", [True, False, True], seed=4)
    sections = analyse(load_runs([str(tmp_path / "runs")]), Options(trial=2))
    written = write_outputs(sections, plots_dir=tmp_path / "plots")
    belief = [p for p in written["figures"] if "belief" in Path(p).name]
    assert [Path(p).name for p in belief] == ["simulate-tactile-belief-trial-2.png"]
    assert Path(belief[0]).read_bytes().startswith(PNG)
    _, trial, snaps = plots.belief_snapshots(sections[0].runs, 2)
    steps = sections[0].runs[0].trials[2]["n_actions"]
    assert trial == 2 and len(snaps) == steps  # one snapshot per action of that trial


def test_where_on_trial_fields_of_synthetic_runs(tmp_path):
    runs = tmp_path / "runs"
    tactile_run(runs, "rrg-goal", [True, False, True, True], seed=5)
    spatial_run(runs)
    kept = load_runs([str(runs)], where=["success=false"])
    assert kept and all(t["success"] is False for lr in kept for t in lr.trials)
    assert sum(lr.filtered_out for lr in kept) == 5
    only = load_runs([str(runs)], where=["mode=dynamic"])
    assert [lr.run.command for lr in only] == ["simulate-conveyor"]


def test_json_is_one_object_on_stdout(manip, tmp_path):
    spatial_run(tmp_path / "runs")
    r = manip("analyse", "runs", "--json", cwd=tmp_path)
    assert r.returncode == 0, r
    out = json.loads(r.stdout)
    (group,) = out["kinds"]["simulate-conveyor"]["groups"]
    assert group["successes"] == 2 and group["failures"] == {"no plan in time": 1}
    assert set(group["timings"]) == {"perception_ms", "planning_ms"}


def test_truncated_run_keeps_the_trials_of_complete_chunks(tmp_path):
    path = tactile_run(tmp_path, "rrg-goal", [True, False] * 20, seed=6)
    data = path.read_bytes()
    cut = tmp_path / "cut" / "cut.mcap"
    cut.parent.mkdir()
    cut.write_bytes(data[: int(len(data) * 0.6)])
    (section,) = analyse(load_runs([str(cut)]))
    (group,) = section.data["groups"]
    assert 0 < group["n"] < 40
    assert group["successes"] == (group["n"] + 1) // 2  # the first trials, intact
    assert any("cut short" in note for note in section.notes)


def test_own_runs_are_not_analysed(manip, tmp_path):
    spatial_run(tmp_path / "runs")
    first = manip("analyse", "runs", "--json", cwd=tmp_path).json()
    second = manip("analyse", "runs", "--json", cwd=tmp_path).json()
    assert len(list((tmp_path / "runs").glob("*-analyse-*.mcap"))) == 2
    assert first["runs"] == second["runs"] and len(second["runs"]) == 1


def test_by_groups_on_request_and_refuses_unknown_keys(tmp_path):
    runs = tmp_path / "runs"
    tactile_run(runs, "rrg-goal", [True, False, True, True], seed=8)
    tactile_run(runs, "open-loop", [False, False, True], seed=9)
    (section,) = analyse(load_runs([str(runs)]), Options(by=("uncertainty",)))
    (group,) = section.data["groups"]  # strategy pooled: only uncertainty groups
    assert group["label"] == {"uncertainty": "high"} and group["n"] == 7
    with pytest.raises(BadInput, match="--by colour"):
        analyse(load_runs([str(runs)]), Options(by=("colour",)))


def test_success_against_actions_joins_target_success_levels(tmp_path):
    runs = tmp_path / "runs"
    for i, (strategy, target) in enumerate(
        [("rrg-goal", 0.5), ("rrg-goal", 0.9), ("rrg-info", 0.5), ("rrg-info", 0.9)]
    ):
        tactile_run(runs, strategy, [True, True, False, True], seed=10 + i, target=target)
    (section,) = analyse(load_runs([str(runs)]))
    # the config value is one key, found by its last part, not a second copy of it
    assert section.data["keys"] == ["strategy", "target_success"]
    assert len(section.data["groups"]) == 4
    from matplotlib.figure import Figure

    fig = Figure()
    plots.success_vs_actions(fig, section.data["groups"], section.data["keys"])
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_legend().get_texts()] == [
        "strategy=rrg-goal",
        "strategy=rrg-info",
    ]


def test_the_tactile_papers_figures_from_one_folder_of_runs(tmp_path):
    """Figures 7/8 (success by object per uncertainty, at target 0.9) and Figure 9 (the
    drill at high uncertainty: success against mean actions per strategy and depth, the
    target success varied) come out of one folder holding every run of the results
    script's kinds, with rrg-goal pooled over runs with and without a depth."""
    from matplotlib.figure import Figure

    runs = tmp_path / "runs"
    seed = iter(range(100, 200))
    for obj in ("box", "drill"):
        for level in ("low", "high"):
            tactile_run(runs, "open-loop", [True, False], next(seed), obj=obj, uncertainty=level)
            tactile_run(runs, "rrg-goal", [True, True], next(seed), obj=obj, uncertainty=level)
            tactile_run(
                runs, "rrg-info", [True, True], next(seed), obj=obj, uncertainty=level, depth=2
            )
    # Figure 9: success rises with the actions spent, more so for the deeper lookahead
    fig9 = {("rrg-goal", None): (4, 8), ("rrg-info", 1): (3, 6), ("rrg-info", 2): (2, 4)}
    for (strategy, depth), (few, many) in fig9.items():
        for target, n_actions, ok in ((0.5, few, [True, False]), (0.9, many, [True] * 2)):
            tactile_run(  # with its own trial count, as FIG9_TRIALS gives: still pooled
                runs,
                strategy,
                ok,
                next(seed),
                target,
                depth=depth,
                actions=[n_actions] * 2,
                trials=50,
            )
    (section,) = analyse(load_runs([str(runs)]), Options(confidence=0.9))
    by_name = {f.name: f for f in section.figures}
    assert {"simulate-tactile-success-low", "simulate-tactile-success-high"} <= set(by_name)
    fig = Figure()
    by_name["simulate-tactile-success-high"].draw(fig)
    (ax,) = fig.axes
    assert [t.get_text() for t in ax.get_xticklabels()] == ["box", "drill"]
    # the drill's extra depth (run on one object of the two) is Figure 9's, not this one's
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert legend == ["strategy=open-loop", "strategy=rrg-goal", "strategy=rrg-info, depth=2"]
    assert "simulate-tactile-success-vs-actions-box-high" not in by_name  # no targets varied
    fig = Figure()
    by_name["simulate-tactile-success-vs-actions-drill-high"].draw(fig)
    (ax,) = fig.axes
    lines = {c.get_label(): c.lines[0] for c in ax.containers}  # one errorbar per line
    assert sorted(lines) == [
        "strategy=rrg-goal",
        "strategy=rrg-info, depth=1",
        "strategy=rrg-info, depth=2",
    ]
    groups = {
        (g["label"]["strategy"], g["label"]["depth"], g["label"]["target_success"]): g
        for g in section.data["groups"]
        if g["label"]["object"] == "drill" and g["label"]["uncertainty"] == "high"
    }
    # at 0.9 the Figure-8 run and the Figure-9 run pool (2 + 2 trials), rrg-goal's too
    assert groups[("rrg-goal", None, 0.9)]["n"] == groups[("rrg-info", 2, 0.9)]["n"] == 4
    for (strategy, depth), (few, many) in fig9.items():
        lo, hi = groups[(strategy, depth, 0.5)], groups[(strategy, depth, 0.9)]
        assert lo["success_rate"] == 0.5 and hi["success_rate"] == 1.0
        assert lo["actions"]["mean"] == few
        if depth == 1:  # (the others' 0.9 pools the Figure-8 run's trials)
            assert hi["actions"]["mean"] == many
    # each line runs through its targets: x mean actions, y success rate (%)
    xs, ys = lines["strategy=rrg-info, depth=1"].get_data()
    assert list(xs) == [3.0, 6.0] and list(ys) == [50.0, 100.0]
    labels = sorted(t.get_text() for t in ax.texts)
    assert labels == sorted(["0.5", "0.9"] * 3)


def test_markdown_report_links_figures_in_the_plots_folder(tmp_path):
    import re

    tactile_run(tmp_path / "runs", "rrg-goal", [True, False, True], seed=12)
    sections = analyse(load_runs([str(tmp_path / "runs")]))
    report = tmp_path / "docs" / "results.md"
    written = write_outputs(sections, plots_dir=tmp_path / "figures", report=report)
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report.read_text())
    assert sorted(links) == sorted(f"../figures/{Path(p).name}" for p in written["figures"])
    assert all((report.parent / link).read_bytes().startswith(PNG) for link in links)
    assert not (tmp_path / "docs" / "results_files").exists()


def test_charts_of_every_group_are_left_out_when_too_crowded_to_read(tmp_path):
    """The report's 100-odd conditions: one chart with a bar, a line or a histogram per
    group has more colours than can be told apart. The generic success and failures charts
    are then left out (the tables carry every group, the paper's split charts remain)
    and the timing histograms pool the groups; a handful of groups keep them all."""
    from matplotlib.figure import Figure

    def names(section):
        return {f.name for f in section.figures}

    few = tmp_path / "few"
    for i, strategy in enumerate(("open-loop", "rrg-goal")):
        tactile_run(few, strategy, [True, False, True], seed=300 + i)
    (section,) = analyse(load_runs([str(few)]))
    assert {"simulate-tactile-success", "simulate-tactile-failures"} <= names(section)

    many = tmp_path / "many"
    seed = iter(range(400, 500))
    objects = [f"obj{i}" for i in range(plots.MAX_SERIES // 2 + 1)]
    for obj in objects:
        for strategy in ("open-loop", "rrg-goal", "rrg-info"):
            for level in ("low", "high"):
                tactile_run(many, strategy, [True, False], next(seed), obj=obj, uncertainty=level)
    (section,) = analyse(load_runs([str(many)]))
    groups = section.data["groups"]
    assert len(groups) == 6 * len(objects) > plots.MAX_BARS
    assert plots.series_count(groups, section.data["keys"]) <= plots.MAX_SERIES  # by object
    got = names(section)
    # x: objects, colour: strategy — readable, so drawn; one bar per group: not
    assert "simulate-tactile-success" in got and "simulate-tactile-failures" not in got
    assert {"simulate-tactile-success-low", "simulate-tactile-success-high"} <= got
    # one line per object, strategy and level: more than a legend can tell apart
    assert plots.line_count(groups, section.data["keys"]) > plots.MAX_SERIES
    assert "simulate-tactile-success-vs-actions" not in got
    timings = next(f for f in section.figures if f.name == "simulate-tactile-timings")
    fig = Figure()
    timings.draw(fig)
    for ax in fig.axes:
        assert len(ax.patches) == 1  # one pooled histogram per timing field


def test_a_markdown_report_removes_the_figures_it_no_longer_links(tmp_path):
    """Its own ``<stem>_files/`` folder keeps only the figures the report links: a figure
    an earlier report drew (here: a file no report of these runs draws) is removed, while a
    ``--plots`` folder is the user's and keeps everything."""
    import re

    tactile_run(tmp_path / "runs", "rrg-goal", [True, False, True], seed=12)
    sections = analyse(load_runs([str(tmp_path / "runs")]))
    report = tmp_path / "docs" / "results.md"
    own = tmp_path / "docs" / "results_files"
    own.mkdir(parents=True)
    (own / "simulate-tactile-old-chart.png").write_bytes(PNG)
    (own / "notes.txt").write_text("not a figure")
    written = write_outputs(sections, report=report)
    links = re.findall(r"!\[[^\]]*\]\(([^)]+)\)", report.read_text())
    assert links and sorted((report.parent / link).name for link in links) == sorted(
        p.name for p in own.glob("*.png")
    )
    assert written["removed"] == [str(own / "simulate-tactile-old-chart.png")]
    assert (own / "notes.txt").exists()
    plots = tmp_path / "plots"
    plots.mkdir()
    (plots / "mine.png").write_bytes(PNG)
    written = write_outputs(sections, plots_dir=plots, report=tmp_path / "other.md")
    assert (plots / "mine.png").exists() and written["removed"] == []
