"""Analysis of manip runs: summaries, comparisons, figures, reports and ROS bag export.

Each run is recognised by its kind (``manipcli.analysis.kinds``: one small module per
command, with a generic fallback for trial records). Within a kind, trials are grouped
by condition and groups that differ in one key are compared: success rates with
binomial intervals and Fisher's exact test, timings with percentiles and the
Mann–Whitney U test.

    from manipcli.analysis import analyse, load_runs
    sections = analyse(load_runs(["runs/"], where=["hand=barrett"]))
    sections[0].tables, sections[0].data, sections[0].figures
"""

from __future__ import annotations

from pathlib import Path

from manipcli.analysis.load import LoadedRun, load_runs
from manipcli.analysis.results import Figure, Options, Section, Table

__all__ = [
    "Figure",
    "LoadedRun",
    "Options",
    "Section",
    "Table",
    "analyse",
    "load_runs",
    "write_outputs",
]


def analyse(runs: list[LoadedRun], options: Options | None = None) -> list[Section]:
    """One section per kind of run, in the order the kinds first appear."""
    from manipcli.analysis.kinds import get

    options = options or Options()
    by_kind: dict[str, list[LoadedRun]] = {}
    for lr in runs:
        by_kind.setdefault(lr.kind, []).append(lr)
    return [get(kind).summarise(group, options) for kind, group in by_kind.items()]


def write_outputs(
    sections: list[Section],
    *,
    plots_dir: Path | None = None,
    report: Path | None = None,
    argv: list[str] | None = None,
    dpi: int = 110,
) -> dict[str, list[str]]:
    """Draw the figures to ``plots_dir`` and write ``report`` (.md or .html); paths written.

    A Markdown report without ``plots_dir`` puts its figures in ``<report stem>_files/``
    beside it, a folder of its own: once the report is written, the PNG files there that
    it no longer links (figures an earlier report drew) are removed. An HTML report embeds
    its figures; a ``plots_dir`` is never pruned.
    """
    import manipcli
    from manipcli.analysis import plots
    from manipcli.analysis import report as rep

    written: dict[str, list[str]] = {"figures": [], "report": [], "removed": []}
    pngs: dict[str, list[tuple[str, str, bytes]]] = {}
    if plots_dir is None and report is None:
        return written
    for section in sections:
        for figure in section.figures:
            pngs.setdefault(section.kind, []).append(
                (figure.name, figure.title, plots.render(figure, dpi))
            )
    figure_dir = plots_dir
    own_dir = False  # the report's own figure folder, pruned of figures it no longer links
    if figure_dir is None and report is not None and report.suffix.lower() != ".html":
        figure_dir = report.parent / f"{report.stem}_files"
        own_dir = True
    if figure_dir is not None:
        for items in pngs.values():
            for name, _, png in items:
                written["figures"].append(str(rep.write_png(figure_dir / f"{name}.png", png)))
    if report is not None:
        argv = argv or ["manip", "analyse"]
        version = manipcli.__version__
        if report.suffix.lower() in (".html", ".htm"):
            text = rep.html_report(
                sections, {k: [(t, png) for _, t, png in v] for k, v in pngs.items()}, argv, version
            )
        else:
            import os

            assert figure_dir is not None
            links = {
                k: [
                    (t, Path(os.path.relpath(figure_dir / f"{n}.png", report.parent)).as_posix())
                    for n, t, _ in v
                ]
                for k, v in pngs.items()
            }
            text = rep.markdown(sections, links, argv, version)
        from manipcli import atomic

        atomic.write_text(report, text)
        written["report"].append(str(report))
        if own_dir:
            kept = {Path(p).name for p in written["figures"]}
            for stale in sorted(figure_dir.glob("*.png")):
                if stale.name not in kept:
                    stale.unlink()
                    written["removed"].append(str(stale))
    return written
