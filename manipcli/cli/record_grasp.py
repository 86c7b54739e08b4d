"""``manip record-grasp OBJECT``: add, sample, verify and list an object's grasps."""

import typer

from manipcli.cli.common import Invocation, command

app = typer.Typer()


def _grasp_table(title: str, grasps: list[dict], rejected: list[dict] | None = None):
    import math

    from rich.table import Table

    table = Table(title=title)
    hands = {g["hand"] for g in grasps}
    show_hand = len(hands) > 1
    for col in ("grasp", *(["hand"] if show_hand else []), "x y z (cm)", "rpy (°)", "outcome"):
        table.add_column(col, no_wrap=True)
    for g in grasps:
        xyz = " ".join(f"{round(v * 100, 1) + 0.0:+.1f}" for v in g["grasp_xyz_rpy"][:3])
        rpy = " ".join(f"{round(math.degrees(v)):+d}" for v in g["grasp_xyz_rpy"][3:])
        if "slip_mm" in g:
            outcome = f"[green]held[/green], slip {g['slip_mm']:.1f} mm"
        else:
            outcome = "verified" if g["verified"] else "not verified"
        table.add_row(g["name"], *([g["hand"]] if show_hand else []), xyz, rpy, outcome)
    for r in rejected or []:
        table.add_row(r["name"], *([""] if show_hand else []), "", "", f"[red]{r['reason']}[/red]")
    return table


def _publish(inv: Invocation, model, grasps, kept_names: set[str]) -> None:
    """The object and every candidate's hand pose, for Foxglove's 3D panel."""
    import numpy as np

    from manipcli.runs import foxglove

    mesh = model.mesh()
    entities = [
        foxglove.scene_entity(
            f"object/{model.name}",
            "object",
            triangles=[foxglove.triangles(np.eye(4), mesh.vertices, mesh.faces, model.color)],
        )
    ]
    for g in grasps:
        rgba = (0.1, 0.8, 0.2, 0.8) if g.name in kept_names else (0.9, 0.2, 0.1, 0.5)
        entities.append(
            foxglove.scene_entity(
                f"grasp/{g.name}",
                "object",
                cubes=[foxglove.cube(g.T_obj_grasp, (0.02, 0.08, 0.01), rgba)],
                spheres=[foxglove.sphere(g.T_obj_pregrasp, 0.01, rgba)],
                metadata={"hand": g.hand, "source": g.source},
            )
        )
    # the object rests on the table at the world origin, as --verify places it
    inv.writer.write(
        "/tf", "foxglove.FrameTransform", foxglove.frame_transform(np.eye(4), "world", "object")
    )
    inv.writer.write("/grasps/scene", "foxglove.SceneUpdate", foxglove.scene_update(entities))
    kept = [g for g in grasps if g.name in kept_names]
    inv.writer.write(
        "/grasps/poses",
        "foxglove.PosesInFrame",
        {
            "timestamp": foxglove.timestamp(),
            "frame_id": "object",
            "poses": [foxglove.pose(g.T_obj_grasp) for g in kept],
        },
    )


def _parse_region(text: str):
    import math

    from manipcli.errors import BadInput

    try:
        v = [float(t) for t in text.split(",")]
    except ValueError:
        v = []
    if len(v) != 3 or not all(math.isfinite(x) for x in v) or min(v[:2]) <= 0 or v[2] < 0:
        raise BadInput(
            f"--goal-region '{text}' is not 'auto' or half-widths x,y > 0, θ >= 0 (m, m, rad)",
            "write e.g. --goal-region auto or --goal-region 0.02,0.02,0.3",
        )
    return v


