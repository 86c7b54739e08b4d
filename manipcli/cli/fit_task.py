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
    "stopping criterion). Saves a versioned model folder. With --calibrate MODEL, the RUNs "
    "are `collect task --policy predicted` runs made with MODEL instead, and the map of "
    "MODEL's predicted probabilities onto their outcomes (beta calibration) is saved with a "
    "copy of it.",
)
def fit_task(
    inv: Invocation,
    runs: list[Path] = typer.Argument(  # noqa: B008
        None, metavar="RUN...", help="Run files of `manip collect task --policy perturb`."
    ),
    task: str = typer.Option(..., "--task", help="Task whose trials to fit (place, drop...)."),
    out: Path | None = typer.Option(
        None,
        "--out",
        help="Model folder to write (default: <fit.models_dir>/task-<TASK>; with --calibrate, "
        "MODEL-calibrated).",
    ),
    calibrate: Path | None = typer.Option(
        None,
        "--calibrate",
        help="Task model whose predictions to recalibrate from the given predicted runs.",
    ),
) -> dict:
    if calibrate is not None:
        return _recalibrate(inv, runs, task, calibrate, out)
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
        axes=cfg.task_axes,
        random_state=inv.seed,
    ).fit(eps, y, z)
    fit_seconds = time.perf_counter() - started
    k = cfg.std_curve_points
    counts = sorted({int(round(v)) for v in np.geomspace(min(20, len(y)), len(y), k)})
    curve = model.std_versus_trials(eps, y, counts, z)
    for i, point in enumerate(curve):
        inv.writer.trial(i, {"task": task, **point})

    # φ(ε; z) is not fitted with fit.task_condition = "none": no comparison (NaN: null)
    loo = [round(float(v), 6) if np.isfinite(v) else None for v in model.loo_loglik_]
    out_path = Path(out) if out else Path(cfg.models_dir) / f"task-{task}"
    info = {
        "task": task,
        "trials": int(len(y)),
        "success_rate": float(y.mean()),
        "extent": model.extent_.tolist(),
        "mean_std": model.mean_std_,
        "condition": model.condition,
        "uses_readings": model.conditioned,
        "eps_basis": model.eps_basis_.tolist(),
        "loo_loglik": loo,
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
        + (
            f", leave-one-out log-likelihood φ(ε) {model.loo_loglik_[0]:.4f}, φ(ε; z) "
            f"{model.loo_loglik_[1]:.4f} "
            f"({'readings used' if model.conditioned else 'φ(ε) kept'})"
            if None not in loo
            else f", the paper's φ(ε) (fit.task_condition = 'none'), leave-one-out "
            f"log-likelihood {model.loo_loglik_[0]:.4f}"
        )
        + f", box ±{model.extent_[0] * 1000:.1f} mm × ±{model.extent_[1]:.3f} rad; model {out_path}"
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
        "eps_basis": model.eps_basis_.tolist(),
        "loo_loglik": loo,
        "extent": [round(float(e), 6) for e in model.extent_],
        "mean_std": round(model.mean_std_, 6),
        "std_curve": curve,
        "fit_seconds": round(fit_seconds, 3),
    }


