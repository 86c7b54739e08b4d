"""The core of ``manip record-grasp``: candidates from poses or sampling, then verification.

``record_grasps`` builds ``Grasp`` records (pregrasp, grasp, postgrasp lifts, preshape,
goal region) for one object and one hand, and with ``verify=True`` plays each in
simulation through the caller's ``run_trials`` (the CLI passes an executor), keeping
the grasps that hold. Nothing here imports pybullet; the trials do, in their workers.
"""

from __future__ import annotations

from collections.abc import Callable, Collection, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from pydantic import BaseModel

from manipcli.config import RecordGraspConfig, SimConfig
from manipcli.executors.trials import Trial
from manipcli.grasps.database import GoalRegion, Grasp, GraspDatabase, unique_names
from manipcli.grasps.sampling import (
    HandProxy,
    explicit_grasp,
    pregrasp_from_grasp,
    sample_antipodal,
)

RunTrials = Callable[[Callable[[Trial], dict], list[Any]], list[dict]]


@dataclass
class Rejected:
    """A candidate that failed verification, and why (``facts``: the trial's result)."""

    grasp: Grasp
    reason: str
    facts: dict[str, Any] = field(default_factory=dict)


@dataclass
class RecordResult:
    """What ``record_grasps`` produced.

    ``kept``: grasps to add to the database (all candidates when not verified);
    ``rejected``: verified candidates that failed; ``candidates``: every candidate in
    order; ``sampling``: counts of sampled placements thrown away, by reason;
    ``trials``: the verification results, in candidate order.
    """

    kept: list[Grasp]
    rejected: list[Rejected]
    candidates: list[Grasp]
    sampling: dict[str, int] = field(default_factory=dict)
    trials: list[dict[str, Any]] = field(default_factory=list)

    def summary(self) -> dict[str, Any]:
        """JSON-ready summary: kept grasps and each rejected one with its reason."""
        return {
            "candidates": len(self.candidates),
            "kept": [g.summary() for g in self.kept],
            "rejected": [
                {"name": r.grasp.name, "source": r.grasp.source, "reason": r.reason}
                for r in self.rejected
            ],
            "sampling_rejected": dict(self.sampling),
        }


def run_inline(fn: Callable[[Trial], dict], payloads: list[Any], seed: int = 0) -> list[dict]:
    """A ``run_trials`` that runs every trial here, in order (tests and notebooks)."""
    return [fn(Trial(index=i, seed=seed, payload=p)) for i, p in enumerate(payloads)]


def _hand_parts(hand: Any) -> tuple[type, Any]:
    """(class, instance) of a hand given as either."""
    if isinstance(hand, type):
        return hand, hand(hand.Config())
    return type(hand), hand