def _measure_region(
    inv: Invocation, model, hand_obj, g, period: float, first_index: int, error_set: bool = False
):
    """The measured tolerance of grasp ``g`` (trial records numbered from ``first_index``);
    ``error_set``: its region also holds the set of errors it tolerates, tried on a grid
    (``tolerance.measure_error_set``) after the box search found how far it reaches."""
    from pydantic import BaseModel

    from manipcli.executors.run import run_trials
    from manipcli.grasps.tolerance import MAX_HALF, estimate_offset, measure_tolerance
    from manipcli.sim.verify import verify_grasp, verify_payload

    config = hand_obj.config
    hand_config = config.model_dump(mode="json") if isinstance(config, BaseModel) else {}
    written = [first_index]

    # a hand with tactile sensors: the tactile trial's own goal grasp (guarded approach,
    # fingers closing one by one) judged as the trial judges it; other hands: --verify's
    tactile = hasattr(hand_obj, "sensors") and hasattr(hand_obj, "finger_chains")
    if tactile:
        from manipcli.grasps.database import GraspDatabase
        from manipcli.sim.tactile_trial import goal_grasp_payload, goal_grasp_trial
        from manipcli.tactile.wrt import goal_wrt

        one = GraspDatabase(object=model.name, object_hash=model.input_hash, grasps=[g])
        wrt = goal_wrt(model, hand_obj, one, inv.config.tactile.wrt)
        sim_cfg = inv.config.tactile.simulate

    def payload(e):
        if tactile:
            return goal_grasp_payload(
                object_name=model.name,
                object_root=model.root,
                hand_cls=type(hand_obj),
                hand_config=hand_config,
                wrt=wrt,
                sim_config=inv.config.sim,
                error=e,
                guard=sim_cfg.guard,
                speed=sim_cfg.speed,
            )
        return verify_payload(
            object_name=model.name,
            object_root=model.root,
            urdf_file=model.urdf_file,
            hand_cls=type(hand_obj),
            hand_config=hand_config,
            grasp_name=g.name,
            T_obj_grasp=g.T_obj_grasp,
            T_obj_pregrasp=g.T_obj_pregrasp,
            preshape=g.preshape,
            sim_config=inv.config.sim,
            record_config=inv.config.record_grasp,
            T_obj_est=estimate_offset(e),
            hold_only=True,
        )

    def run(errors):
        payloads = [payload(e) for e in errors]
        base = written[0]
        written[0] += len(payloads)

        def keep(i: int, rec: dict) -> None:
            inv.writer.trial(base + i, {**rec, "error": list(errors[i])}, "manip.GraspVerification")

        with inv.executor() as executor:
            results = run_trials(
                goal_grasp_trial if tactile else verify_grasp,
                payloads,
                seed=inv.seed,
                executor=executor,
                on_result=keep,
                progress=not inv.quiet and not inv.json_mode,
                description=f"goal region of {g.name}",
            )
        return [(bool(r["kept"]), r.get("reason"), r.get("error_seen")) for r in results]

    max_half = (*MAX_HALF[:2], inv.config.record_grasp.error_theta_max)
    tolerance = measure_tolerance(run, period, max_half=max_half)
    if error_set:
        import dataclasses

        from manipcli.cli.precompute_wrt import parse_grid
        from manipcli.grasps.tolerance import measure_error_set, solo_extents

        cells = parse_grid(inv.config.record_grasp.error_set_cells, "record_grasp.error_set_cells")
        tolerated = measure_error_set(run, period, solo_extents(tolerance, period), n=cells)
        region = dataclasses.replace(tolerance.region, tolerated=tolerated)
        tolerance = dataclasses.replace(tolerance, region=region)
    return tolerance, written[0]


def _region_size(region, period: float) -> float:
    """How much pose error a region admits: x·y times the share of the yaw range it covers."""
    share = 1.0 if period == 0 else min(1.0, 2 * region.theta / period)
    return region.x * region.y * share


def _region_dict(region) -> dict:
    """The region's half-widths (a measured set's bits stay in the database)."""
    return {k: v for k, v in region.to_dict().items() if k != "tolerated"}


