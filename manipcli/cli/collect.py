"""``manip collect grasps|task``: the post-grasp paper's data collection in simulation."""

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer(
    help="Collect post-grasp data: blind grasps from a bin (grasps) and perturbed or "
    "predicted task trials (task).",
    no_args_is_help=True,
    add_completion=False,
)

STATE = {
    "names": ["r", "theta"],
    "theta_period": 3.141592653589793,
    "topology": "mobius",
    "definition": "the object's axis (least-inertia line through its centre of mass) "
    "projected along the approach onto the palm plane; theta = its angle from the hand's "
    "+x axis wrapped to [-pi/2, pi/2), r = signed distance from the palm centre along "
    "n = (-sin theta, cos theta); (r, theta) == (-r, theta + pi). See docs/post-grasp.md.",
}

EXECUTOR_PATHS = {
    "workers": "executor.workers",
    "executor_name": "executor.name",
    "scheduler": "executor.scheduler",
    "hand": "postgrasp.collect.hand",
    "obj": "postgrasp.collect.object",
}


def _setup(inv: Invocation, trials: int):
    """The object model, hand class and its config, checked."""
    from manipcli import library, plugins
    from manipcli.errors import BadInput

    cfg = inv.config.postgrasp.collect
    if trials < 1:
        raise BadInput(f"--trials {trials} is not a positive count", "give --trials 1 or more")
    if inv.config.executor.scheduler and inv.config.executor.name == "local":
        raise BadInput("--scheduler is a dask option", "add --executor dask")
    model = library.find_object(cfg.object, inv.resolved)
    inv.input(model.root / "model.toml", "object model")
    hand_cls = plugins.plugin_class("hands", cfg.hand)
    hand_config = inv.resolved.plugin_config("hands", cfg.hand, hand_cls.Config)
    return cfg, model, hand_cls, hand_config.model_dump(mode="json")


def _rate_table(title: str, rows: list[tuple[str, str]]):
    from rich.table import Table

    table = Table(title=title, show_header=False)
    for k, v in rows:
        table.add_row(k, v)
    return table


@command(
    app,
    "grasps",
    run_name="collect-grasps",
    help="Blind open-loop grasps from a bin of objects: each trial drops the objects into a "
    "fresh bin, grasps once, and records the finger encoders z and, when exactly one object "
    "is held, its in-hand state x = (r, theta). Failed singulations are kept as such.",
    option_paths=EXECUTOR_PATHS,
)
def grasps(
    inv: Invocation,
    hand: str | None = typer.Option(None, "--hand", help="Hand plugin (default simple-hand)."),
    obj: str | None = typer.Option(None, "--object", help="Object in the bin (default marker)."),
    trials: int = typer.Option(100, "--trials", help="Number of grasps."),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Worker processes."),
    executor_name: str | None = typer.Option(
        None, "--executor", help="Executor plugin: local, dask."
    ),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address."),
) -> dict:
    import time

    from manipcli.sim.postgrasp import collect_payload, grasp_trial

    cfg, model, hand_cls, hand_config = _setup(inv, trials)
    payload = collect_payload(
        model=model, hand_cls=hand_cls, hand_config=hand_config, collect=cfg, sim=inv.config.sim
    )
    started = time.perf_counter()
    records = inv.run_trials(grasp_trial, [payload] * trials, description="blind grasps")
    seconds = time.perf_counter() - started
    counts = {"held": 0, "empty": 0, "multiple": 0}
    for r in records:
        counts["held" if r["held"] else r["failure"]] += 1
    rate = counts["held"] / trials
    inv.show(
        _rate_table(
            f"{trials} blind grasps of {model.name} with {hand_cls.name}",
            [
                ("one held (singulated)", f"{counts['held']} ({100 * rate:.0f}%)"),
                ("nothing held", str(counts["empty"])),
                ("several held", str(counts["multiple"])),
                ("wall time", f"{seconds:.1f} s ({trials / seconds:.2f} trials/s)"),
            ],
        )
    )
    return {
        "hand": hand_cls.name,
        "object": model.name,
        "trials": trials,
        "held": counts["held"],
        "empty": counts["empty"],
        "multiple": counts["multiple"],
        "singulation_rate": round(rate, 4),
        "finger_joints": list(hand_cls.finger_joints),
        "state": STATE,
        "trials_per_second": round(trials / seconds, 3),
    }


def _model_path(option: str, value: str | None):
    from pathlib import Path

    from manipcli.errors import BadInput

    if not value:
        raise BadInput(f"--policy predicted needs {option}", f"add {option} PATH (from fit-*)")
    path = Path(value)
    if not path.exists():
        raise BadInput(
            f"{option} {path} does not exist",
            "give a model written by `manip fit-sensing` / `manip fit-task`",
        )
    return path


