"""``manip precompute-wrt OBJECT --hand HAND``: WRTs and their observation tables Ω(w, e)."""

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()

GEOMETRY = ("forward_kinematics", "link_shapes", "surface_points", "closing_path", "sensors")


def parse_grid(text: str, option: str = "--grid") -> tuple[int, int, int]:
    """``"31x31x25"`` → (31, 31, 25); ``BadInput`` naming ``option`` otherwise."""
    from manipcli.errors import BadInput

    parts = text.lower().replace("×", "x").split("x")
    try:
        n = tuple(int(p) for p in parts)
    except ValueError:
        n = ()
    if len(n) != 3 or min(n) < 1 or max(n) > 201:
        raise BadInput(
            f"{option} '{text}' is not NXxNYxNT with 1..201 cells each",
            f"write e.g. {option} 31x31x25",
        )
    return n  # type: ignore[return-value]


def parse_positive_triple(text: str, option: str, what: str, example: str):
    """``"a,b,c"`` → three positive finite floats; ``BadInput`` naming ``option`` otherwise."""
    import math

    from manipcli.errors import BadInput

    try:
        v = tuple(float(p) for p in text.split(","))
    except ValueError:
        v = ()
    if len(v) != 3 or not all(math.isfinite(x) and x > 0 for x in v):
        raise BadInput(f"{option} '{text}' is not {what}", f"write e.g. {option} {example}")
    return v


def parse_extent(text: str) -> tuple[float, float, float]:
    """``"0.15,0.15,1.57"`` (half-ranges: m, m, rad) → a tuple; ``BadInput`` otherwise."""
    return parse_positive_triple(
        text, "--extent", "three positive half-ranges x,y,θ (m, m, rad)", "0.15,0.15,1.57"
    )


def tactile_inputs(inv: Invocation, obj: str, hand: str):
    """The object model, the hand (with a geometry model) and the grasp database, recorded
    as the invocation's inputs; ``BadInput`` for an unknown object or a hand without one."""
    from manipcli import library, plugins
    from manipcli.errors import BadInput
    from manipcli.grasps.database import load_database

    model = library.find_object(obj, inv.resolved)
    inv.input(model.root / "model.toml", "object model")
    hand_obj = plugins.load("hands", hand, inv.resolved)
    missing = [a for a in GEOMETRY if not hasattr(hand_obj, a)]
    if missing:
        raise BadInput(
            f"hand '{hand}' has no geometry model ({', '.join(missing)} missing)",
            "use a hand that provides one, such as --hand barrett",
        )
    db_path = library.find_grasps(obj, inv.resolved)
    database = load_database(db_path) if db_path else None
    if db_path:
        inv.input(db_path, "grasp database")
    return model, hand_obj, database


@command(
    app,
    "precompute-wrt",
    help="Generate an object's world-relative trajectories (goal, information, sweep, "
    "reorientation) for a hand and compute each one's table of nominal observations over a "
    "grid of relative poses (true pose in the estimated pose's frame). Tables whose inputs "
    "did not change are kept.",
    option_paths={"workers": "executor.workers", "executor_name": "executor.name"},
)
def precompute_wrt(
    inv: Invocation,
    obj: str = typer.Argument(..., metavar="OBJECT", help="Object name (see objects/)."),
    hand: str = typer.Option("barrett", "--hand", help="Hand plugin with a geometry model."),
    grid: str | None = typer.Option(None, "--grid", help="Cells NXxNYxNT (config tactile.grid)."),
    extent: str | None = typer.Option(
        None, "--extent", help="Half-ranges x,y,θ in m, m, rad (config tactile.extent)."
    ),
    force: bool = typer.Option(False, "--force", help="Recompute tables even when current."),
    workers: int | None = typer.Option(
        None, "--workers", min=1, help="Worker processes (one WRT each)."
    ),
    executor_name: str | None = typer.Option(
        None, "--executor", help="Executor plugin: local, dask."
    ),
) -> dict:
    cfg = inv.config.tactile
    n = parse_grid(grid or cfg.grid)
    half = parse_extent(extent) if extent else tuple(cfg.extent)
    model, hand_obj, database = tactile_inputs(inv, obj, hand)
    from manipcli.tactile.grid import GridSpec
    from manipcli.tactile.store import current_wrts, ensure_tables

    spec = GridSpec.from_extent(half, n, model.symmetry_order)
    wrts, wrt_file = current_wrts(cfg.tables_dir, model, hand_obj, database, cfg.wrt)
    inv.artifact(wrt_file)

    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    show = not inv.quiet and not inv.json_mode and inv.console.is_terminal
    with Progress(
        TextColumn("{task.description}"),
        BarColumn(),
        TimeRemainingColumn(),
        console=inv.console,
        transient=True,
        disable=not show,
    ) as bar:
        task = bar.add_task(f"tables for {obj}", total=len(wrts))

        def progress(i: int, total: int, name: str) -> None:
            bar.update(task, completed=i, description=f"table {name}" if name else "done")

        with inv.executor() as executor:
            results = ensure_tables(
                cfg.tables_dir,
                model,
                hand_obj,
                wrts,
                spec,
                progress,
                force=force,
                executor=executor,
            )

    rows = []
    for wrt, (name, seconds, path) in zip(wrts, results, strict=True):
        inv.artifact(path)
        row = {
            "wrt": name,
            "kind": wrt.kind,
            "seconds": round(seconds, 3),
            "bytes": path.stat().st_size,
            "path": str(path),
            "recomputed": seconds > 0,
        }
        rows.append(row)
        inv.writer.trial(len(rows) - 1, row, "manip.Trial")

    from rich.table import Table

    table = Table(title=f"observation tables of {obj} ({hand}), grid {'x'.join(map(str, spec.n))}")
    for col in ("WRT", "kind", "seconds", "size", "status"):
        table.add_column(col)
    for r in rows:
        table.add_row(
            r["wrt"],
            r["kind"],
            f"{r['seconds']:.2f}",
            f"{r['bytes'] / 1e6:.1f} MB",
            "computed" if r["recomputed"] else "current, kept",
        )
    inv.show(table)
    return {
        "object": obj,
        "hand": hand,
        "grid": list(spec.n),
        "steps": [round(s, 6) for s in spec.step],
        "theta_period": spec.theta_period,
        "wrt_file": str(wrt_file),
        "tables": rows,
    }
