"""``manip fit-sensing RUN...``: the prior P(x), the GP likelihood P(z|x), the posterior grid."""

from pathlib import Path

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()


def parse_grid(text: str) -> tuple[int, int]:
    """``"81x90"`` → (81, 90); ``BadInput`` otherwise."""
    from manipcli.errors import BadInput

    parts = text.lower().replace("×", "x").split("x")
    try:
        n = tuple(int(p) for p in parts)
    except ValueError:
        n = ()
    if len(n) != 2 or min(n) < 4 or max(n) > 1001:
        raise BadInput(
            f"--grid '{text}' is not NRxNTHETA with 4..1001 points each", "write e.g. --grid 81x90"
        )
    return n  # type: ignore[return-value]


def read_collect_runs(
    inv: Invocation, paths: list[Path] | None, kind: str | tuple[str, ...], fix: str
):
    """The runs of ``manip collect`` kind ``kind`` (one command, or a tuple of the accepted
    ones; read, checked, recorded as inputs).

    Returns (list of (path, Run), input hash over their sha256s, the recorded state
    topology or None). ``BadInput`` for no runs or a run of another command.
    """
    from manipcli.errors import BadInput
    from manipcli.postgrasp.io import runs_hash
    from manipcli.runs.reader import read_run

    if not paths:
        raise BadInput("no run files given", fix)
    kinds = (kind,) if isinstance(kind, str) else tuple(kind)
    wanted = " or ".join(f"'{k}'" for k in kinds)
    runs, digests, topologies = [], [], set()
    for path in paths:
        run = read_run(path)
        if run.command not in kinds:
            raise BadInput(f"{path} is a '{run.command}' run, not a {wanted} run", fix)
        digests.append(inv.input(path, f"{run.command} run"))
        state = run.summary.get("state") if isinstance(run.summary, dict) else None
        if isinstance(state, dict) and state.get("topology"):
            topologies.add(str(state["topology"]))
        runs.append((Path(path), run))
    if len(topologies) > 1:
        raise BadInput(
            f"the runs record different state topologies ({', '.join(sorted(topologies))})",
            "fit runs of one hand and state definition together",
        )
    return runs, runs_hash(digests), (topologies.pop() if topologies else None)


