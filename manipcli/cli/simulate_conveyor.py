"""``manip simulate-conveyor``: pick objects off a static table or a moving belt."""

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()

MODES = ("static", "dynamic")


def wilson(successes: int, n: int) -> list[float]:
    """95% Wilson score interval of a success rate ([low, high]; [0, 1] for n = 0)."""
    from manipcli.analysis.stats import wilson as interval

    return [round(v, 4) for v in interval(successes, n)]


def summarize(records: list[dict]) -> dict:
    """The run's figures from the per-pick records (see ``docs/conveyor.md``)."""
    import numpy as np

    from manipcli.sim.conveyor_episode import CAUSES

    n = len(records)
    ok = [r for r in records if r["outcome"] == "success"]
    perc = [v for r in records for v in r["perception_ms"]]
    plan = [v for r in records for v in r["planning_ms"]]
    loc = [v for r in records for v in r["localization_error_mm"]]
    speeds = [r["belt_speed_estimate"] for r in records if "belt_speed_estimate" in r]
    per_object: dict[str, list[float]] = {}
    for r in records:
        per_object.setdefault(r["object"], []).extend(r["perception_ms"])

    def stat(values, q):
        return round(float(np.percentile(values, q)), 3) if values else None

    def mean(values):
        return round(float(np.mean(values)), 3) if values else None

    return {
        "picks": n,
        "successes": len(ok),
        "success_rate": round(len(ok) / n, 4) if n else 0.0,
        "ci95": wilson(len(ok), n),
        "seconds_per_pick": mean([r["seconds"] for r in ok]),
        "perception_ms": {
            "mean": mean(perc),
            "p95": stat(perc, 95),
            "max": round(float(np.max(perc)), 3) if perc else None,
            "per_object": {k: mean(v) for k, v in sorted(per_object.items())},
        },
        "planning_ms": {"median": stat(plan, 50), "mean": mean(plan), "p95": stat(plan, 95)},
        "localization_error_mm": {"mean": mean(loc)},
        "belt_speed_estimate": {
            "mean": mean(speeds),
            "std": round(float(np.std(speeds)), 5) if speeds else None,
        },
        "failures": {c: sum(1 for r in records if r.get("cause") == c) for c in CAUSES},
    }


def _write_pick(writer, index: int, rec: dict) -> dict:
    """Write a pick's point clouds, tracks and plan as Foxglove messages; the trimmed record."""
    import numpy as np

    from manipcli.runs import foxglove

    base = index * 100.0  # each pick on its own 100 s of the run's timeline

    def ns(t: float) -> int:
        return int(round((base + t) * 1e9))

    for c in rec.pop("clouds", []):
        pts = np.asarray(c["points"], dtype=float).reshape(-1, 3)
        writer.write(
            "/conveyor/cloud",
            "foxglove.PointCloud",
            foxglove.point_cloud(pts, "world", ns=ns(c["t"])),
            ns(c["t"]),
        )
    for frame in rec.pop("tracks", []):
        cubes = []
        for tr in frame["tracks"]:
            T = np.eye(4)
            T[:3, 3] = [tr["x"], tr["y"], 0.45]
            rgba = (0.1, 0.8, 0.2, 0.8) if tr["reported"] else (0.9, 0.7, 0.1, 0.6)
            cubes.append(foxglove.cube(T, (0.05, 0.05, 0.05), rgba))
        entity = foxglove.scene_entity("tracks", "world", cubes=cubes, ns=ns(frame["t"]))
        writer.write(
            "/conveyor/tracks",
            "foxglove.SceneUpdate",
            foxglove.scene_update([entity]),
            ns(frame["t"]),
        )
    plan = rec.get("plan")
    if plan:
        spheres = []
        for p in plan["hand_path"]:
            T = np.eye(4)
            T[:3, 3] = p
            spheres.append(foxglove.sphere(T, 0.03, (0.2, 0.4, 1.0, 0.9)))
        entity = foxglove.scene_entity("plan", "world", spheres=spheres, ns=ns(0.0))
        writer.write(
            "/conveyor/plan", "foxglove.SceneUpdate", foxglove.scene_update([entity]), ns(0.0)
        )
    return rec