def _set_goal_region(inv: Invocation, model, db, hand_obj, text: str) -> dict:
    """Set the goal grasp's region (x,y,θ), or measure (``auto``) every verified grasp of the
    hand, give each its region and make the most tolerant one the goal grasp (the hand's
    first verified grasp, which the tactile system uses); save the database."""
    import dataclasses

    from manipcli import library
    from manipcli.grasps.database import GoalRegion, save_database
    from manipcli.tactile.wrt import goal_grasp

    period = float(model.planar_symmetry_period())
    measured: dict[str, dict] = {}
    if text.strip().lower() == "auto":
        mine = [g for g in db.for_hand(hand_obj.name) if g.verified]
        if not mine:
            from manipcli.errors import BadInput

            raise BadInput(
                f"object '{model.name}' has no verified grasp for the hand '{hand_obj.name}'",
                f"record one with `manip record-grasp {model.name} --hand {hand_obj.name} "
                "--sample 20 --verify`",
            )
        regions, index = {}, 0
        for g in mine:
            tolerance, index = _measure_region(inv, model, hand_obj, g, period, index)
            measured[g.name] = tolerance.summary()
            r = tolerance.region
            if min(r.x, r.y, r.theta) > 0:  # a grasp that tolerates no error keeps its region
                regions[g.name] = r
            else:
                inv.warn(f"grasp {g.name} held at no tried pose error; its goal region is kept")
        if not regions:
            from manipcli.errors import BadInput

            raise BadInput(
                f"no verified grasp of '{model.name}' for '{hand_obj.name}' held at any tried "
                "pose error; the database is unchanged",
                f"record more grasps with `manip record-grasp {model.name} --hand "
                f"{hand_obj.name} --sample 20 --verify`, then measure again",
            )
        best = max(
            (g for g in mine if g.name in regions),
            key=lambda g: _region_size(regions[g.name], period),
        )
        updated = [
            dataclasses.replace(g, goal_region=regions[g.name]) if g.name in regions else g
            for g in db.grasps
        ]
        # the most tolerant grasp goes first: it becomes the hand's goal grasp
        db.grasps = sorted(updated, key=lambda g: g.name != best.name)
        chosen = best.name
    elif text.strip().lower() == "map":
        from manipcli.cli.precompute_wrt import parse_grid

        parse_grid(inv.config.record_grasp.error_set_cells, "record_grasp.error_set_cells")
        g = goal_grasp(db, hand_obj.name, model.name)
        tolerance, _ = _measure_region(inv, model, hand_obj, g, period, 0, error_set=True)
        measured[g.name] = tolerance.summary()
        ok = tolerance.region.tolerated.ok
        if not ok.any():
            from manipcli.errors import BadInput

            raise BadInput(
                f"the goal grasp {g.name} of '{model.name}' held at no tried pose error; "
                "the database is unchanged",
                f"measure the grasps with `manip record-grasp {model.name} --hand "
                f"{hand_obj.name} --goal-region auto` first",
            )
        region = tolerance.region
        if min(region.x, region.y, region.theta) <= 0:  # the box search found no box
            region = dataclasses.replace(
                region, x=g.goal_region.x, y=g.goal_region.y, theta=g.goal_region.theta
            )
        measured[g.name]["tolerated_share"] = round(float(ok.mean()), 4)
        db.grasps = [dataclasses.replace(o, goal_region=region) if o is g else o for o in db.grasps]
        chosen = g.name
    else:
        x, y, theta = _parse_region(text)
        if period > 0 and theta <= 0:
            from manipcli.errors import BadInput

            raise BadInput(
                f"--goal-region θ must be > 0 for '{model.name}' (only a C∞ object ignores yaw)",
                "give its yaw tolerance, e.g. --goal-region 0.02,0.02,0.3",
            )
        region = GoalRegion(
            x=x, y=y, theta=theta if period > 0 else 3.141592653589793, theta_period=period
        )
        g = goal_grasp(db, hand_obj.name, model.name)
        db.grasps = [dataclasses.replace(o, goal_region=region) if o is g else o for o in db.grasps]
        chosen = g.name
    goal = goal_grasp(db, hand_obj.name, model.name)
    out_path = library.grasps_write_path(model.name, inv.resolved)
    save_database(db, out_path)
    inv.artifact(out_path)
    r = goal.goal_region
    inv.show(
        f"goal grasp of {model.name} ({hand_obj.name}): {chosen}, region ±{r.x * 100:.1f} cm, "
        f"±{r.y * 100:.1f} cm, ±{r.theta:.2f} rad"
        + (f" (the most tolerant of {len(measured)} measured)" if measured else "")
    )
    return {
        "object": model.name,
        "hand": hand_obj.name,
        "grasp": chosen,
        "goal_region": _region_dict(r),
        "measured": measured or None,
        "database": str(out_path),
    }


