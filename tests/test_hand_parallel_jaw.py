"""The parallel-jaw hand plugin and the hand conformance check."""

from __future__ import annotations

from typing import ClassVar

import numpy as np
import pytest
from pydantic import BaseModel, ConfigDict, ValidationError

from manip_plugins.hands import parallel_jaw as pj
from manip_plugins.hands.parallel_jaw import ParallelJawHand
from manipcli.sim.hand_motion import wait_fingers
from manipcli.sim.world import World
from manipcli.testing import check_hand
from manipcli.transforms import T_from_xyz_rpy


def test_parallel_jaw_passes_check_hand() -> None:
    check_hand(ParallelJawHand)


class _NoClose(ParallelJawHand):
    def close(self, world, state) -> None:  # forgets to command the fingers
        pass


class _NoMove(ParallelJawHand):
    def move_to(self, world, state, T_world_hand) -> None:  # ignores its target
        pass


class _ZeroOpening(ParallelJawHand):
    max_opening: ClassVar[float] = 0.0


class _LaxConfig(BaseModel):
    model_config = ConfigDict(extra="allow")
    grasp_force: float = 50.0
    finger_speed: float = 0.1
    drive_force: float = 400.0
    encoder_noise: float = 0.0


class _ExtraKeysAllowed(ParallelJawHand):
    Config: ClassVar[type[BaseModel]] = _LaxConfig


class _BadEncoders(ParallelJawHand):
    def encoders(self, world, state, rng=None) -> np.ndarray:
        return np.zeros(3)


class _ClosesThroughObjects(ParallelJawHand):
    """Reports encoders as if closed on nothing whatever it holds."""

    def encoders(self, world, state, rng=None) -> np.ndarray:
        q = super().encoders(world, state, rng)
        return np.where(q < 0.039, 0.0, q)


@pytest.mark.parametrize(
    ("hand_cls", "message"),
    [
        (_NoClose, "close\\(\\) did not move the fingers"),
        (_NoMove, "move_to does not reach its target"),
        (_ZeroOpening, "max_opening"),
        (_ExtraKeysAllowed, "forbid extra keys"),
        (_BadEncoders, "shape"),
        (_ClosesThroughObjects, "as if closed on nothing"),
    ],
)
def test_check_hand_rejects_broken_hands(hand_cls: type, message: str) -> None:
    with pytest.raises(AssertionError, match=message):
        check_hand(hand_cls)


def test_class_constants_match_the_urdf_geometry() -> None:
    hand = ParallelJawHand()
    T = T_from_xyz_rpy([0.0, 0.0, 0.5])  # hand frame = world frame shifted up
    with World() as world:
        state = hand.spawn(world, T)
        world.step(world.steps_for(0.3))
        left, right = (world.aabb(state.body, j) for j in state.data["joints"])
        palm = world.aabb(state.body, -1)
        margin = 0.0015  # pybullet pads AABBs by its collision margin
        # inner faces of the open fingers are max_opening apart
        assert left[0, 1] - right[1, 1] == pytest.approx(ParallelJawHand.max_opening, abs=1e-4)
        assert left[1, 2] - 0.5 == pytest.approx(pj.FINGER_LENGTH, abs=margin)
        assert palm[1, 2] - 0.5 == pytest.approx(0.0, abs=margin)
        # the fingertip centre lies on the fingers, between palm and tip
        assert 0.0 < ParallelJawHand.finger_depth < pj.FINGER_LENGTH
        # the sampling proxy describes the same boxes
        for (size, centre), box in zip(
            ParallelJawHand.collision_boxes(), [palm, left, right], strict=True
        ):
            lo = np.asarray(centre) - 0.5 * np.asarray(size) + [0, 0, 0.5]
            hi = np.asarray(centre) + 0.5 * np.asarray(size) + [0, 0, 0.5]
            np.testing.assert_allclose(box[0], lo, atol=margin)
            np.testing.assert_allclose(box[1], hi, atol=margin)
        np.testing.assert_allclose(hand.encoders(world, state), [0.04, 0.04], atol=1e-6)
        assert hand.opening(world, state) == pytest.approx(0.08, abs=1e-5)


@pytest.mark.parametrize("force", [15.0, 45.0])
def test_fingers_squeeze_with_the_grasp_force(force: float) -> None:
    hand = ParallelJawHand(ParallelJawHand.Config(grasp_force=force))
    T = T_from_xyz_rpy([0.0, 0.0, 0.5], [np.pi, 0.0, 0.0])
    with World() as world:
        state = hand.spawn(world, T)
        box = world.add_box([0.03, 0.05, 0.03], T @ T_from_xyz_rpy([0, 0, 0.04]), mass=0.0)
        hand.close(world, state)
        assert wait_fingers(world, hand, state)
        world.step(5)
        for link in state.data["joints"]:
            contacts = world.contacts(state.body, box)
            squeeze = sum(c.normal_force for c in contacts if c.link_a == link)
            assert squeeze == pytest.approx(force, rel=0.05)
        np.testing.assert_allclose(hand.encoders(world, state), [0.025, 0.025], atol=5e-4)


def test_encoder_noise_needs_an_rng_and_is_reproducible() -> None:
    noisy = ParallelJawHand.Config(encoder_noise=0.002)
    with pytest.raises(ValueError, match="rng"):
        ParallelJawHand(noisy)
    readings = []
    for _ in range(2):
        hand = ParallelJawHand(noisy, rng=np.random.default_rng(3))
        with World() as world:
            state = hand.spawn(world, T_from_xyz_rpy([0, 0, 0.5]))
            readings.append(np.array([hand.encoders(world, state) for _ in range(400)]))
    np.testing.assert_array_equal(readings[0], readings[1])
    err = readings[0] - 0.04
    assert np.std(err) == pytest.approx(0.002, rel=0.15)
    assert abs(np.mean(err)) < 0.0005


def test_config_rejects_unknown_and_bad_values() -> None:
    with pytest.raises(ValidationError):
        ParallelJawHand.Config(grip_force=10.0)
    with pytest.raises(ValidationError):
        ParallelJawHand.Config(grasp_force=-1.0)
    assert ParallelJawHand().describe()["max_opening"] == pytest.approx(0.08)


def test_preshape_opens_the_fingers_partway() -> None:
    hand = ParallelJawHand()
    with World() as world:
        state = hand.spawn(world, T_from_xyz_rpy([0, 0, 0.5]))
        hand.open(world, state, {"finger_joint1": 0.02, "finger_joint2": 0.03})
        assert wait_fingers(world, hand, state)
        np.testing.assert_allclose(hand.encoders(world, state), [0.02, 0.03], atol=2e-4)
        hand.open(world, state)
        assert wait_fingers(world, hand, state)
        np.testing.assert_allclose(
            hand.encoders(world, state), list(hand.open_preshape().values()), atol=2e-4
        )