def record_grasps(
    model: Any,
    hand: Any,
    *,
    explicit: Sequence[str] = (),
    pregrasp_offset: float | None = None,
    preshape: dict[str, float] | None = None,
    sample: int = 0,
    verify: bool = False,
    config: RecordGraspConfig | None = None,
    sim_config: SimConfig | None = None,
    rng: np.random.Generator,
    run_trials: RunTrials | None = None,
    taken_names: Collection[str] = (),
) -> RecordResult:
    """Candidate grasps of ``hand`` on ``model`` (an ``ObjectModel``), verified if asked.

    ``explicit``: ``"x y z roll pitch yaw"`` strings (the hand frame in the object
    frame), named g0, g1, … ; ``preshape``: finger joint → position (rad) applied over the
    hand's open preshape for every candidate (the fingers' shape on the approach, e.g. the
    barrett's spread; ``parse_preshape`` reads the CLI's text); ``sample``: how many
    antipodal candidates to draw from ``model.mesh()``, named sampled-0, … (indices skip
    ``taken_names``, e.g. the database's, so new grasps never overwrite old ones).
    ``pregrasp_offset`` defaults to ``config.pregrasp_offset``. ``run_trials(fn,
    payloads)`` must return ``fn``'s results in payload order (default: ``run_inline``).
    ``hand``: a Hand class or instance (its config is what the trials use). ``BadInput``
    for a malformed ``--grasp``.
    """
    config = config if config is not None else RecordGraspConfig()
    sim_config = sim_config if sim_config is not None else SimConfig()
    hand_cls, hand_obj = _hand_parts(hand)
    offset = config.pregrasp_offset if pregrasp_offset is None else float(pregrasp_offset)
    pregrasp_from_grasp(np.eye(4), offset)  # BadInput early for a bad offset

    opener = getattr(hand_obj, "open_preshape", None)
    shape = dict(opener()) if callable(opener) else {}
    shape.update({str(k): float(v) for k, v in (preshape or {}).items()})
    goal = GoalRegion(
        x=config.goal_tolerance.x,
        y=config.goal_tolerance.y,
        theta=config.goal_tolerance.theta,
        theta_period=float(model.planar_symmetry_period()),
    )
    lifts = np.array([[0.0, 0.0, float(h)] for h in config.postgrasp_lifts]).reshape(-1, 3)

    def make(name: str, T_grasp: np.ndarray, T_pre: np.ndarray, source: str) -> Grasp:
        return Grasp(
            name=name,
            hand=hand_cls.name,
            T_obj_grasp=T_grasp,
            T_obj_pregrasp=T_pre,
            postgrasp_lifts=lifts.copy(),
            preshape=dict(shape),
            goal_region=goal,
            source=source,  # type: ignore[arg-type]
        )

    candidates: list[Grasp] = []
    # all errors before any work
    parsed = [explicit_grasp(text, offset, config.pregrasp_from) for text in explicit]
    explicit_names = unique_names(taken_names, "g", len(parsed))
    for name, (T_grasp, T_pre) in zip(explicit_names, parsed, strict=True):
        candidates.append(make(name, T_grasp, T_pre, "explicit"))

    sampling: dict[str, int] = {}
    if sample > 0:
        samples = sample_antipodal(
            model.mesh(),
            hand_cls.max_opening,
            hand_cls.finger_depth,
            int(sample),
            rng,
            config.friction_cone,
            proxy=HandProxy.for_hand(hand_cls),
            pregrasp_offset=offset,
        )
        sampling = samples.rejected
        names = unique_names(taken_names, "sampled-", len(samples.T_obj_grasp))
        for name, T_grasp in zip(names, samples.T_obj_grasp, strict=True):
            candidates.append(make(name, T_grasp, pregrasp_from_grasp(T_grasp, offset), "sampled"))

    if not verify:
        return RecordResult(
            kept=list(candidates), rejected=[], candidates=candidates, sampling=sampling
        )

    from manipcli.sim.verify import verify_grasp, verify_payload

    hand_config = (
        hand_obj.config.model_dump(mode="json") if isinstance(hand_obj.config, BaseModel) else {}
    )
    payloads = [
        verify_payload(
            object_name=model.name,
            object_root=model.root,
            urdf_file=model.urdf_file,
            hand_cls=hand_cls,
            hand_config=hand_config,
            grasp_name=g.name,
            T_obj_grasp=g.T_obj_grasp,
            T_obj_pregrasp=g.T_obj_pregrasp,
            preshape=g.preshape,
            sim_config=sim_config,
            record_config=config,
        )
        for g in candidates
    ]
    runner = run_trials if run_trials is not None else run_inline
    results = list(runner(verify_grasp, payloads)) if payloads else []
    if len(results) != len(candidates):
        raise RuntimeError(
            f"run_trials returned {len(results)} results for {len(candidates)} trials"
        )
    kept: list[Grasp] = []
    rejected: list[Rejected] = []
    for g, res in zip(candidates, results, strict=True):
        if res.get("kept"):
            g.verified = True
            g.verification = {"lift": float(res["lift"]), "slip_mm": float(res["slip_mm"])}
            kept.append(g)
        else:
            rejected.append(Rejected(grasp=g, reason=str(res.get("reason")), facts=dict(res)))
    return RecordResult(
        kept=kept, rejected=rejected, candidates=candidates, sampling=sampling, trials=results
    )


def parse_preshape(text: str, hand: Any) -> dict[str, float]:
    """Finger joint → position of ``--preshape 'joint=value,…'`` (radians, the hand's
    ``joint_names``). ``BadInput`` for an unknown joint, a bad number, or a position
    outside the joint's range (when the hand gives ``lower``/``upper``)."""
    import math

    from manipcli.errors import BadInput

    names = list(getattr(hand, "joint_names", ()))
    lower, upper = getattr(hand, "lower", None), getattr(hand, "upper", None)
    fix = f"write --preshape 'joint=radians,…' with joints of {hand.name}: {', '.join(names)}"
    out: dict[str, float] = {}
    for item in [t for t in str(text).replace(";", ",").split(",") if t.strip()]:
        key, sep, value = item.partition("=")
        key = key.strip()
        try:
            v = float(value)
        except ValueError:
            v = math.nan
        if not sep or not math.isfinite(v):
            raise BadInput(f"--preshape item '{item.strip()}' is not joint=radians", fix)
        if key not in names:
            raise BadInput(f"--preshape: {hand.name} has no joint '{key}'", fix)
        k = names.index(key)
        if (
            lower is not None
            and upper is not None
            and not (float(lower[k]) - 1e-9 <= v <= float(upper[k]) + 1e-9)
        ):
            raise BadInput(
                f"--preshape {key}={v:g} is outside its range "
                f"[{float(lower[k]):g}, {float(upper[k]):g}] rad",
                fix,
            )
        out[key] = v
    if not out:
        raise BadInput(f"--preshape '{text}' names no joint", fix)
    return out


def new_database(model: Any) -> GraspDatabase:
    """An empty database for ``model`` (stamped with its input_hash)."""
    return GraspDatabase(object=model.name, object_hash=model.input_hash)