def _recalibrate(inv: Invocation, runs: list[Path], task: str, model_path: Path, out) -> dict:
    """``fit-task --calibrate``: beta calibration of a task model's predicted probabilities
    (``Recalibration``).

    The runs must be `collect task --policy predicted` runs of this task made with this very
    model (its arrays' sha256, recorded in each run's summary) and one sensing model, so
    their trials are the policy the map corrects: the grasps the predictor acts on, the
    actions it chooses, their outcomes. Each trial's raw prediction (``predicted_raw``)
    and outcome fit the map; the saved copy's ``info.calibration`` records the sensing
    model it holds for, the trials, and the ECE before, after (in-sample) and cross-fitted
    (two folds: the map fitted on one half, judged on the other).
    """
    import numpy as np
    from rich.table import Table

    from manipcli.cli.fit_sensing import read_collect_runs
    from manipcli.errors import BadInput
    from manipcli.postgrasp.calibration import (
        Recalibration,
        crossfit_ece,
        expected_calibration_error,
    )
    from manipcli.postgrasp.io import arrays_sha256, load_task, save_task

    model, meta = load_task(model_path)
    if model.calibration_ is not None:
        raise BadInput(
            f"{model_path} is already recalibrated",
            "calibrate the model fit-task wrote from the perturbed runs",
        )
    fix = (
        f"give `manip collect task --task {task} --policy predicted --task-model {model_path}` runs"
    )
    loaded, input_hash, _ = read_collect_runs(inv, runs, "collect-task", fix)
    wanted = meta["arrays_sha256"]
    sensing_shas, predicted, outcome = set(), [], []
    for path, run in loaded:
        summary = run.summary if isinstance(run.summary, dict) else {}
        if summary.get("policy") != "predicted" or summary.get("task") != task:
            raise BadInput(f"{path} is not a --policy predicted run of task '{task}'", fix)
        if summary.get("task_model_sha256") != wanted:
            raise BadInput(
                f"{path} was not made with the task model {model_path} (or was cut short, "
                "or by a manip that did not record its models)",
                fix,
            )
        sensing_shas.add(summary.get("sensing_model_sha256"))
        for rec in run.trials:
            if rec.get("success") is None or rec.get("predicted") is None:
                continue
            raw = rec.get("predicted_raw")
            predicted.append(float(rec["predicted"] if raw is None else raw))
            outcome.append(bool(rec["success"]))
    if len(sensing_shas) != 1:
        raise BadInput("the runs were made with different sensing models", fix)
    cfg = inv.config.fit
    y = np.asarray(outcome, dtype=float)
    if len(y) < cfg.min_trials or y.min(initial=1) == y.max(initial=0):
        raise BadInput(
            f"{len(y)} judged trials, {int(y.sum())} of them successes: calibration needs at "
            f"least fit.min_trials ({cfg.min_trials}) and both outcomes",
            "collect more predicted trials",
        )
    p = np.asarray(predicted, dtype=float)
    try:
        recal = Recalibration.fit(p, y)
    except ValueError as exc:
        raise BadInput(f"cannot calibrate {model_path}: {exc}", "check the runs") from None
    model.calibration_ = recal
    figures = {
        "trials": int(len(y)),
        "success_rate": round(float(y.mean()), 6),
        "mean_predicted_raw": round(float(p.mean()), 6),
        "map": [round(float(v), 6) for v in recal.to_array()],
        "ece_raw": round(expected_calibration_error(p, y), 6),
        "ece_fitted": round(expected_calibration_error(recal(p), y), 6),
        "ece_crossfit": crossfit_ece(p, y, seed=inv.seed),
    }
    # NaN (a fold with one outcome only) is not JSON
    cross = figures["ece_crossfit"]
    figures["ece_crossfit"] = round(cross, 6) if np.isfinite(cross) else None
    info = dict(meta.get("info", {}))
    info["calibration"] = {
        **figures,
        "sensing_model_sha256": sensing_shas.pop(),
        "uncalibrated_model_sha256": wanted,
        "runs_hash": input_hash,
        "runs": [str(path) for path, _ in loaded],
    }
    out_path = Path(out) if out else model_path.with_name(model_path.name + "-calibrated")
    save_task(
        model,
        out_path,
        input_hash=meta["input_hash"],
        inputs=list(meta.get("inputs", []))
        + [{"path": str(path), "command": r.command, "role": "calibration"} for path, r in loaded],
        info=info,
    )
    inv.artifact(out_path)
    table = Table(title=f"recalibration of task model '{task}' ({len(y)} predicted trials)")
    for name in ("a", "b", "c", "ECE raw", "ECE fitted", "ECE cross-fitted"):
        table.add_column(name, justify="right")
    table.add_row(
        *(f"{v:.3f}" for v in recal.to_array()),
        f"{figures['ece_raw']:.3f}",
        f"{figures['ece_fitted']:.3f}",
        "–" if cross != cross else f"{cross:.3f}",
    )
    inv.show(table)
    inv.show(f"model {out_path} (the map of {model_path}'s predictions; same actions)")
    return {
        "model": str(out_path),
        "task": task,
        "calibrated_from": str(model_path),
        "model_sha256": arrays_sha256(out_path),
        **figures,
    }
