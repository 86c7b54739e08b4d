"""What every subcommand shares: common options, config, the run file, output, exits.

A subcommand is a function ``fn(inv: Invocation, ...own options...) -> dict``
registered with ``@command(app, "name")``. The decorator adds the common options
(``--config``, ``--set``, ``--seed``, ``--runs-dir``, ``--json``, ``-q``, ``-v``),
resolves the config, opens the run file, calls ``fn``, and turns its outcome into
output and an exit status:

- success: exit 0; the returned summary is printed (rich on stderr, or with ``--json``
  one JSON object on stdout that always has ``run`` and ``artifacts``);
- ``BadInput``: one line on stderr naming the problem and the fix, exit 2;
- Ctrl-C: the run file keeps what finished, exit 130;
- anything else: one line (a traceback with ``-v``), exit 1.

This module is imported by ``manip --help``: keep heavy imports inside functions.
"""

from __future__ import annotations

import functools
import inspect
import os
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import typer

COMMON = "Common options"


class Invocation:
    """The context a subcommand runs in: config, run file, consoles, artifacts."""

    def __init__(
        self,
        command: str,
        resolved: Any,
        writer: Any,
        *,
        json_mode: bool,
        quiet: bool,
        verbose: bool,
    ):
        self.command = command
        self.resolved = resolved
        self.config = resolved.config
        self.writer = writer
        self.json_mode = json_mode
        self.quiet = quiet
        self.verbose = verbose
        self.renderables: list[Any] = []
        self.warnings: list[str] = []
        from rich.console import Console

        self.console = Console(stderr=True, quiet=quiet)

    @property
    def seed(self) -> int:
        return int(self.config.seed)

    def rng(self):
        """The command's own generator (trials derive theirs from (seed, index))."""
        import numpy as np

        return np.random.default_rng(np.random.SeedSequence([self.seed]))

    def artifact(self, path: Path | str) -> None:
        """Record a file this invocation wrote."""
        self.writer.add_artifact(path)

    def input(self, path: Path | str, role: str) -> str:
        """Record (attach, hash) an input artifact; returns its sha256."""
        return self.writer.add_input(Path(path), role)

    def show(self, renderable: Any) -> None:
        """Queue a rich renderable for the human summary on stderr."""
        self.renderables.append(renderable)

    def warn(self, message: str) -> None:
        self.warnings.append(message)
        self.writer.log("warning", message)
        self.console.print(f"[yellow]warning:[/yellow] {message}")

    def info(self, message: str) -> None:
        if self.verbose:
            self.console.print(message)

    def executor(self):
        """The executor plugin the config names (caller closes it)."""
        from manipcli.executors.run import make_executor

        return make_executor(self.resolved)

    def run_trials(
        self,
        fn: Callable,
        payloads: list,
        *,
        description: str,
        schema: str = "manip.Trial",
        before_write: Callable[[int, dict], None] | None = None,
    ) -> list[dict]:
        """Run ``fn`` over ``payloads`` through the executor, streaming records into the run.

        ``before_write(index, record)`` runs on each record as it arrives, before it is
        written: it may take parts out of it (messages for other channels, say).
        """
        from manipcli.executors.run import run_trials

        def on_result(i: int, rec: dict) -> None:
            if before_write is not None:
                before_write(i, rec)
            self.writer.trial(i, rec, schema)

        with self.executor() as executor:
            return run_trials(
                fn,
                payloads,
                seed=self.seed,
                executor=executor,
                on_result=on_result,
                progress=not self.quiet and not self.json_mode,
                description=description,
            )


def _fail(message: str, status: int, json_mode: bool, run: str | None) -> None:
    import json

    print(f"error: {message}", file=sys.stderr)
    if json_mode:
        print(
            json.dumps(
                {"ok": False, "error": message, "exit_status": status, "run": run, "artifacts": []}
            )
        )
    raise typer.Exit(status)


