"""Observation tables from geometry: contacts, symmetry, save/load, staleness.

The hand here is a stand-in with the Barrett contract (``joint_names``, ``finger_chains``,
``forward_kinematics``, ``surface_points``, ``closing_path``, ``sensors``): a palm box and
three two-link box fingers, F1/F2 on +y and F3 on -y, closing towards y = 0. Its numbers
are chosen here, so the expected contacts follow from plain geometry.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from manipcli.config import ModelObjectConfig
from manipcli.objects.build import build_model
from manipcli.tactile.grid import GridSpec
from manipcli.tactile.precompute import compute_table, precompute_all
from manipcli.tactile.table import ObservationTable, is_current, stored_hash
from manipcli.tactile.wrt import WRT
from manipcli.transforms import rot_x, rot_z

FAST = ModelObjectConfig(sdf_resolution=0.005, sdf_padding=0.03)

PALM = (0.08, 0.12, 0.03)  # palm box, front face at z = 0
PROX, DIST = 0.06, 0.05  # link lengths
WIDTH, THICK = 0.02, 0.012  # finger cross-section (along x, along y)
BASE_Y = 0.05
BASES = {1: (0.025, BASE_Y), 2: (-0.025, BASE_Y), 3: (0.0, -BASE_Y)}


@dataclass(frozen=True)
class SensorSpec:
    name: str
    kind: str
    link: str
    centre: np.ndarray
    normal: np.ndarray
    size: np.ndarray


def _box_points(size, centre, spacing: float) -> np.ndarray:
    """Points on the surface of an axis-aligned box, about ``spacing`` apart."""
    size, centre = np.asarray(size, float), np.asarray(centre, float)
    out = []
    for a in range(3):
        b, c = [i for i in range(3) if i != a]
        nb = max(int(math.ceil(size[b] / spacing)), 1) + 1
        nc = max(int(math.ceil(size[c] / spacing)), 1) + 1
        gb, gc = np.meshgrid(np.linspace(-0.5, 0.5, nb), np.linspace(-0.5, 0.5, nc))
        for side in (-0.5, 0.5):
            p = np.zeros((gb.size, 3))
            p[:, a] = side * size[a]
            p[:, b] = gb.ravel() * size[b]
            p[:, c] = gc.ravel() * size[c]
            out.append(p + centre)
    return np.unique(np.round(np.concatenate(out), 9), axis=0)


class StandInHand:
    """Palm + three two-link fingers; joint order spread, f1_prox, f1_dist, ..., f3_dist."""

    name = "stand-in"
    joint_names = ("spread", "f1_prox", "f1_dist", "f2_prox", "f2_dist", "f3_prox", "f3_dist")
    finger_chains = (("f1_prox", "f1_dist"), ("f2_prox", "f2_dist"), ("f3_prox", "f3_dist"))
    max_opening = 2 * BASE_Y - THICK
    config = None

    def __init__(self) -> None:
        inner = {1: -1.0, 2: -1.0, 3: 1.0}  # the side facing the other fingers, along y
        sensors = [
            SensorSpec(
                "palm", "pad", "palm", np.zeros(3), np.array([0, 0, 1.0]), np.array([0.06, 0.08])
            )
        ]
        for f in (1, 2, 3):
            n = np.array([0.0, inner[f], 0.0])
            sensors.append(
                SensorSpec(
                    f"f{f}_tip",
                    "fingertip",
                    f"f{f}_dist",
                    np.array([0, inner[f] * THICK / 2, DIST - 0.01]),
                    n,
                    np.array([WIDTH, 0.02]),
                )
            )
            sensors.append(
                SensorSpec(
                    f"f{f}_prox_pad",
                    "pad",
                    f"f{f}_prox",
                    np.array([0, inner[f] * THICK / 2, PROX / 2]),
                    n,
                    np.array([WIDTH, PROX - 0.01]),
                )
            )
        self.sensors = tuple(sensors)

    def forward_kinematics(self, q) -> dict[str, np.ndarray]:
        q = np.asarray(q, float)
        out = {"palm": np.eye(4)}
        for f in (1, 2, 3):
            prox, dist = q[2 * f - 1], q[2 * f]
            sign = 1.0 if f < 3 else -1.0  # F1/F2 close towards -y, F3 towards +y
            spread = {1: q[0], 2: -q[0], 3: 0.0}[f]
            T = np.eye(4)
            T[:3, :3] = rot_z(spread) @ rot_x(sign * prox)
            T[:3, 3] = [*BASES[f], 0.0]
            out[f"f{f}_prox"] = T
            D = np.eye(4)
            D[:3, :3] = rot_x(sign * dist)
            D[2, 3] = PROX
            out[f"f{f}_dist"] = T @ D
        return out

    def link_shapes(self):
        shapes = {"palm": [("box", np.array(PALM), _T(0, 0, -PALM[2] / 2))]}
        for f in (1, 2, 3):
            shapes[f"f{f}_prox"] = [("box", np.array([WIDTH, THICK, PROX]), _T(0, 0, PROX / 2))]
            shapes[f"f{f}_dist"] = [("box", np.array([WIDTH, THICK, DIST]), _T(0, 0, DIST / 2))]
        return shapes

    def surface_points(self, spacing: float) -> dict[str, np.ndarray]:
        return {
            link: _box_points(size, T[:3, 3], spacing)
            for link, [(_, size, T)] in self.link_shapes().items()
        }

    def closing_path(self, finger: int, n: int) -> np.ndarray:
        t = np.linspace(0.0, 1.0, n)
        q = np.zeros((n, len(self.joint_names)))
        q[:, 1 + 2 * finger] = 1.4 * t
        q[:, 2 + 2 * finger] = 0.9 * t
        return q


def _T(x, y, z) -> np.ndarray:
    T = np.eye(4)
    T[:3, 3] = [x, y, z]
    return T


def down(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """Hand pose pointing down (+z of the hand = -z of the object) at (x, y, z)."""
    T = np.eye(4)
    T[:3, :3] = rot_z(yaw) @ rot_x(math.pi)
    T[:3, 3] = [x, y, z]
    return T


def straight_down(x: float, y: float, z_from: float, z_to: float, close: bool = True) -> WRT:
    return WRT(
        name="down",
        kind="info",
        T_world_home=down(x, y, z_from + 0.1),
        waypoints=np.stack([down(x, y, z_from), down(x, y, z_to)]),
        preshape={},
        close=close,
    )


@pytest.fixture(scope="module")
def models(tmp_path_factory) -> dict:
    root = tmp_path_factory.mktemp("objects")
    out = {}
    for name, spec, sym in (
        ("box", "box 0.06 0.04 0.05", None),
        ("can", "cylinder 0.03 0.08", "Cinf"),
        ("can1", "cylinder 0.03 0.08", "C1"),  # the same can, its symmetry not used
    ):
        out[name], _ = build_model(name, primitive=spec, out_root=root, config=FAST, symmetry=sym)
    return out


HAND = StandInHand()
GRID = GridSpec(n=(9, 9, 5), step=(0.01, 0.01, 0.2), theta_period=math.pi)
REACH = PROX + DIST  # fingertips' distance from the palm along the hand's +z, open


def test_palm_stops_earlier_where_the_box_is_under_it(models):
    box = models["box"]  # 6 x 4 x 5 cm, top at z = 0.05
    # the palm comes straight down over the centre, fingers open around it: the palm
    # meets the top at z_hand = 0.05 (it is 12 cm wide along y, the fingers clear the box)
    wrt = straight_down(0.0, 0.0, 0.20, 0.02, close=False)
    table = compute_table(box, HAND, wrt, GRID)
    u = table.first_contact_u
    assert u.shape == GRID.n
    centre = u[4, 4, 2]  # offset (0, 0, 0)
    assert np.isfinite(centre)
    # path: home (u 0) -> z 0.20 (u 1) -> z 0.02 (u 2): palm front reaches z 0.05 at
    # u = 1 + (0.20 - 0.05) / 0.18
    assert centre == pytest.approx(1 + 0.15 / 0.18, abs=0.03)
    # the palm touches the box first: the palm pad is the touching sensor
    assert table.sensor_touch[4, 4, 2, 0]
    assert table.sensor_points[4, 4, 2, 0, 2] == pytest.approx(0.05, abs=0.004)
    assert table.sensor_normals[4, 4, 2, 0] == pytest.approx([0, 0, 1], abs=0.1)
    # the fingers (11 cm long, at y ±5 cm) reach further down than the palm: an offset that
    # puts the box under a finger (|dy| >= 3 cm: box edge past 4.4 cm) stops earlier, when
    # the fingertips reach the top; the others stop on the palm
    dy = GRID.axis(1)
    under_finger = np.abs(dy) >= 0.03 - 1e-9
    finger_u = 1 + (0.20 - (0.05 + REACH)) / 0.18
    # (θ = 0, rows |dx| <= 2 cm: there the box also lies under F3, 2 cm wide at x = 0)
    mid = np.abs(GRID.axis(0)) <= 0.02 + 1e-9
    u0 = u[..., 2]
    np.testing.assert_allclose(u0[mid][:, under_finger], finger_u, atol=0.01)
    np.testing.assert_allclose(u0[:, ~under_finger], centre, atol=0.01)
    # the profile is monotone and positive only after the first contact
    prof = table.depth_profile[4, 4, 2]
    assert np.all(np.diff(prof) >= 0)
    before = table.path_u < centre - 0.05
    # the palm ends 3 cm into a box 4 cm wide: up to 2 cm from the nearest face
    assert np.all(prof[before] == 0) and 0.012 < prof[-1] <= 0.0201


def test_a_wrt_that_misses_at_zero_offset_hits_at_a_lateral_offset(models):
    box = models["box"]
    # the hand comes down at y = +0.09 (pointing down, its +y is the world's -y): F1/F2 at
    # world y = 0.04, F3 at 0.14, the palm over y in [0.03, 0.15]; the fingertips end 2 cm
    # below the top. The box (y in ±2 cm) is missed when aligned (F1/F2's faces at 3.4 cm),
    # and hit once it is moved 2 cm or more towards +y.
    z_end = 0.05 + REACH - 0.02
    wrt = straight_down(0.0, 0.09, 0.30, z_end, close=False)
    grid = GridSpec(n=(1, 9, 1), step=(0.01, 0.01, 0.1), theta_period=math.pi)
    table = compute_table(box, HAND, wrt, grid)
    u = table.first_contact_u[0, :, 0]
    dy = grid.axis(1)
    assert u[dy == 0][0] == np.inf  # the aligned box is missed
    assert table.depth_profile[0, 4, 0, -1] == 0.0
    hits = np.isfinite(u)
    assert hits[dy >= 0.02 - 1e-9].all()  # box moved towards F3 (+y) by 2 cm or more: hit
    assert not hits[dy <= 0].any()


def test_symmetric_objects_give_symmetric_tables(models):
    can = models["can"]  # C∞: every θ the same
    # F3 comes down 5 cm from the can's axis, the palm's edge 4 cm: only offsets towards -y hit
    wrt = straight_down(0.0, -0.10, 0.25, 0.05)
    # (steps of 1.5 cm keep every offset at least 5 mm from grazing)
    grid = GridSpec(n=(5, 5, 1), step=(0.015, 0.015, 0.0), theta_period=0.0)
    table = compute_table(can, HAND, wrt, grid)
    assert table.info["theta_slices"] == 1
    # the same can without its symmetry, turned to several θ: every slice agrees with the
    # C∞ table up to the field's discretisation (u 0.02 is 4 mm on this 20 cm segment)
    grid1 = GridSpec(n=(5, 5, 4), step=(0.015, 0.015, 1.3), theta_period=2 * math.pi)
    t1 = compute_table(models["can1"], HAND, wrt, grid1)
    assert t1.info["theta_slices"] == 4
    hit = np.isfinite(table.first_contact_u[..., 0])
    assert hit.any() and not hit.all()
    for k in range(4):
        np.testing.assert_array_equal(np.isfinite(t1.first_contact_u[..., k]), hit)
        np.testing.assert_allclose(
            t1.first_contact_u[..., k][hit], table.first_contact_u[..., 0][hit], atol=0.02
        )
        # which sensors touch after closing agrees but for a few grazing closings
        same = t1.sensor_touch[..., k, :] == table.sensor_touch[..., 0, :]
        assert same.mean() >= 0.95
    # the box is C2 in the model: θ and θ + π give identical rows; a grid over 2π
    box = models["box"]
    assert box.symmetry_order == 2
    wide = GridSpec(n=(3, 3, 4), step=(0.01, 0.01, math.pi / 2), theta_period=2 * math.pi)
    t2 = compute_table(box, HAND, straight_down(0.0, 0.0, 0.25, 0.03), wide)
    th = wide.axis(2)  # -3π/4, -π/4, π/4, 3π/4: pairs π apart are (0, 2) and (1, 3)
    assert th[2] - th[0] == pytest.approx(math.pi)
    np.testing.assert_array_equal(t2.first_contact_u[..., 0], t2.first_contact_u[..., 2])
    np.testing.assert_array_equal(t2.sensor_touch[..., 1, :], t2.sensor_touch[..., 3, :])
    assert t2.info["theta_slices"] == 2


def test_closing_fingers_touch_the_sides_of_the_box(models):
    box = models["box"]  # 4 cm across y: fingers at y ±0.05 close onto y ±0.02
    # the palm 6 cm above the top: proximal links above the box, distal links beside it
    wrt = straight_down(0.0, 0.0, 0.20, 0.05 + PROX)
    grid = GridSpec(n=(1, 1, 1), step=(0.01, 0.01, 0.1), theta_period=math.pi)
    table = compute_table(box, HAND, wrt, grid)
    assert table.first_contact_u[0, 0, 0] == np.inf  # the approach itself is clear
    touch = dict(zip(table.sensors, table.sensor_touch[0, 0, 0], strict=True))
    assert not touch["palm"]
    # every finger closes on the box: one of its pads or its tip touches
    for f in (1, 2, 3):
        assert touch[f"f{f}_tip"] or touch[f"f{f}_prox_pad"], touch
        i = [table.sensors.index(f"f{f}_tip"), table.sensors.index(f"f{f}_prox_pad")]
        pts = table.sensor_points[0, 0, 0, i]
        nrm = table.sensor_normals[0, 0, 0, i]
        ok = np.isfinite(pts[:, 0])
        # contacts on the box's y faces, normals pointing out towards the finger
        assert np.all(np.abs(np.abs(pts[ok, 1]) - 0.02) < 0.006)
        side = -1.0 if f < 3 else 1.0  # the hand points down: its +y is the world -y
        assert np.all(nrm[ok, 1] * side > 0.7)
    # the sweeps would cut deep into the box had they not stopped
    assert np.all(table.finger_depth[0, 0, 0] > 0.01)


def test_save_load_round_trip_and_stale_detection(models, tmp_path):
    box = models["box"]
    wrt = straight_down(0.0, 0.0, 0.20, 0.03)
    grid = GridSpec(n=(3, 3, 2), step=(0.01, 0.01, 0.2), theta_period=math.pi)
    table = compute_table(box, HAND, wrt, grid)
    path = table.save(tmp_path / "t" / "down.npz")
    assert not [p for p in path.parent.iterdir() if p.name.startswith(".tmp-")]
    back = ObservationTable.load(path)
    assert back.grid == grid and back.wrt == "down" and back.sensors == table.sensors
    for name in (
        "first_contact_u",
        "depth_profile",
        "sensor_touch",
        "sensor_points",
        "sensor_normals",
        "finger_depth",
        "path_u",
    ):
        np.testing.assert_array_equal(getattr(back, name), getattr(table, name))
    with np.load(path, allow_pickle=False) as data:  # no object arrays inside
        assert "metadata" in data.files
    assert is_current(path, table.input_hash)
    # any input change changes the hash
    other_grid = GridSpec(n=(3, 3, 2), step=(0.01, 0.012, 0.2), theta_period=math.pi)
    same_wrt = replace(wrt, waypoints=wrt.waypoints.copy())  # equal content, new arrays
    moved = WRT(
        **{
            **{f: getattr(wrt, f) for f in ("name", "kind", "T_world_home", "preshape", "close")},
            "waypoints": np.stack([down(0, 0, 0.2), down(0, 0, 0.031)]),
        }
    )
    h = compute_table(box, HAND, wrt, other_grid).input_hash
    assert h != table.input_hash
    assert compute_table(box, HAND, moved, grid).input_hash != table.input_hash
    assert compute_table(box, HAND, same_wrt, grid).input_hash == table.input_hash
    assert not is_current(path, h)
    assert stored_hash(tmp_path / "missing.npz") is None


def test_precompute_all_skips_current_tables(models, tmp_path):
    box = models["box"]
    wrts = [
        straight_down(0.0, 0.0, 0.20, 0.03),
        replace(straight_down(0.01, 0, 0.2, 0.03), name="down2"),
    ]
    grid = GridSpec(n=(3, 3, 1), step=(0.01, 0.01, 0.2), theta_period=math.pi)
    calls = []
    first = precompute_all(box, HAND, wrts, grid, tmp_path, lambda i, n, w: calls.append(i))
    assert [r[0] for r in first] == ["down", "down2"] and calls == [0, 1, 2]
    assert all(Path(p).is_file() for _, _, p in first)
    again = precompute_all(box, HAND, wrts, grid, tmp_path, None)
    assert [s for _, s, _ in again] == [0.0, 0.0]
    changed = precompute_all(box, HAND, wrts, grid, tmp_path, None, contact_margin=0.004)
    assert all(s > 0 for _, s, _ in changed)


def test_fast_field_reads_agree_with_the_trilinear_field(models):
    from manipcli.tactile.precompute import _Field

    sdf = models["box"].sdf()
    field = _Field(sdf)
    rng = np.random.default_rng(3)
    lo, hi = sdf.bounds
    p = lo + (hi - lo) * rng.random((5000, 3))
    exact = sdf(p)
    # nearest read of the finer copy: within the documented 2.7 mm, mostly far less
    err = np.abs(field(p) - exact)
    assert err.max() < 0.003 and np.median(err) < 0.001
    # the shifted and affine reads are the same reads, arranged differently
    d = rng.normal(0, 0.01, (7, 2))
    shifted = field.shifted(p[:50], d)
    q = p[None, :50].repeat(7, 0)
    q[..., :2] -= d[:, None]
    np.testing.assert_array_equal(shifted, field(q))
    A = np.repeat(rot_z(0.3)[None], 7, 0).astype(np.float32)
    b = rng.normal(0, 0.01, (7, 3)).astype(np.float32)
    pts = (p[:50] * 0.5).astype(np.float32)
    ref = field(np.einsum("nij,mj->nmi", A, pts) + b[:, None])
    assert np.mean(field.affine(A, b, pts) == ref) > 0.99  # float rounding at voxel borders
    n = field.normal(np.array([[0.0, 0.0, 0.06], [0.03, 0.0, 0.025]]))  # above the top, +x face
    np.testing.assert_allclose(n, [[0, 0, 1], [1, 0, 0]], atol=0.05)


def test_real_barrett_hand_closes_on_the_box_from_above(models):
    barrett = pytest.importorskip("manip_plugins.hands.barrett")
    from manipcli.tactile.wrt import reorient_wrt

    hand = barrett.BarrettHand()
    box = models["box"]  # 6 x 4 x 5 cm, narrower along y: the fingers close along y
    wrt = reorient_wrt(box, hand)
    grid = GridSpec(n=(1, 1, 1), step=(0.01, 0.01, 0.1), theta_period=math.pi)
    table = compute_table(box, hand, wrt, grid)
    assert table.sensors == tuple(s.name for s in hand.sensors)
    assert table.first_contact_u[0, 0, 0] == np.inf  # the approach from above is clear
    touched = [s for s, t in zip(table.sensors, table.sensor_touch[0, 0, 0], strict=True) if t]
    assert touched, "closing on the box touches it"
    pts = table.sensor_points[0, 0, 0][table.sensor_touch[0, 0, 0]]
    # every contact is on one of the box's y faces (the fingers close along y)
    assert np.all(np.abs(np.abs(pts[:, 1]) - 0.02) < 0.006)
    assert {pts[:, 1].min() < 0, pts[:, 1].max() > 0} == {True}


def test_lattice_reads_are_the_shifted_reads_up_to_the_rounded_offset(models):
    from manipcli.tactile.precompute import _Field

    field = _Field(models["box"].sdf())
    lattice = field.lattice(0.06)  # offsets spanning up to 6 cm in one call
    rng = np.random.default_rng(4)
    q = (rng.uniform(-0.06, 0.06, (400, 3)) + (0, 0, 0.025)).astype(np.float32)
    d = rng.uniform(-0.03, 0.03, (150, 2)).astype(np.float32)
    got = lattice.min_reads(q, lattice.offsets(d))
    ref = field.shifted(q, d).min(axis=1)
    # the offset is rounded to 1/8 voxel: a read moves to the neighbouring voxel at most
    assert np.mean(got == ref) > 0.9
    np.testing.assert_allclose(got, ref, atol=1.01 * field.res)
    # reads beyond the field's box, near it or far, are its clipped reads
    hi = field.sdf.bounds[1]
    out = np.float32([[hi[0] + 0.01, 0.0, 0.02], [0.0, hi[1] + 0.015, 0.03]])
    for shift in (0.0, 0.3):
        pts = out + np.float32([shift, -shift, 0.05])
        got = lattice.min_reads(pts, lattice.offsets(d))
        np.testing.assert_allclose(got, field.shifted(pts, d).min(axis=1), atol=1.01 * field.res)
    # offsets spanning more than the padding: None (the caller falls back to ``shifted``)
    assert lattice.min_reads(q, lattice.offsets(np.float32([[-0.2, 0], [0.2, 0]]))) is None


class _ReversedExecutor:
    """Runs items here in reverse order, each through a pickle round trip (as workers)."""

    def map_unordered(self, fn, items):
        import pickle

        items = list(items)
        for k in reversed(range(len(items))):
            yield k, fn(pickle.loads(pickle.dumps(items[k])))


def test_precompute_all_through_an_executor_gives_the_same_tables(models, tmp_path):
    box = models["box"]
    wrts = [
        straight_down(0.0, 0.0, 0.20, 0.03),
        replace(straight_down(0.01, 0, 0.2, 0.03), name="down2"),
        replace(straight_down(-0.01, 0, 0.2, 0.03), name="down3"),
    ]
    grid = GridSpec(n=(3, 3, 1), step=(0.01, 0.01, 0.2), theta_period=math.pi)
    here = precompute_all(box, HAND, wrts, grid, tmp_path / "here", None)
    calls = []
    there = precompute_all(
        box,
        HAND,
        wrts,
        grid,
        tmp_path / "there",
        lambda i, n, w: calls.append(i),
        executor=_ReversedExecutor(),
    )
    assert [r[0] for r in there] == [w.name for w in wrts]  # in the WRTs' order
    assert calls == [0, 1, 2, 3]
    for (_, _, a), (_, _, b) in zip(here, there, strict=True):
        ta, tb = ObservationTable.load(a), ObservationTable.load(b)
        assert ta.input_hash == tb.input_hash
        np.testing.assert_array_equal(ta.depth_profile, tb.depth_profile)
        np.testing.assert_array_equal(ta.sensor_touch, tb.sensor_touch)


def test_a_worker_loads_an_objects_field_once_for_all_its_tables(models, tmp_path):
    """Each job carries its own unpickled copy of the model; the worker keeps the first, so
    the touch field is resampled once per object, not once per WRT (as in one process)."""
    from manipcli.tactile import precompute

    box = models["box"]
    wrts = [replace(straight_down(0.01 * k, 0, 0.2, 0.03), name=f"down{k}") for k in range(3)]
    grid = GridSpec(n=(3, 3, 1), step=(0.01, 0.01, 0.2), theta_period=math.pi)
    precompute._field_of.cache_clear()
    precompute._LAST_MODEL.clear()
    precompute_all(box, HAND, wrts, grid, tmp_path, None, executor=_ReversedExecutor())
    assert precompute._field_of.cache_info().misses == 1
    assert precompute._field_of.cache_info().hits == 2


def test_a_sweep_through_a_thin_wall_counts_its_travel_inside_not_half_its_thickness(
    tmp_path_factory,
):
    # a plate 8 mm thick across y, between the fingers: every closing sweep passes through
    # it, but no point of a finger is ever more than 4 mm inside it
    thick = 0.008
    plate, _ = build_model(
        "plate",
        primitive=f"box 0.06 {thick} 0.05",
        out_root=tmp_path_factory.mktemp("plate"),
        config=FAST,
    )
    wrt = straight_down(0.0, 0.0, 0.20, 0.05 + PROX)
    grid = GridSpec(n=(1, 1, 1), step=(0.01, 0.01, 0.1), theta_period=math.pi)
    table = compute_table(plate, HAND, wrt, grid)
    assert table.first_contact_u[0, 0, 0] == np.inf  # the approach itself is clear
    # a finger's sweep counts at least the wall's whole thickness, far more than its depth
    assert np.all(table.finger_depth[0, 0, 0] >= thick), table.finger_depth[0, 0, 0]
