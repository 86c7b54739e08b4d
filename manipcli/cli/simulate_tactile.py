"""``manip simulate-tactile``: tactile grasping episodes under pose uncertainty, in pybullet."""

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()

NAMED_UNCERTAINTY = ("low", "high")


def parse_uncertainty(text: str, option: str = "--uncertainty") -> tuple[float, float, float]:
    """``low`` | ``high`` | ``σx,σy,σθ`` (m, m, rad) → σ; ``BadInput`` otherwise."""
    from manipcli.cli.precompute_wrt import parse_positive_triple
    from manipcli.tactile.grid import HIGH_UNCERTAINTY, LOW_UNCERTAINTY

    named = {"low": LOW_UNCERTAINTY, "high": HIGH_UNCERTAINTY}
    if text.strip().lower() in named:
        return tuple(named[text.strip().lower()])  # type: ignore[return-value]
    return parse_positive_triple(
        text,
        option,
        "low, high or three positive σx,σy,σθ (m, m, rad)",
        f"high or {option} 0.02,0.02,0.2",
    )


def refine_spec(text: str, spec, n, symmetry_order: int):
    """The finer grid of ``--refine`` (``none``: None), or None when it is not finer than
    ``spec`` in x and y (a run already on it, or on a finer one, has nothing to refine)."""
    from manipcli.tactile.grid import GridSpec

    if text.strip().lower() == "none":
        return None, None
    sigma = parse_uncertainty(text, "--refine")
    fine = GridSpec.from_uncertainty(sigma, n, symmetry_order)
    if any(f >= c for f, c in zip(fine.step[:2], spec.step[:2], strict=True)):
        return None, None
    return fine, sigma


def summarise(records: list[dict], level: float = 0.9) -> dict:
    """The run's figures: success rate with its binomial interval, actions, timings."""
    from collections import Counter

    import numpy as np

    from manipcli.analysis.stats import clopper_pearson

    n = len(records)
    k = sum(1 for r in records if r["success"])
    selections = [ms for r in records for ms in r["selection_ms"]]
    lo, hi = clopper_pearson(k, n, level) if n else (0.0, 1.0)
    return {
        "trials": n,
        "successes": k,
        "success_rate": k / n if n else 0.0,
        "ci90": [lo, hi],
        "mean_actions": (sum(r["actions"] for r in records) / n) if n else 0.0,
        "selection_ms": {
            f"p{q}": float(np.percentile(selections, q)) if selections else None for q in (50, 90)
        },
        "failures": dict(Counter(r["failure"] for r in records if r["failure"])),
    }


