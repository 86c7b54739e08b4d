"""``manip fit-task RUN... --task T``: the task requirements φ(ε) from perturbed trials."""

from pathlib import Path

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()


@command(
    app,
    "fit-task",
    help="Fit a task's requirements φ(ε) = P(success | ε), ε = p - x, from `manip collect task "
    "--policy perturb` runs by GP regression of the Bernoulli parameter (by default "
    "conditioned on the grasp's sensor readings too, φ(ε; z): fit.task_condition), and "
    "report the GP's "
    "average predictive standard deviation against the number of trials (the paper's "
    "stopping criterion). Saves a versioned model folder.",
)
def fit_task(
    inv: Invocation,
    runs: list[Path] = typer.Argument(  # noqa: B008
        None, metavar="RUN...", help="Run files of `manip collect task --policy perturb`."
    ),
    task: str = typer.Option(..., "--task", help="Task whose trials to fit (place, drop...)."),
    out: Path | None = typer.Option(
        None, "--out", help="Model folder to write (default: <fit.models_dir>/task-<TASK>)."
    ),
) -> dict:
    import time

    import numpy as np
    from rich.table import Table

    from manipcli.cli.fit_sensing import read_collect_runs
    from manipcli.errors import BadInput
    from manipcli.postgrasp.io import save_task
    from manipcli.postgrasp.task_model import TaskModel

    cfg = inv.config.fit
    loaded, input_hash, _ = read_collect_runs(
        inv, runs, "collect-task", "give the run files of `manip collect task --policy perturb`"
    )
    eps, y, zs, seen, total = [], [], [], set(), 0
    for _, run in loaded:
        for rec in run.trials:
            total += 1
            seen.add(str(rec.get("task")))
            if rec.get("task") != task or rec.get("policy") != "perturb":
                continue
            if rec.get("success") is None or rec.get("eps") is None:
                continue  # nothing held: no outcome to learn from
            eps.append(rec["eps"])
            y.append(bool(rec["success"]))
            zs.append(rec.get("z"))
    if not eps and task not in seen:
        raise BadInput(
            f"the runs hold no trials of task '{task}' (tasks found: "
            f"{', '.join(sorted(seen)) or 'none'})",
            "pass --task with one of them, or runs of that task",
        )
    if len(eps) < cfg.min_trials:
        raise BadInput(
            f"only {len(eps)} judged '{task}' trials with --policy perturb (fit.min_trials is "
            f"{cfg.min_trials})",
            f"collect more with `manip collect task --task {task} --trials N`",
        )
    eps = np.asarray(eps, dtype=float)
    y = np.asarray(y, dtype=bool)
    if eps.ndim != 2 or eps.shape[1] != 2 or not np.all(np.isfinite(eps)):
        raise BadInput("task trials must have eps = [dr, dtheta]", "check the runs")
    z = None
    if cfg.task_condition == "readings":
        lengths = {len(v) if isinstance(v, list) else -1 for v in zs}
        if len(lengths) != 1 or lengths == {-1} or lengths == {0}:
            raise BadInput(
                "the task trials do not all record the same sensor readings z, which "
                "fit.task_condition = 'readings' needs",
                "fit runs of one hand, or set fit.task_condition to 'none'",
            )
        z = np.asarray(zs, dtype=float)
        if not np.all(np.isfinite(z)):
            raise BadInput("task trials have non-finite readings z", "check the runs")

    started = time.perf_counter()
    model = TaskModel(
        n_optimise=cfg.task_gp_optimise,
        max_train=cfg.gp_max_train,
        condition=cfg.task_condition,
        random_state=inv.seed,
    ).fit(eps, y, z)
    fit_seconds = time.perf_counter() - started
    k = cfg.std_curve_points
    counts = sorted({int(round(v)) for v in np.geomspace(min(20, len(y)), len(y), k)})
    curve = model.std_versus_trials(eps, y, counts, z)
    for i, point in enumerate(curve):
        inv.writer.trial(i, {"task": task, **point})

    out_path = Path(out) if out else Path(cfg.models_dir) / f"task-{task}"
    info = {
        "task": task,
        "trials": int(len(y)),
        "success_rate": float(y.mean()),
        "extent": model.extent_.tolist(),
        "mean_std": model.mean_std_,
        "condition": model.condition,
        "uses_readings": model.conditioned,
        "loo_loglik": [round(float(v), 6) for v in model.loo_loglik_],
        "std_curve": curve,
        "fit_seconds": round(fit_seconds, 3),
    }
    inputs = [{"path": str(p), "command": r.command} for p, r in loaded]
    save_task(model, out_path, input_hash=input_hash, inputs=inputs, info=info)
    inv.artifact(out_path)

    table = Table(title=f"task model '{task}' ({len(y)} perturbed trials)")
    table.add_column("trials", justify="right")
    table.add_column("mean predictive std", justify="right")
    table.add_column("mean φ over the box", justify="right")
    for point in curve:
        table.add_row(str(point["trials"]), f"{point['mean_std']:.4f}", f"{point['mean_phi']:.3f}")
    inv.show(table)
    inv.show(
        f"success rate {y.mean():.2f}, φ(0) = {model.phi_at_zero():.2f}"
        + (" (mean over readings)" if model.conditioned else "")
        + f", leave-one-out log-likelihood φ(ε) {model.loo_loglik_[0]:.4f}, φ(ε; z) "
        f"{model.loo_loglik_[1]:.4f} ({'readings used' if model.conditioned else 'φ(ε) kept'}), "
        f"box ±{model.extent_[0] * 1000:.1f} mm × ±{model.extent_[1]:.3f} rad; model {out_path}"
    )
    return {
        "model": str(out_path),
        "task": task,
        "input_hash": input_hash,
        "trials": int(len(y)),
        "success_rate": round(float(y.mean()), 6),
        "phi_at_zero": round(model.phi_at_zero(), 6),
        "condition": model.condition,
        "uses_readings": model.conditioned,
        "loo_loglik": [round(float(v), 6) for v in model.loo_loglik_],
        "extent": [round(float(e), 6) for e in model.extent_],
        "mean_std": round(model.mean_std_, 6),
        "std_curve": curve,
        "fit_seconds": round(fit_seconds, 3),
    }