@command(
    app,
    "record-grasp",
    help="Add grasps to grasps/OBJECT.toml from explicit poses (--grasp) or antipodal sampling "
    "(--sample N); --verify closes the hand on the object in pybullet and lifts it, keeping only "
    "grasps that hold; --list shows the database.",
    option_paths={
        "workers": "executor.workers",
        "executor_name": "executor.name",
        "scheduler": "executor.scheduler",
        "pregrasp_offset": "record_grasp.pregrasp_offset",
        "pregrasp_from": "record_grasp.pregrasp_from",
    },
)
def record_grasp(
    inv: Invocation,
    obj: str = typer.Argument(..., metavar="OBJECT", help="Object name (see objects/)."),
    hand: str | None = typer.Option(None, "--hand", help="Hand plugin, e.g. parallel-jaw."),
    grasp: list[str] | None = typer.Option(
        None, "--grasp", help="Hand pose in the object frame: 'x y z roll pitch yaw' (repeatable)."
    ),
    pregrasp_offset: float | None = typer.Option(
        None, "--pregrasp-offset", help="Pregrasp retreat along the approach (m)."
    ),
    pregrasp_from: str | None = typer.Option(
        None,
        "--pregrasp-from",
        help="Where a --grasp's pregrasp lies: 'approach' (back along the hand's approach) "
        "or 'above' (straight above: the hand comes down vertically onto a tilted grasp).",
    ),
    preshape: str | None = typer.Option(
        None,
        "--preshape",
        help="Finger joints on the approach, over the open hand: 'joint=radians,…' (the "
        "hand's joint names, e.g. barrett 'spread=1.5708,f3_prox=1.5708').",
    ),
    sample: int = typer.Option(0, "--sample", min=0, help="Sample N antipodal grasps on the mesh."),
    verify: bool = typer.Option(False, "--verify", help="Keep only grasps that hold when lifted."),
    list_: bool = typer.Option(False, "--list", help="Show the object's grasp database."),
    workers: int | None = typer.Option(None, "--workers", min=1, help="Worker processes."),
    executor_name: str | None = typer.Option(
        None, "--executor", help="Executor plugin: local, dask."
    ),
    scheduler: str | None = typer.Option(None, "--scheduler", help="Dask scheduler address."),
    goal_region: str | None = typer.Option(
        None,
        "--goal-region",
        help="Goal regions: 'auto' measures the pose error each verified grasp of the hand "
        "tolerates in pybullet and makes the most tolerant one the goal grasp; 'map' also "
        "tries the goal grasp on a grid of errors and makes the set it holds its region; "
        "x,y,θ half-widths (m, m, rad) set the goal grasp's region by hand.",
    ),
) -> dict:
    from manipcli import library, plugins
    from manipcli.errors import BadInput
    from manipcli.grasps.database import add_grasps, load_database, save_database
    from manipcli.grasps.record import new_database, parse_preshape, record_grasps

    resolved = inv.resolved
    model = library.find_object(obj, resolved)
    inv.input(model.root / "model.toml", "object model")
    existing_path = library.find_grasps(obj, resolved)
    db = load_database(existing_path) if existing_path else new_database(model)
    if existing_path:
        inv.input(existing_path, "grasp database")
    stale = db.is_stale(model.input_hash)
    if stale:
        inv.warn(
            f"grasp database {existing_path} was recorded for another version of '{obj}'; "
            "re-record its grasps"
        )

    if list_:
        if grasp or sample or verify or preshape:
            raise BadInput(
                "--list cannot be combined with --grasp, --sample, --verify or --preshape",
                "list first, then record in a second command",
            )
        shown = db.for_hand(hand) if hand else list(db.grasps)
        summaries = [g.summary() for g in shown]
        if summaries:
            inv.show(_grasp_table(f"grasps of {obj}" + (f" for {hand}" if hand else ""), summaries))
        else:
            inv.show(
                f"no grasps recorded for {obj}; add some with "
                f"`manip record-grasp {obj} --hand HAND --sample 20 --verify`"
            )
        return {
            "object": obj,
            "database": str(existing_path) if existing_path else None,
            "stale": stale,
            "grasps": summaries,
        }

    if goal_region is not None:
        if grasp or sample or verify or preshape:
            raise BadInput(
                "--goal-region cannot be combined with --grasp, --sample, --verify or --preshape",
                "record the grasp first, then set its goal region in a second command",
            )
        if hand is None:
            raise BadInput("--goal-region needs --hand", "add --hand NAME")
        return _set_goal_region(inv, model, db, plugins.load("hands", hand, resolved), goal_region)

    if not grasp and not sample:
        raise BadInput(
            "nothing to record", "give --grasp 'x y z roll pitch yaw', --sample N, or --list"
        )
    if hand is None:
        raise BadInput(
            "no hand given", f"add --hand NAME (installed: {', '.join(plugins.names('hands'))})"
        )
    hand_obj = plugins.load("hands", hand, resolved)
    shape = parse_preshape(preshape, hand_obj) if preshape is not None else None
    if scheduler and inv.config.executor.name == "local":
        raise BadInput("--scheduler is a dask option", "add --executor dask")

    def run_trials(fn, payloads):
        return inv.run_trials(
            fn,
            payloads,
            description=f"verifying {len(payloads)} grasps",
            schema="manip.GraspVerification",
        )

    result = record_grasps(
        model,
        hand_obj,
        explicit=grasp or [],
        pregrasp_offset=pregrasp_offset,
        preshape=shape,
        sample=sample,
        verify=verify,
        config=inv.config.record_grasp,
        sim_config=inv.config.sim,
        rng=inv.rng(),
        run_trials=run_trials,
        taken_names=db.names(),
    )
    _publish(inv, model, result.candidates, {g.name for g in result.kept})

    out_path = library.grasps_write_path(obj, resolved)
    if result.kept:
        db = add_grasps(db, result.kept)
        db.object_hash = model.input_hash
        save_database(db, out_path)
        inv.artifact(out_path)
    summary = result.summary()
    inv.show(
        _grasp_table(
            f"{len(result.kept)} of {len(result.candidates)} grasps kept for {obj}",
            summary["kept"],
            summary["rejected"],
        )
    )
    if result.sampling:
        inv.show(
            "sampled placements discarded before simulation: "
            + ", ".join(f"{k} {v}" for k, v in sorted(result.sampling.items()))
        )
    if verify and not result.kept:
        inv.warn("no grasp held; nothing was added to the database")
    summary.update(
        {
            "object": obj,
            "hand": hand,
            "verified": verify,
            "database": str(out_path) if result.kept else None,
        }
    )
    return summary
