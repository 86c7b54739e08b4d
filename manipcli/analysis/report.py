"""Showing an analysis: rich tables for the terminal, Markdown and self-contained HTML.

A report holds, besides the tables and figures, what produced the runs: each run's
exact command line, manip and plugin versions, seed and times, so a reader can
reproduce every number.
"""

from __future__ import annotations

import base64
import html
from datetime import UTC, datetime
from pathlib import Path

from manipcli import atomic
from manipcli.analysis.results import Section, Table


def rich_table(table: Table):
    from rich.table import Table as RichTable
    from rich.text import Text

    out = RichTable(title=table.title, caption=table.caption or None, title_justify="left")
    for col in table.columns:
        out.add_column(col, overflow="fold")
    for row in table.rows:
        out.add_row(*(Text(str(c)) for c in row))  # values are text, never rich markup
    return out


def _md_cell(text: str) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def markdown_table(table: Table) -> str:
    lines = [
        "| " + " | ".join(_md_cell(c) for c in table.columns) + " |",
        "| " + " | ".join("---" for _ in table.columns) + " |",
    ]
    lines += ["| " + " | ".join(_md_cell(c) for c in row) + " |" for row in table.rows]
    text = "\n".join(lines)
    if table.caption:
        text += f"\n\n{table.caption}"
    return text


def provenance(sections: list[Section]) -> Table:
    rows = []
    for section in sections:
        for lr in section.runs:
            run = lr.run
            versions = ", ".join(f"{k} {v}" for k, v in sorted(run.versions.items()))
            status = "truncated" if run.truncated else f"exit {run.exit_status}"
            rows.append(
                [
                    lr.name,
                    "`" + " ".join(run.argv) + "`",
                    versions,
                    str(run.seed),
                    run.start_time,
                    status,
                ]
            )
    return Table(
        "runs analysed", ["run", "command line", "versions", "seed", "started", "status"], rows
    )


def _title(section: Section) -> str:
    return section.title[:1].upper() + section.title[1:]


def markdown(
    sections: list[Section],
    figures: dict[str, list[tuple[str, str]]],
    argv: list[str],
    version: str,
) -> str:
    """A Markdown report; ``figures`` maps a kind to (title, image link) pairs."""
    now = datetime.now(UTC).replace(microsecond=0).isoformat()
    out = [
        "# manip analysis",
        "",
        f"Produced by `{' '.join(argv)}` (manip {version}) at {now}.",
        "",
    ]
    for section in sections:
        out += [f"## {_title(section)}", ""]
        out += [f"- {note}" for note in section.notes]
        if section.notes:
            out.append("")
        for table in section.tables:
            out += [f"**{table.title}**", "", markdown_table(table), ""]
        for title, link in figures.get(section.kind, []):
            out += [f"![{title}]({link})", ""]
    out += ["## Provenance", "", markdown_table(provenance(sections)), ""]
    return "\n".join(out)


def _html_table(table: Table) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in table.columns)
    body = "".join(
        "<tr>" + "".join(f"<td>{html.escape(str(c))}</td>" for c in row) + "</tr>"
        for row in table.rows
    )
    cap = f"<p class='caption'>{html.escape(table.caption)}</p>" if table.caption else ""
    return (
        f"<h3>{html.escape(table.title)}</h3><table><thead><tr>{head}</tr></thead>"
        f"<tbody>{body}</tbody></table>{cap}"
    )


STYLE = """
body { font-family: system-ui, sans-serif; max-width: 70em; margin: 2em auto; padding: 0 1em; }
table { border-collapse: collapse; margin: 0.5em 0; font-size: 0.9em; }
th, td { border: 1px solid #ccc; padding: 0.2em 0.5em; text-align: left; }
th { background: #f0f0f0; } .caption { color: #555; font-size: 0.85em; }
img { max-width: 100%; } code { background: #f4f4f4; padding: 0 0.2em; }
"""


def html_report(
    sections: list[Section],
    figures: dict[str, list[tuple[str, bytes]]],
    argv: list[str],
    version: str,
) -> str:
    """A self-contained HTML report: the PNG figures are embedded as base64."""
    now = datetime.now(UTC).replace(microsecond=0).isoformat()
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'><title>manip analysis</title>",
        f"<style>{STYLE}</style></head><body><h1>manip analysis</h1>",
        f"<p>Produced by <code>{html.escape(' '.join(argv))}</code> "
        f"(manip {html.escape(version)}) at {now}.</p>",
    ]
    for section in sections:
        parts.append(f"<h2>{html.escape(_title(section))}</h2>")
        if section.notes:
            parts.append(
                "<ul>" + "".join(f"<li>{html.escape(n)}</li>" for n in section.notes) + "</ul>"
            )
        parts += [_html_table(t) for t in section.tables]
        for title, png in figures.get(section.kind, []):
            data = base64.b64encode(png).decode("ascii")
            parts.append(
                f"<figure><img alt='{html.escape(title)}' src='data:image/png;base64,{data}'>"
                f"<figcaption>{html.escape(title)}</figcaption></figure>"
            )
    parts += ["<h2>Provenance</h2>", _html_table(provenance(sections)), "</body></html>"]
    return "\n".join(parts)


def write_png(path: Path, png: bytes) -> Path:
    with atomic.replacing(path, "wb") as fh:
        fh.write(png)
    return path
