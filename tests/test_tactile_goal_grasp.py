"""The tactile trial's goal grasp on its own (``goal_grasp_trial``): how goal regions are
measured. Real pybullet runs of the Barrett hand on the built-in can, grasped from the
side (palm towards -x, the fingers closing along y around it)."""

from __future__ import annotations

import numpy as np
import pytest

from manip_plugins.hands.barrett import BarrettHand
from manipcli import library
from manipcli.config import SimConfig, resolve
from manipcli.executors.trials import Trial
from manipcli.grasps.database import GraspDatabase
from manipcli.grasps.record import record_grasps
from manipcli.sim.tactile_trial import goal_grasp_payload, goal_grasp_trial, judge
from manipcli.tactile.wrt import goal_wrt


@pytest.fixture(scope="module")
def can_side():
    resolved = resolve(env={})
    model = library.find_object("can", resolved)
    hand = BarrettHand(BarrettHand.Config())
    grasp = record_grasps(
        model,
        hand,
        explicit=["0.04 0 0.055 0 -1.5708 0"],
        pregrasp_offset=0.17,
        rng=np.random.default_rng(0),
    ).kept[0]
    db = GraspDatabase(object="can", object_hash=model.input_hash, grasps=[grasp])
    return model, hand, goal_wrt(model, hand, db, resolved.config.tactile.wrt)


def _run(can_side, error):
    model, hand, wrt = can_side
    payload = goal_grasp_payload(
        object_name="can",
        object_root=model.root,
        hand_cls=BarrettHand,
        hand_config=hand.config.model_dump(mode="json"),
        wrt=wrt,
        sim_config=SimConfig(),
        error=error,
    )
    return goal_grasp_trial(Trial(index=0, seed=0, payload=payload))


def test_an_exact_estimate_is_held_and_seen_exact(can_side):
    r = _run(can_side, (0.0, 0.0, 0.0))
    assert r["kept"] and r["reason"] is None and r["lift"] > 0.1
    assert np.abs(r["error_seen"][:2]).max() < 0.005


def test_an_object_nearer_than_estimated_stops_the_palm_and_is_seen_where_it_is(can_side):
    # the can 2 cm nearer the approaching palm (+x): the guarded move stops at the touch,
    # so the grasp meets it at its own pose, and it is held
    r = _run(can_side, (0.02, 0.0, 0.0))
    assert r["kept"], r
    assert abs(r["error_seen"][0]) < 0.01


def test_a_sideways_error_beyond_the_finger_clearance_stops_the_hand_short(can_side):
    # 1.5 cm sideways the can is under a fingertip's path (clearance (8.4 - 6.7) / 2 cm):
    # the fingertip meets it first and the hand stops centimetres short of the grasp
    r = _run(can_side, (0.0, 0.015, 0.0))
    assert r["error_seen"][0] < -0.05
    assert r["error_seen"][1] == pytest.approx(0.015, abs=0.005)


def test_judge_order():
    base = {"tilt": 0.0, "short": False, "held": True}
    assert judge(base) is None and judge({**base, "inside": True}) is None
    assert judge({**base, "held": False}) == "dropped"
    assert judge({**base, "held": False, "inside": False}) == "outside goal region"
    assert judge({**base, "short": True, "inside": False}) == "stopped short"
    assert judge({**base, "tilt": 1.0, "short": True}) == "knocked over"


def test_a_tilted_rim_pinch_come_down_vertically_is_not_stopped_by_the_rim():
    # the tea cup's wall pinch, tilted 13.6° along its wall's taper: come in along its own
    # approach, the inner fingers slide down beside the wall and meet the rim when the cup
    # is 4 mm off (the hand stops early, and the grasp lands twice as far off); come
    # straight down they clear it
    resolved = resolve(env={})
    model = library.find_object("teacup", resolved)
    hand = BarrettHand(BarrettHand.Config())
    pose = "-0.05102 -0.05394 0.13667 2.90435 0 2.40528"
    seen = {}
    for source in ("approach", "above"):
        config = resolved.config.record_grasp.model_copy(update={"pregrasp_from": source})
        grasp = record_grasps(
            model, hand, explicit=[pose], config=config, rng=np.random.default_rng(0)
        ).kept[0]
        db = GraspDatabase(object="teacup", object_hash=model.input_hash, grasps=[grasp])
        payload = goal_grasp_payload(
            object_name="teacup",
            object_root=model.root,
            hand_cls=BarrettHand,
            hand_config=hand.config.model_dump(mode="json"),
            wrt=goal_wrt(model, hand, db, resolved.config.tactile.wrt),
            sim_config=SimConfig(),
            error=(0.0, 0.004, 0.0),
        )
        r = goal_grasp_trial(Trial(index=0, seed=0, payload=payload))
        assert r["kept"], r
        seen[source] = np.abs(np.asarray(r["error_seen"][:2]) - [0.0, 0.004]).max()
    assert seen["approach"] > 0.003
    assert seen["above"] < 0.001
