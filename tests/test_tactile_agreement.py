"""The simulator and the precomputed observation table agree where they should.

The goal WRT of the built-in tea box runs in pybullet against the box placed at known
offsets from the estimated pose; the observation (did the guarded move stop, where,
which fingertips touched) is compared with the table's nominal observation for the same
offset. Physics may bump the box and contacts at edges are decided by margins, so the
test asks for agreement on most offsets, not all.
"""

from __future__ import annotations

import numpy as np
import pytest

from manip_plugins.hands.barrett import BarrettHand
from manipcli.config import resolve
from manipcli.grasps.database import load_database
from manipcli.library import find_grasps, find_object
from manipcli.sim.tactile import execute_wrt
from manipcli.sim.world import World
from manipcli.tactile.grid import GridSpec
from manipcli.tactile.precompute import compute_table
from manipcli.tactile.wrt import goal_wrt
from manipcli.transforms import T_planar


@pytest.fixture(scope="module")
def setup(tmp_path_factory):
    resolved = resolve(env={}, cwd=tmp_path_factory.mktemp("cwd"))
    model = find_object("box", resolved)
    hand = BarrettHand()
    wrt = goal_wrt(model, hand, load_database(find_grasps("box", resolved)))
    grid = GridSpec((5, 5, 3), (0.015, 0.015, 0.15), np.pi)
    return model, hand, wrt, grid, compute_table(model, hand, wrt, grid)


def _simulate(model, hand, wrt, T_world_true):
    """Run the WRT for the estimate at the origin, the object truly at ``T_world_true``."""
    with World() as world:
        world.add_plane()
        body = world.load_object(model, T_world_true)  # the truth, used only to place it
        state = hand.spawn(world, wrt.T_world_home)
        return execute_wrt(
            world,
            hand,
            state,
            wrt,
            np.eye(4),
            body,
            np.random.default_rng(0),
            noise=False,
            only_object=True,
            guard="sensors",
        )


def _tips(names):
    return {n for n in names if n.endswith("_tip")}


def test_simulated_observations_match_the_table_across_offsets(setup):
    model, hand, wrt, grid, table = setup
    names = [s.name for s in hand.sensors]
    cells = [(i, j, k) for i in range(5) for j in range(5) for k in (0, 2)][::2] + [(2, 2, 1)]
    stop = tips = contact = every = 0
    for i, j, k in cells:
        offset = grid.axis(0)[i], grid.axis(1)[j], grid.axis(2)[k]
        obs = _simulate(model, hand, wrt, T_planar(*offset))
        nominal_u = float(min(table.first_contact_u[i, j, k], wrt.k))
        contact += obs.arm_contact == (nominal_u < wrt.k - 1e-6)
        stop += abs(obs.stop_u - nominal_u) < 0.1
        touched = {c.sensor for c in obs.contacts}
        nominal = {names[s] for s in np.flatnonzero(table.sensor_touch[i, j, k])}
        tips += _tips(touched) == _tips(nominal)
        every += touched == nominal
    n = len(cells)
    assert contact / n >= 0.9 and stop / n >= 0.9 and tips / n >= 0.85, (contact, stop, tips, n)
    assert every / n >= 0.8, (every, n)  # pads included


def test_at_zero_offset_the_goal_grasp_closes_all_fingers_in_both(setup):
    model, hand, wrt, grid, table = setup
    names = [s.name for s in hand.sensors]
    centre = tuple(v // 2 for v in grid.n)
    assert table.first_contact_u[centre] >= wrt.k  # the nominal trajectory reaches the grasp
    nominal = _tips(names[s] for s in np.flatnonzero(table.sensor_touch[centre]))
    obs = _simulate(model, hand, wrt, np.eye(4))
    assert not obs.arm_contact
    assert _tips(c.sensor for c in obs.contacts) == nominal and len(nominal) >= 2