@command(
    app,
    "fit-sensing",
    help="Fit the sensing model of the post-grasp framework from `manip collect grasps` runs "
    "(and/or `manip collect task` runs: each task trial's held grasp is a blind grasp from a "
    "fresh bin too): "
    "the prior P(x) by a Gaussian KDE with Botev's diffusion bandwidth, the likelihood "
    "P(z|x) = N(z; μ(x), σ²(x)) with one GP per sensor for μ (first half of the grasps) and "
    "one for σ² (squared residuals of the second half), and the posterior P(x|z) on a grid. "
    "Reports held-out log-likelihood and how often the true x falls in the posterior's 50% "
    "and 90% highest-density regions; saves a versioned model folder.",
    option_paths={"grid": "fit.grid"},
)
def fit_sensing(
    inv: Invocation,
    runs: list[Path] = typer.Argument(  # noqa: B008
        None,
        metavar="RUN...",
        help="Run files of `manip collect grasps` or `manip collect task` (their held grasps).",
    ),
    out: Path | None = typer.Option(
        None, "--out", help="Model folder to write (default: <fit.models_dir>/sensing)."
    ),
    grid: str | None = typer.Option(None, "--grid", help="Posterior grid NRxNTHETA (fit.grid)."),
) -> dict:
    import time

    import numpy as np
    from rich.table import Table

    from manipcli.errors import BadInput
    from manipcli.postgrasp.io import save_sensing
    from manipcli.postgrasp.sensing import SensingModel, evaluate

    cfg = inv.config.fit
    shape = parse_grid(grid or cfg.grid)
    loaded, input_hash, topology = read_collect_runs(
        inv,
        runs,
        ("collect-grasps", "collect-task"),
        "give the run files of `manip collect grasps` or `manip collect task`",
    )
    topology = topology or cfg.topology
    X, Z, total = [], [], 0
    for _, run in loaded:
        for rec in run.trials:
            # a task trial grasped until one object was held: each attempt was a blind grasp
            total += int(rec.get("attempts") or 1) if run.command == "collect-task" else 1
            if not rec.get("held") or rec.get("z") is None or rec.get("x") is None:
                continue
            X.append(rec["x"])
            Z.append(rec["z"])
    sizes = {len(z) for z in Z}
    if len(sizes) > 1:
        raise BadInput(
            f"the held grasps have sensor vectors of lengths {sorted(sizes)}",
            "fit runs of one hand together",
        )
    if len(X) < cfg.min_grasps:
        raise BadInput(
            f"only {len(X)} held grasps in {len(loaded)} run(s) (fit.min_grasps is "
            f"{cfg.min_grasps})",
            "collect more with `manip collect grasps --trials N` (or give task runs too)",
        )
    X = np.asarray(X, dtype=float)
    Z = np.asarray(Z, dtype=float)
    if X.shape[1] != 2 or not (np.all(np.isfinite(X)) and np.all(np.isfinite(Z))):
        raise BadInput("held grasps must have x = [r, theta] and finite z", "check the runs")

    # a seeded held-out set; the rest keeps its collection order (first half → μ)
    n_test = int(round(cfg.holdout * len(X)))
    order = inv.rng().permutation(len(X))
    test = np.sort(order[:n_test])
    train = np.sort(order[n_test:])
    started = time.perf_counter()
    model = SensingModel(
        topology=topology,
        grid=shape,
        n_optimise=cfg.gp_optimise,
        max_train=cfg.gp_max_train,
        variance_floor=cfg.variance_floor,
        kde_grid=cfg.kde_grid,
        likelihood=cfg.likelihood,
        power=cfg.power,
        adaptive_prior=cfg.adaptive_prior,
        random_state=inv.seed,
    ).fit(X[train], Z[train])
    fit_seconds = time.perf_counter() - started

    heldout = None
    if n_test:
        ev = evaluate(model, X[test], Z[test])
        per = ev.pop("per_grasp")
        for k, i in enumerate(test):
            inv.writer.trial(
                k,
                {
                    "grasp": int(i),
                    "x": X[i],
                    "z": Z[i],
                    "loglik": float(per["loglik"][k]),
                    "log_posterior": float(per["log_posterior"][k]),
                    "in_hdr50": bool(per["inside"][k, 0]),
                    "in_hdr90": bool(per["inside"][k, 1]),
                    "x_map": per["x_map"][k],
                },
            )
        heldout = {k: (round(v, 6) if isinstance(v, float) else v) for k, v in ev.items()}
        if ev["cells50"] < 6:
            inv.warn(
                f"the 50% posterior region spans a median {ev['cells50']:.0f} grid cells: the grid "
                "is coarse for this sensor and the coverage is quantised (raise --grid)"
            )

    out_path = Path(out) if out else Path(cfg.models_dir) / "sensing"
    info = {
        "grasps": total,
        "held": int(len(X)),
        "train": int(len(train)),
        "test": int(n_test),
        "heldout": heldout,
        "fit_seconds": round(fit_seconds, 3),
        "bandwidth": model.prior_.bandwidth_.tolist(),
        "likelihood": model.likelihood,
        "power": round(float(model.power_), 4),
        "adaptive_prior": bool(model.adaptive_prior),
        "nu": round(float(model.nu_), 3) if np.isfinite(model.nu_) else None,
        "shape": np.round(model.shape_, 4).tolist(),
        "sensors": int(Z.shape[1]),
    }
    inputs = [{"path": str(p), "command": r.command} for p, r in loaded]
    save_sensing(model, out_path, input_hash=input_hash, inputs=inputs, info=info)
    inv.artifact(out_path)

    table = Table(title=f"sensing model ({len(train)} grasps fitted, {n_test} held out)")
    table.add_column("figure")
    table.add_column("value", justify="right")
    table.add_row("held grasps / blind grasps", f"{len(X)} / {total}")
    table.add_row("prior bandwidth r, θ", "{:.4f} m, {:.3f} rad".format(*model.prior_.bandwidth_))
    if info["nu"] is not None:
        sd = np.sqrt(np.diag(model.shape_))
        corr = model.shape_ / np.outer(sd, sd)
        off = corr[np.triu_indices(len(sd), 1)]
        table.add_row(
            "residuals: Student-t ν, correlations",
            f"{info['nu']:.1f}, " + " ".join(f"{c:+.2f}" for c in off),
        )
    if heldout:
        table.add_row("held-out log P(z|x)", f"{heldout['loglik']:.3f}")
        table.add_row("held-out log P(x|z)", f"{heldout['log_posterior']:.3f}")
        table.add_row(
            "coverage of 50% / 90% regions",
            f"{heldout['coverage50']:.2f} / {heldout['coverage90']:.2f}",
        )
        table.add_row(
            "median MAP error r, θ",
            f"{heldout['map_error_r'] * 1000:.1f} mm, {heldout['map_error_theta']:.3f} rad",
        )
    table.add_row("likelihood power τ", f"{model.power_:.3f}")
    table.add_row("fit", f"{fit_seconds:.1f} s")
    table.add_row("model", str(out_path))
    inv.show(table)
    return {
        "model": str(out_path),
        "input_hash": input_hash,
        "topology": topology,
        "grid": list(shape),
        "grasps": total,
        "held": int(len(X)),
        "train": int(len(train)),
        "test": int(n_test),
        "bandwidth": [round(float(b), 6) for b in model.prior_.bandwidth_],
        "likelihood": info["likelihood"],
        "power": info["power"],
        "adaptive_prior": info["adaptive_prior"],
        "nu": info["nu"],
        "shape": info["shape"],
        "heldout": heldout,
        "fit_seconds": round(fit_seconds, 3),
    }
