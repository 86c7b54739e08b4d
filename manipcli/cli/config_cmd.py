"""``manip config show``: the resolved config with the source of every value."""

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer(
    help="Show the resolved config and where each value came from.", no_args_is_help=True
)


@app.callback()
def _group() -> None:
    """Show the resolved config and where each value came from."""


@command(
    app,
    "show",
    run_name="config-show",
    help="Print the resolved config, each value with its source.",
)
def show(inv: Invocation) -> dict:
    from rich.table import Table

    from manipcli import plugins as registry
    from manipcli.config import _leaves

    values = _leaves(inv.resolved.as_dict())
    # Each installed plugin's own section, validated by its own model.
    for kind in registry.KINDS:
        for name in registry.names(kind):
            cls = registry.plugin_class(kind, name)
            section = inv.resolved.plugin_config(kind, name, cls.Config).model_dump(mode="json")
            for key, value in _leaves(section, f"plugins.{kind}.{name}").items():
                if key != f"plugins.{kind}.{name}" or value != {}:
                    values[key] = value
    values.pop("plugins", None)
    table = Table(title="manip config")
    table.add_column("key")
    table.add_column("value")
    table.add_column("source")
    sources = {key: inv.resolved.source_of(key) for key in values}
    for key in sorted(values):
        table.add_row(key, repr(values[key]), sources[key])
    inv.show(table)
    return {"config": inv.resolved.as_dict(), "values": values, "sources": sources}
