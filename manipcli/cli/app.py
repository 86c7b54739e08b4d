"""The ``manip`` command: a typer group whose subcommands load on demand.

Each subcommand lives in its own module of ``manipcli.cli`` and is imported only
when it runs (or when help lists it); command modules import numpy, trimesh,
pybullet and the rest inside their functions, so ``manip --help`` stays fast.
"""

import importlib
import sys

import typer
from typer.core import TyperGroup

# name -> (module, one-line help). A subcommand appears here when it is real.
COMMANDS: dict[str, tuple[str, str]] = {
    "model-object": (
        "manipcli.cli.model_object",
        "Model an object from a mesh, a primitive or a composite.",
    ),
    "record-grasp": (
        "manipcli.cli.record_grasp",
        "Add, sample, verify and list an object's grasps.",
    ),
    "precompute-wrt": (
        "manipcli.cli.precompute_wrt",
        "Generate an object's WRTs and precompute their observation tables.",
    ),
    "simulate-tactile": (
        "manipcli.cli.simulate_tactile",
        "Simulate tactile grasping episodes of a strategy under pose uncertainty.",
    ),
    "analyse": (
        "manipcli.cli.analyse",
        "Summarise, compare, plot and report runs; export them as ROS bags.",
    ),
    "collect": (
        "manipcli.cli.collect",
        "Collect post-grasp data: blind grasps from a bin, perturbed or predicted task trials.",
    ),
    "fit-sensing": (
        "manipcli.cli.fit_sensing",
        "Fit P(x), the GP likelihood P(z|x) and the posterior grid from collect-grasps runs.",
    ),
    "fit-task": (
        "manipcli.cli.fit_task",
        "Fit a task's requirements φ(ε) by a GP from perturbed collect-task runs.",
    ),
    "simulate-conveyor": (
        "manipcli.cli.simulate_conveyor",
        "Pick objects off a static table or a moving belt with two arms (conveyor paper).",
    ),
    "plugins": (
        "manipcli.cli.plugins_cmd",
        "List every installed plugin: kind, name, distribution, version.",
    ),
    "config": (
        "manipcli.cli.config_cmd",
        "Show the resolved config and where each value came from.",
    ),
}


class LazyGroup(TyperGroup):
    """A group that imports a subcommand's module only when the subcommand is needed."""

    def list_commands(self, ctx):  # noqa: D102
        return list(COMMANDS)

    def get_command(self, ctx, name):  # noqa: D102
        if name not in COMMANDS:
            return None
        module = importlib.import_module(COMMANDS[name][0])
        cmd = typer.main.get_command(module.app)
        cmd.name = name
        if not getattr(cmd, "short_help", None):
            cmd.short_help = COMMANDS[name][1]
        return cmd

    def resolve_command(self, ctx, args):  # noqa: D102
        # One clear line for a mistyped subcommand, with the closest valid one.
        name = args[0] if args else None
        if name and not name.startswith("-") and name not in COMMANDS:
            import difflib

            near = difflib.get_close_matches(name, list(COMMANDS), n=1)
            hint = f"did you mean '{near[0]}'?" if near else "see `manip --help`"
            print(f"error: unknown command '{name}'; {hint}", file=sys.stderr)
            raise typer.Exit(2)
        return super().resolve_command(ctx, args)


app = typer.Typer(
    cls=LazyGroup,
    name="manip",
    help="Robot manipulation under uncertainty, reproduced in simulation.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
    rich_markup_mode=None,
)


@app.callback()
def _root() -> None:
    """Robot manipulation under uncertainty, reproduced in simulation.

    Every subcommand writes one run file (MCAP) under runs/; add --json for one JSON
    object on stdout with the run file's path and the artifacts written.
    """


def main() -> None:
    """Console entry point: usage errors become one line and exit status 2."""
    from typer import exceptions as typer_exceptions
    from typer._click import exceptions as click_exceptions

    command = typer.main.get_command(app)
    try:
        rv = command.main(args=sys.argv[1:], prog_name="manip", standalone_mode=False)
    except click_exceptions.UsageError as exc:
        where = (
            f"manip {exc.ctx.command_path.split(' ', 1)[1]}"
            if exc.ctx and " " in exc.ctx.command_path
            else "manip"
        )
        print(f"error: {exc.format_message()}; see `{where} --help`", file=sys.stderr)
        sys.exit(2)
    except (typer_exceptions.Abort, KeyboardInterrupt):
        print("error: interrupted", file=sys.stderr)
        sys.exit(130)
    except typer_exceptions.Exit as exc:
        sys.exit(exc.exit_code)
    sys.exit(rv if isinstance(rv, int) else 0)


if __name__ == "__main__":
    main()
