"""Figures of the tactile precomputation: observation tables of WRTs."""

from __future__ import annotations

import time
from pathlib import Path

from benchmarks import figure

REPO = Path(__file__).resolve().parents[1]


@figure("precompute_wrt", "s", repeat=2)
def precompute_wrt() -> float:
    """Seconds per WRT for a 31x31x25 table (built-in box, real barrett hand, low-σ grid; mean of info-0, sweep, reorient; target 5 s)."""  # noqa: E501
    from manip_plugins.hands.barrett import BarrettHand
    from manipcli.config import WRTConfig
    from manipcli.objects.model import load_model
    from manipcli.tactile.grid import LOW_UNCERTAINTY, GridSpec
    from manipcli.tactile.precompute import compute_table
    from manipcli.tactile.wrt import info_wrts, reorient_wrt, sweep_wrt

    hand = BarrettHand()
    model = load_model(REPO / "objects" / "box")
    # the box is C2: 25 θ cells within its period π
    grid = GridSpec.from_uncertainty(LOW_UNCERTAINTY, (31, 31, 25), model.symmetry_order)
    # 5 mm clearance: the Barrett's 8.4 cm opening then fits the box's 7 cm faces
    info = info_wrts(model, hand, WRTConfig(finger_clearance=0.005))[:1]
    wrts = [*info, sweep_wrt(model, hand), reorient_wrt(model, hand)]
    t = time.perf_counter()
    for w in wrts:
        compute_table(model, hand, w, grid)
    return (time.perf_counter() - t) / len(wrts)


@figure("precompute_wrt_parallel", "s", repeat=1)
def precompute_wrt_parallel() -> float:
    """Wall seconds per WRT for the same three tables through ``precompute_all`` with the local executor's 2 workers (start-up included)."""  # noqa: E501
    import tempfile

    from manip_plugins.executors.local import LocalExecutor
    from manip_plugins.hands.barrett import BarrettHand
    from manipcli.config import WRTConfig
    from manipcli.objects.model import load_model
    from manipcli.tactile.grid import LOW_UNCERTAINTY, GridSpec
    from manipcli.tactile.precompute import precompute_all
    from manipcli.tactile.wrt import info_wrts, reorient_wrt, sweep_wrt

    hand = BarrettHand()
    model = load_model(REPO / "objects" / "box")
    grid = GridSpec.from_uncertainty(LOW_UNCERTAINTY, (31, 31, 25), model.symmetry_order)
    info = info_wrts(model, hand, WRTConfig(finger_clearance=0.005))[:1]
    wrts = [*info, sweep_wrt(model, hand), reorient_wrt(model, hand)]
    model.sdf()  # built before the clock starts, as in precompute_wrt
    with tempfile.TemporaryDirectory() as out, LocalExecutor(workers=2) as executor:
        t = time.perf_counter()
        precompute_all(model, hand, wrts, grid, out, force=True, executor=executor)
        return (time.perf_counter() - t) / len(wrts)