@command(
    app,
    "simulate-conveyor",
    help="Simulate the conveyor pick-and-place system: objects on a static table (--mode static) "
    "or entering a moving belt (--mode dynamic) are seen by a rendered RGB-D camera, tracked, "
    "and picked by two Franka Panda arms into bins, with honest timing (the belt moves while "
    "perception and planning think). Writes point clouds, tracks, plans and per-pick outcomes.",
    option_paths={
        "belt_speed": "conveyor.belt_speed",
        "planner": "conveyor.planner",
        "workers": "executor.workers",
        "executor_name": "executor.name",
        "scheduler": "executor.scheduler",
    },
)
def simulate_conveyor(
    inv: Invocation,
    mode: str = typer.Option("dynamic", "--mode", help="static (belt stopped) or dynamic."),
    picks: int = typer.Option(10, "--picks", min=1, help="Objects to pick (one trial each)."),
    belt_speed: float | None = typer.Option(
        None, "--belt-speed", help="Belt speed in dynamic mode, m/s (config conveyor.belt_speed)."
    ),
    objects: list[str] | None = typer.Option(
        None,
        "--objects",
        help="Object types, cycled over the picks: repeat or comma-separate "
        "(config conveyor.objects).",
    ),
    planner: str | None = typer.Option(
        None, "--planner", help="Planner plugin: ompl, ompl:ALGORITHM (e.g. ompl:PRM), arastar."
    ),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Worker processes."),
    executor_name: str | None = typer.Option(
        None, "--executor", help="Executor plugin: local, dask."
    ),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address."),
) -> dict:
    from manipcli import library, plugins
    from manipcli.errors import BadInput, unknown
    from manipcli.executors.run import run_trials
    from manipcli.sim.conveyor_episode import simulate_pick

    if mode not in MODES:
        raise unknown("mode", mode, list(MODES))
    cfg = inv.config.conveyor
    if cfg.belt_speed <= 0 and mode == "dynamic":
        raise BadInput("--belt-speed must be positive in dynamic mode", "use --mode static")
    if scheduler and inv.config.executor.name == "local":
        raise BadInput("--scheduler is a dask option", "add --executor dask")
    # --objects a --objects b, or --objects a,b
    given = [n.strip() for o in (objects or []) for n in o.split(",") if n.strip()]
    names = given or list(cfg.objects)
    if not names:
        raise BadInput("no objects to put on the belt", "give --objects NAME ...")
    resolved = inv.resolved
    planner_name = cfg.planner
    planner_configs: dict[str, dict] = {}
    for name in (planner_name, cfg.place_planner):
        base = name.partition(":")[0]
        cls = plugins.plugin_class("planners", base)
        planner_configs[base] = resolved.plugin_config("planners", base, cls.Config).model_dump()
        checked = dict(planner_configs[base])
        if ":" in name:  # the algorithm named after the colon (applied in the worker too)
            checked["algorithm"] = name.partition(":")[2]
        cls(cls.Config(**checked))  # a wrong name or setting fails here, not in a worker
    # perception must know every type it may see: the configured set plus the asked ones
    known = list(dict.fromkeys([*cfg.objects, *names]))
    models = {}
    grasp_files = {}
    for n in known:
        model = library.find_object(n, resolved)
        models[n] = str(model.root)
        if n in names:
            inv.input(model.root / "model.toml", "object model")
            path = library.find_grasps(n, resolved)
            if path is None:
                raise BadInput(
                    f"object '{n}' has no grasp database",
                    f"record grasps: manip record-grasp {n} --hand parallel-jaw --sample 20 "
                    "--verify",
                )
            inv.input(path, "grasp database")
            grasp_files[n] = str(path)
    payloads = [
        {
            "mode": mode,
            "object": names[i % len(names)],
            "models": models,
            "grasps": grasp_files[names[i % len(names)]],
            "conveyor": cfg.model_dump(),
            "sim": inv.config.sim.model_dump(),
            "planner": planner_name,
            "place_planner": cfg.place_planner,
            "planner_config": planner_configs,
            "belt_speed": cfg.belt_speed,
        }
        for i in range(picks)
    ]

    def on_result(index: int, rec: dict) -> None:
        inv.writer.trial(index, _write_pick(inv.writer, index, dict(rec)), "manip.Trial")

    with inv.executor() as executor:
        records = run_trials(
            simulate_pick,
            payloads,
            seed=inv.seed,
            executor=executor,
            on_result=on_result,
            progress=not inv.quiet and not inv.json_mode,
            description=f"{picks} {mode} picks",
        )
    summary = summarize(records)

    from rich.table import Table

    table = Table(title=f"simulate-conveyor: {mode}, {planner_name}, {picks} picks")
    table.add_column("figure")
    table.add_column("value", justify="right")
    lo, hi = summary["ci95"]
    table.add_row(
        "success", f"{summary['successes']}/{picks} ({100 * summary['success_rate']:.0f}%)"
    )
    table.add_row("95% interval", f"{100 * lo:.0f}% – {100 * hi:.0f}%")
    spp = summary["seconds_per_pick"]
    table.add_row("seconds per pick", "–" if spp is None else f"{spp:.2f}")
    pm = summary["perception_ms"]
    table.add_row("perception ms (mean / p95)", f"{pm['mean']} / {pm['p95']}")
    pl = summary["planning_ms"]
    table.add_row("planning ms (median / p95)", f"{pl['median']} / {pl['p95']}")
    table.add_row("localization error mm", str(summary["localization_error_mm"]["mean"]))
    bs = summary["belt_speed_estimate"]
    table.add_row("belt speed estimate m/s", f"{bs['mean']} ± {bs['std']}")
    for cause, count in summary["failures"].items():
        if count:
            table.add_row(f"failed: {cause.replace('_', ' ')}", str(count))
    inv.show(table)
    return {"mode": mode, "planner": planner_name, "objects": names, **summary}