@command(
    app,
    "simulate-tactile",
    help="Simulate tactile grasping episodes: each draws the object's true pose from the "
    "initial belief, places it in pybullet, and lets the strategy touch it with WRTs (run at "
    "the MAP pose, observed through the sensor model, the belief updated with manip's "
    "models) until the goal grasp is safe; the grasp is judged at the true pose and lifted.",
    option_paths={
        "strategy": "tactile.simulate.strategy",
        "depth": "tactile.simulate.depth",
        "uncertainty": "tactile.simulate.uncertainty",
        "trials": "tactile.simulate.trials",
        "target_success": "tactile.simulate.target_success",
        "max_actions": "tactile.simulate.max_actions",
        "refine": "tactile.simulate.refine",
        "grid": "tactile.grid",
        "workers": "executor.workers",
        "executor_name": "executor.name",
        "scheduler": "executor.scheduler",
    },
)
def simulate_tactile(
    inv: Invocation,
    obj: str = typer.Option(..., "--object", help="Object name (see objects/)."),
    hand: str = typer.Option("barrett", "--hand", help="Hand plugin with a geometry model."),
    strategy: str | None = typer.Option(
        None, "--strategy", help="open-loop, rrg-goal, rrg-info, rrg-info-entropy, or a plugin."
    ),
    depth: int | None = typer.Option(None, "--depth", min=1, max=4, help="Lookahead depth."),
    uncertainty: str | None = typer.Option(
        None, "--uncertainty", help="low (1 cm, 1 cm, 3°), high (5 cm, 5 cm, 30°) or σx,σy,σθ."
    ),
    trials: int | None = typer.Option(None, "--trials", min=1, help="Episodes to simulate."),
    target_success: float | None = typer.Option(
        None, "--target-success", help="Target success rate in (0, 1); δ = 1 - it."
    ),
    max_actions: int | None = typer.Option(
        None, "--max-actions", min=0, help="WRTs before the goal grasp is forced."
    ),
    grid: str | None = typer.Option(
        None, "--grid", help="Belief cells NXxNYxNT over ±3σ (config tactile.grid)."
    ),
    refine: str | None = typer.Option(
        None,
        "--refine",
        help="Finer grid the belief moves onto once concentrated: low, σx,σy,σθ or none.",
    ),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Worker processes."),
    executor_name: str | None = typer.Option(
        None, "--executor", help="Executor plugin: local, dask."
    ),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address."),
) -> dict:
    import time

    from manipcli import plugins
    from manipcli.cli.precompute_wrt import parse_grid, tactile_inputs
    from manipcli.errors import BadInput
    from manipcli.sim.tactile_trial import tactile_trial, trial_payload
    from manipcli.tactile.grid import GridSpec
    from manipcli.tactile.store import current_wrts, ensure_tables
    from manipcli.tactile.wrt import goal_grasp

    cfg = inv.config.tactile
    sim = cfg.simulate
    if scheduler and inv.config.executor.name == "local":
        raise BadInput("--scheduler is a dask option", "add --executor dask")
    sigma = parse_uncertainty(sim.uncertainty)
    n = parse_grid(cfg.grid)
    strategy_cls = plugins.plugin_class("strategies", sim.strategy)
    strategy_config = inv.resolved.plugin_config(
        "strategies", sim.strategy, strategy_cls.Config
    ).model_dump(mode="json")
    if "depth" in strategy_cls.Config.model_fields:
        strategy_config["depth"] = sim.depth
    model, hand_obj, database = tactile_inputs(inv, obj, hand)
    goal_region = goal_grasp(database, hand_obj.name, model.name).goal_region
    spec = GridSpec.from_uncertainty(sigma, n, model.symmetry_order)
    fine, fine_sigma = refine_spec(sim.refine, spec, n, model.symmetry_order)

    wrts, wrt_file = current_wrts(cfg.tables_dir, model, hand_obj, database, cfg.wrt)
    inv.artifact(wrt_file)
    t = time.perf_counter()
    with inv.executor() as executor:
        tables = ensure_tables(cfg.tables_dir, model, hand_obj, wrts, spec, executor=executor)
        fine_tables = (
            []
            if fine is None
            else ensure_tables(cfg.tables_dir, model, hand_obj, wrts, fine, executor=executor)
        )
    computed = [name for name, seconds, _ in tables if seconds > 0]
    computed += [f"{name} (refine)" for name, seconds, _ in fine_tables if seconds > 0]
    if computed:
        inv.info(f"computed {len(computed)} observation tables in {time.perf_counter() - t:.1f} s")
    for _, _, path in [*tables, *fine_tables]:
        inv.input(path, "observation table")
    refine_payload = None
    if fine is not None:
        refine_payload = {
            "grid": fine,
            "tables": {name: path for name, _, path in fine_tables},
            "sigma": fine_sigma,
            "mass": sim.refine_mass,
        }

    payload = trial_payload(
        object_name=model.name,
        object_root=model.root,
        hand_cls=type(hand_obj),
        hand_config=hand_obj.config.model_dump(mode="json"),
        strategy_cls=strategy_cls,
        strategy_config=strategy_config,
        wrt_file=wrt_file,
        tables={name: path for name, _, path in tables},
        grid=spec,
        sigma=sigma,
        goal_region=goal_region,
        delta=1.0 - sim.target_success,
        max_actions=sim.max_actions,
        sim_config=inv.config.sim,
        guard=sim.guard,
        speed=sim.speed,
        snapshots=sim.snapshots,
        refine=refine_payload,
        lift_from_goal=sim.lift_from_goal,
    )
    base_ns = time.time_ns()

    def before_write(i: int, rec: dict) -> None:
        # Belief snapshots go on their own channel, timed by the trial's simulated clock
        # (trial i's episode starts at base + i·1000 s) so Foxglove plays each one back.
        for scene in rec.pop("_scenes", []):
            ts = scene["entities"][0]["timestamp"]
            ns = base_ns + i * 1_000_000_000_000 + ts["sec"] * 1_000_000_000 + ts["nsec"]
            for entity in scene["entities"]:
                entity["timestamp"] = {"sec": ns // 1_000_000_000, "nsec": ns % 1_000_000_000}
            inv.writer.write("/tactile/belief", "foxglove.SceneUpdate", scene, log_time_ns=ns)

    records = inv.run_trials(
        tactile_trial,
        [payload] * sim.trials,
        description=f"{sim.strategy} on {obj}",
        before_write=before_write,
    )
    summary = summarise(records)

    from rich.table import Table

    table = Table(title=f"simulate-tactile: {obj}, {sim.strategy}, uncertainty {sim.uncertainty}")
    for col in (
        "trials",
        "successes",
        "success rate",
        "90% interval",
        "mean actions",
        "selection ms (p50 / p90)",
        "failures",
    ):
        table.add_column(col)
    sel = summary["selection_ms"]
    fmt = lambda v: "-" if v is None else f"{v:.1f}"  # noqa: E731
    table.add_row(
        str(summary["trials"]),
        str(summary["successes"]),
        f"{summary['success_rate']:.0%}",
        f"{summary['ci90'][0]:.0%} – {summary['ci90'][1]:.0%}",
        f"{summary['mean_actions']:.2f}",
        f"{fmt(sel['p50'])} / {fmt(sel['p90'])}",
        ", ".join(f"{k}: {v}" for k, v in sorted(summary["failures"].items())) or "none",
    )
    inv.show(table)
    return {
        "object": obj,
        "hand": hand,
        "strategy": sim.strategy,
        "strategy_config": strategy_config,
        "uncertainty": list(sigma),
        "grid": list(spec.n),
        "refine": None if fine is None else {"step": list(fine.step), "mass": sim.refine_mass},
        "target_success": sim.target_success,
        "lift_from_goal": sim.lift_from_goal,
        "tables_computed": computed,
        **summary,
    }
