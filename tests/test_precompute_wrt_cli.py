"""`manip precompute-wrt`: WRT sets and observation tables, kept when current."""

from __future__ import annotations

import numpy as np
import trimesh
from cli_helpers import assert_bad_input

from manipcli.tactile.table import ObservationTable
from manipcli.tactile.wrt import load_wrts


def test_tables_for_a_mesh_object_not_in_the_repository(manip, tmp_path):
    # a 6 x 6 x 9 cm block from a mesh file, a Barrett goal grasp, then the tables
    trimesh.creation.box([0.06, 0.06, 0.09]).export(tmp_path / "block.stl")
    assert manip("model-object", "block", "--mesh", "block.stl").returncode == 0
    r = manip("record-grasp", "block", "--hand", "barrett", "--sample", "12", "--verify", "--json")
    assert r.returncode == 0 and r.json()["kept"], r
    r = manip("precompute-wrt", "block", "--hand", "barrett", "--grid", "7x7x5", "--json")
    assert r.returncode == 0, r
    out = r.json()
    kinds = {t["kind"] for t in out["tables"]}
    assert {"goal", "sweep", "reorient"} <= kinds
    assert all(t["recomputed"] for t in out["tables"])
    wrts = load_wrts(tmp_path / out["wrt_file"])
    assert [w.name for w in wrts.wrts] == [t["wrt"] for t in out["tables"]]
    goal = ObservationTable.load(tmp_path / out["tables"][0]["path"])
    assert goal.first_contact_u.shape == (7, 7, 5)
    # the block is C4: the θ axis covers at most a quarter turn
    assert out["theta_period"] == np.pi / 2
    # a second run keeps the current tables; --force recomputes them
    again = manip(
        "precompute-wrt", "block", "--hand", "barrett", "--grid", "7x7x5", "--json"
    ).json()
    assert not any(t["recomputed"] for t in again["tables"])
    forced = manip("precompute-wrt", "block", "--grid", "7x7x5", "--force", "--json").json()
    assert all(t["recomputed"] for t in forced["tables"])


def test_bad_input(manip, tmp_path):
    assert manip("model-object", "peg", "--primitive", "box 0.05 0.05 0.1").returncode == 0
    assert_bad_input(
        manip("precompute-wrt", "peg", "--hand", "barrett"), "record-grasp peg --hand barrett"
    )
    assert_bad_input(manip("precompute-wrt", "peg", "--hand", "parallel-jaw"), "geometry")
    assert_bad_input(manip("precompute-wrt", "peg", "--grid", "31x31"), "--grid")
    assert_bad_input(manip("precompute-wrt", "peg", "--extent", "0.1,-1,0.2"), "--extent")
    assert not (tmp_path / "wrt").exists()