def _versions() -> dict[str, str]:
    import manipcli
    from manipcli import plugins

    out = {"manip": manipcli.__version__}
    out.update(plugins.versions())
    return out


class _StdoutToStderr:
    """Send fd 1 to stderr while a --json command runs (C libraries print to stdout)."""

    def __enter__(self) -> _StdoutToStderr:
        sys.stdout.flush()
        self.saved = os.dup(1)
        os.dup2(2, 1)
        return self

    def __exit__(self, *exc: object) -> None:
        sys.stdout.flush()
        os.dup2(self.saved, 1)
        os.close(self.saved)


def _human_summary(inv: Invocation, summary: dict, run_path: str) -> None:
    from rich.table import Table

    for renderable in inv.renderables:
        inv.console.print(renderable)
    if not inv.renderables and summary:
        table = Table(show_header=False, box=None)
        for key, value in summary.items():
            if isinstance(value, (str, int, float, bool)) or value is None:
                table.add_row(f"[bold]{key}[/bold]", str(value))
        inv.console.print(table)
    inv.console.print(f"[dim]run: {run_path}[/dim]")


def execute(
    name: str,
    fn: Callable[..., dict],
    kwargs: dict,
    *,
    config: Path | None,
    sets: list[str],
    seed: int | None,
    runs_dir: Path | None,
    json_mode: bool,
    quiet: bool,
    verbose: bool,
    option_paths: dict[str, str],
) -> None:
    """Run one subcommand end to end (see the module docstring)."""
    from manipcli.errors import BadInput

    guard = _StdoutToStderr() if json_mode else None
    if guard:
        guard.__enter__()
    writer = None
    run_path: str | None = None
    status = 0
    try:
        from manipcli import config as config_mod
        from manipcli.runs.writer import RunWriter, dumps, run_file_name

        options = {path: kwargs.get(param) for param, path in option_paths.items()}
        options["seed"] = seed
        options["runs.dir"] = str(runs_dir) if runs_dir is not None else None
        resolved = config_mod.resolve(config_file=config, sets=sets, options=options)
        cfg = resolved.config
        path = Path(cfg.runs.dir) / run_file_name(name)
        try:
            writer = RunWriter(
                path,
                command=name,
                argv=["manip", *sys.argv[1:]],
                config=resolved.as_dict(),
                seed=cfg.seed,
                versions=_versions(),
                chunk_size=cfg.runs.chunk_size,
                compression=cfg.runs.compression,
            )
        except OSError as exc:
            raise BadInput(
                f"cannot write the run file in {cfg.runs.dir} ({exc.strerror})",
                "choose a writable folder with --runs-dir",
            ) from None
        run_path = str(path)
        inv = Invocation(name, resolved, writer, json_mode=json_mode, quiet=quiet, verbose=verbose)
        if config is not None:
            inv.input(config, "config")
        started = time.perf_counter()
        summary = fn(inv, **kwargs) or {}
        summary.setdefault("seconds", round(time.perf_counter() - started, 3))
        writer.finish(0, summary)
        if guard:
            guard.__exit__()
            guard = None
            out = {"ok": True, "command": name, "run": run_path, "artifacts": writer.artifacts}
            out.update(summary)
            print(dumps(out))
        else:
            _human_summary(inv, summary, run_path)
    except BadInput as exc:
        status = 2
        if writer is not None:
            writer.finish(2, error=str(exc))
        if guard:
            guard.__exit__()
            guard = None
        _fail(str(exc), 2, json_mode, run_path)
    except KeyboardInterrupt:
        status = 130
        if writer is not None:
            writer.finish(130, error="interrupted")
        if guard:
            guard.__exit__()
            guard = None
        _fail(f"interrupted; finished work is kept in {run_path}", 130, json_mode, run_path)
    except typer.Exit:
        raise
    except Exception as exc:  # noqa: BLE001 - the last line of defence: status 1, run file kept
        status = 1
        if writer is not None:
            writer.finish(1, error=f"{type(exc).__name__}: {exc}")
        if guard:
            guard.__exit__()
            guard = None
        if verbose:
            import traceback

            traceback.print_exc()
        _fail(
            f"internal error: {type(exc).__name__}: {exc} (run with -v for the traceback)",
            1,
            json_mode,
            run_path,
        )
    finally:
        if guard:
            guard.__exit__()
    if status:
        raise typer.Exit(status)


