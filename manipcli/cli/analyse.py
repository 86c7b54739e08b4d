"""``manip analyse RUN_OR_DIR…``: summaries, comparisons, plots, reports and ROS bag export."""

from pathlib import Path

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()


@command(
    app,
    "analyse",
    help="Summarise run files (files, folders, globs) per kind of run and compare runs of the "
    "same kind: success rates with binomial intervals and tests of the difference, timings "
    "with percentiles. --plots writes PNG figures, --report a Markdown or self-contained HTML "
    "report, --export a ROS 2 or ROS 1 bag.",
    option_paths={"confidence": "analyse.confidence", "interval": "analyse.interval"},
)
def analyse(
    inv: Invocation,
    paths: list[str] = typer.Argument(
        ..., metavar="RUN_OR_DIR...", help="Run files, folders, globs."
    ),
    where: list[str] | None = typer.Option(
        None, "--where", help="Keep runs or trials with key=value (or key!=value); repeatable."
    ),
    by: list[str] | None = typer.Option(
        None, "--by", help="Group trials by these keys instead of the kind's own (repeatable)."
    ),
    confidence: float | None = typer.Option(
        None, "--confidence", help="Level of the binomial intervals (config analyse.confidence)."
    ),
    interval: str | None = typer.Option(
        None, "--interval", help="Binomial interval: wilson or clopper-pearson (analyse.interval)."
    ),
    plots: Path | None = typer.Option(None, "--plots", help="Write PNG figures to this folder."),
    report: Path | None = typer.Option(
        None, "--report", help="Write a report: FILE.md (figures beside it) or FILE.html."
    ),
    trial: int | None = typer.Option(
        None,
        "--trial",
        min=0,
        help="Trial whose belief snapshots to draw (default: the first whose belief changed).",
    ),
    export: str | None = typer.Option(
        None, "--export", help="Export to a bag: rosbag2 or rosbag1."
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Export target: a folder (rosbag2) or FILE.bag (rosbag1)."
    ),
) -> dict:
    from rich.text import Text

    from manipcli.analysis import Options, load_runs, write_outputs
    from manipcli.analysis import analyse as run_analysis
    from manipcli.analysis import report as rep
    from manipcli.analysis.stats import INTERVALS
    from manipcli.errors import BadInput, unknown

    # explicit options are already folded into the config (highest priority), validated
    cfg = inv.config.analyse
    confidence, interval = cfg.confidence, cfg.interval
    if interval not in INTERVALS:
        raise unknown("interval", interval, list(INTERVALS))
    if report is not None and report.suffix.lower() not in (".md", ".html", ".htm"):
        raise BadInput(
            f"--report {report} is neither .md nor .html", "write e.g. --report results.md"
        )
    if (export is None) != (out is None):
        raise BadInput(
            "--export and --out go together", "give e.g. --export rosbag2 --out bags/run1"
        )
    if export is not None:
        from manipcli.analysis.export import FORMATS

        if export not in FORMATS:
            raise unknown("export format", export, FORMATS)

    results = load_runs(paths, where or [], exclude={inv.writer.path})
    if not results:
        raise BadInput("no run is left after --where", "loosen the --where conditions")
    options = Options(confidence=confidence, interval=interval, by=tuple(by or ()), trial=trial)
    sections = run_analysis(results, options)

    for section in sections:
        for note in section.notes:
            if "cut short" in note:
                inv.warn(note)
        for table in section.tables:
            inv.show(rep.rich_table(table))
        for note in section.notes:
            if "cut short" not in note:
                inv.show(Text(note, style="dim"))

    import sys

    written = write_outputs(sections, plots_dir=plots, report=report, argv=["manip", *sys.argv[1:]])
    for path in written["figures"] + written["report"]:
        inv.artifact(path)

    exports: dict[str, dict[str, int]] = {}
    if export is not None:
        from manipcli.analysis.export import export as export_run

        assert out is not None
        if len(results) == 1:
            targets = [(results[0], out)]
        else:
            suffix = ".bag" if export == "rosbag1" else ""
            targets = [(lr, out / (lr.run.path.stem + suffix)) for lr in results]
        for lr, target in targets:
            exports[str(target)] = export_run(lr.run, export, target)
            inv.artifact(target)
        inv.show(f"exported {len(targets)} run(s) as {export}: " + ", ".join(exports))

    if written["figures"]:
        inv.show(
            f"{len(written['figures'])} figures in {plots or Path(written['figures'][0]).parent}"
        )
    if written["report"]:
        inv.show(f"report: {written['report'][0]}")
    removed = written["removed"]
    if removed:
        inv.show(f"removed {len(removed)} figures the report no longer links")
    return {
        "runs": [str(lr.run.path) for lr in results],
        "truncated": [str(lr.run.path) for lr in results if lr.run.truncated],
        "kinds": {s.kind: s.as_json() for s in sections},
        "figures": written["figures"],
        "report": written["report"][0] if written["report"] else None,
        "removed_figures": removed,
        "exports": exports,
    }