@command(
    app,
    "task",
    run_name="collect-task",
    help="Task trials: grasp one object from a bin, choose the action parameter p (x plus a "
    "uniform error in +-Delta r, +-Delta theta with --policy perturb, or the predictor's best "
    "action from z with --policy predicted), run the task's action a_p and judge it by physics.",
    option_paths=EXECUTOR_PATHS,
)
def task(
    inv: Invocation,
    task_name: str = typer.Option(..., "--task", help="Task plugin: place, drop, insert."),
    trials: int = typer.Option(100, "--trials", help="Number of task trials."),
    perturb: str | None = typer.Option(
        None, "--perturb", help="Half-ranges 'Δr,Δθ' (m, rad) of ε; default: the task's own."
    ),
    policy: str = typer.Option("perturb", "--policy", help="perturb or predicted."),
    sensing_model: str | None = typer.Option(
        None, "--sensing-model", help="Sensing model from fit-sensing (--policy predicted)."
    ),
    task_model: str | None = typer.Option(
        None, "--task-model", help="Task model from fit-task (--policy predicted)."
    ),
    hand: str | None = typer.Option(None, "--hand", help="Hand plugin (default simple-hand)."),
    obj: str | None = typer.Option(None, "--object", help="Object in the bin (default marker)."),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Worker processes."),
    executor_name: str | None = typer.Option(
        None, "--executor", help="Executor plugin: local, dask."
    ),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address."),
) -> dict:
    import time

    from manipcli import plugins
    from manipcli.errors import BadInput, unknown
    from manipcli.postgrasp.collect import parse_perturb
    from manipcli.sim.postgrasp import collect_payload, task_trial

    if task_name not in plugins.names("tasks"):
        raise unknown("task", task_name, plugins.names("tasks"))
    if policy not in ("perturb", "predicted"):
        raise unknown("policy", policy, ["perturb", "predicted"])
    task_cls = plugins.plugin_class("tasks", task_name)
    task_config = inv.resolved.plugin_config("tasks", task_name, task_cls.Config)
    half: tuple[float, float] | None = None
    if policy == "perturb":
        if perturb is not None:
            try:
                half = parse_perturb(perturb)
            except ValueError as exc:
                raise BadInput(
                    f"--perturb '{perturb}' {exc}", "write e.g. --perturb 0.01,0.3 (m, rad)"
                ) from None
        else:
            half = tuple(getattr(task_config, "perturb", (0.0, 0.0)))
    elif perturb is not None:
        raise BadInput("--perturb applies to --policy perturb", "drop --perturb")
    sensing = task_m = None
    if policy == "predicted":
        sensing = _model_path("--sensing-model", sensing_model)
        task_m = _model_path("--task-model", task_model)
        try:
            from manipcli.postgrasp.action import ActionPredictor
        except ImportError:
            raise BadInput(
                "this installation has no action predictor (manipcli.postgrasp.action)",
                "use --policy perturb",
            ) from None
        ActionPredictor.load(sensing, task_m)  # fail here, once, on a bad model
    cfg, model, hand_cls, hand_config = _setup(inv, trials)
    payload = collect_payload(
        model=model,
        hand_cls=hand_cls,
        hand_config=hand_config,
        collect=cfg,
        sim=inv.config.sim,
        task_cls=task_cls,
        task_config=task_config.model_dump(mode="json"),
        perturb=half,
        policy=policy,
        sensing_model=str(sensing.resolve()) if sensing else None,
        task_model=str(task_m.resolve()) if task_m else None,
    )
    started = time.perf_counter()
    records = inv.run_trials(task_trial, [payload] * trials, description=f"{task_name} trials")
    seconds = time.perf_counter() - started
    judged = [r for r in records if r["success"] is not None]
    wins = sum(1 for r in judged if r["success"])
    attempts = sum(r["attempts"] for r in records)
    rate = wins / len(judged) if judged else None
    rows = [
        ("grasped one object", f"{len(judged)} of {trials} ({attempts} grasps)"),
        ("succeeded", f"{wins}" + (f" ({100 * rate:.0f}% of grasped)" if judged else "")),
        ("wall time", f"{seconds:.1f} s ({trials / seconds:.2f} trials/s)"),
    ]
    out = {
        "task": task_name,
        "policy": policy,
        "trials": trials,
        "grasped": len(judged),
        "grasp_attempts": attempts,
        "successes": wins,
        "success_rate": round(rate, 4) if rate is not None else None,
        "perturb": list(half) if half is not None else None,
        "finger_joints": list(hand_cls.finger_joints),
        "state": STATE,
        "trials_per_second": round(trials / seconds, 3),
    }
    if policy == "predicted":
        from manipcli.postgrasp.io import arrays_sha256

        # the models' identities: `fit-task --calibrate` learns only from runs of its model
        out["sensing_model_sha256"] = arrays_sha256(sensing)
        out["task_model_sha256"] = arrays_sha256(task_m)
        predicted = [r["predicted"] for r in judged]
        mean = sum(predicted) / len(predicted) if predicted else None
        out["mean_predicted"] = round(mean, 4) if mean is not None else None
        rows.insert(2, ("mean predicted", f"{mean:.2f}" if mean is not None else "-"))
    inv.show(_rate_table(f"{task_name} with {hand_cls.name} ({policy})", rows))
    return out