def command(
    app: typer.Typer,
    name: str,
    *,
    help: str,
    option_paths: dict[str, str] | None = None,
    run_name: str | None = None,
) -> Callable[[Callable[..., dict]], Callable[..., None]]:
    """Register ``fn(inv, ...)`` as subcommand ``name`` with the common options.

    ``option_paths`` maps the command's own option names to config keys
    (``{"workers": "executor.workers"}``): an explicit option is the highest-priority
    config source.
    """

    def decorate(fn: Callable[..., dict]) -> Callable[..., None]:
        own = list(inspect.signature(fn).parameters.values())[1:]

        @functools.wraps(fn)
        def wrapper(**kwargs: Any) -> None:
            common = {k: kwargs.pop(k) for k in list(kwargs) if k.startswith("common_")}
            execute(
                run_name or name,
                fn,
                kwargs,
                config=common["common_config"],
                sets=common["common_set"] or [],
                seed=common["common_seed"],
                runs_dir=common["common_runs_dir"],
                json_mode=common["common_json"],
                quiet=common["common_quiet"],
                verbose=common["common_verbose"],
                option_paths=option_paths or {},
            )

        kw = inspect.Parameter.KEYWORD_ONLY
        common_params = [
            inspect.Parameter(
                "common_config",
                kw,
                annotation=Path | None,
                default=typer.Option(
                    None,
                    "--config",
                    help="TOML config file, or a run file (.mcap) to re-use its config.",
                    rich_help_panel=COMMON,
                ),
            ),
            inspect.Parameter(
                "common_set",
                kw,
                annotation=list[str] | None,
                default=typer.Option(
                    None,
                    "--set",
                    help="Override a config value: key.path=value (repeatable).",
                    rich_help_panel=COMMON,
                ),
            ),
            inspect.Parameter(
                "common_seed",
                kw,
                annotation=int | None,
                default=typer.Option(
                    None, "--seed", help="Run seed (config: seed).", rich_help_panel=COMMON
                ),
            ),
            inspect.Parameter(
                "common_runs_dir",
                kw,
                annotation=Path | None,
                default=typer.Option(
                    None,
                    "--runs-dir",
                    help="Folder for the run file (config: runs.dir).",
                    rich_help_panel=COMMON,
                ),
            ),
            inspect.Parameter(
                "common_json",
                kw,
                annotation=bool,
                default=typer.Option(
                    False,
                    "--json",
                    help="Print one JSON object on stdout (always with run, artifacts).",
                    rich_help_panel=COMMON,
                ),
            ),
            inspect.Parameter(
                "common_quiet",
                kw,
                annotation=bool,
                default=typer.Option(
                    False, "-q", "--quiet", help="No human output.", rich_help_panel=COMMON
                ),
            ),
            inspect.Parameter(
                "common_verbose",
                kw,
                annotation=bool,
                default=typer.Option(
                    False,
                    "-v",
                    "--verbose",
                    help="More output; tracebacks on internal errors.",
                    rich_help_panel=COMMON,
                ),
            ),
        ]
        params = [p.replace(kind=kw) if p.kind != kw else p for p in own]
        wrapper.__signature__ = inspect.Signature(params + common_params)  # type: ignore[attr-defined]
        # typer reads annotations with get_type_hints: give it real objects, not strings
        wrapper.__annotations__ = {p.name: p.annotation for p in params + common_params}
        del wrapper.__wrapped__
        app.command(name, help=help)(wrapper)
        return wrapper

    return decorate
