"""``manip plugins``: every installed plugin."""

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()


@command(app, "plugins", help="List every installed plugin: kind, name, distribution, version.")
def plugins(inv: Invocation) -> dict:
    from rich.table import Table

    from manipcli import plugins as registry

    found = registry.installed()
    table = Table(title="manip plugins")
    for col in ("kind", "name", "distribution", "version", "target"):
        table.add_column(col)
    for info in found:
        table.add_row(info.kind, info.name, info.distribution, info.version, info.target)
    inv.show(table)
    return {
        "plugins": [
            {
                "kind": p.kind,
                "name": p.name,
                "distribution": p.distribution,
                "version": p.version,
                "target": p.target,
            }
            for p in found
        ]
    }
