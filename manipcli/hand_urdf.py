"""URDF text for hands built from primitives, and a cache of the generated files.

The built-in hands (``plugins/hands``) write their URDF from their own dimensions, so
the geometry lives in one place, next to the forward kinematics that must agree with
it; a third-party hand can do the same with these helpers.
"""

from __future__ import annotations

import hashlib
import tempfile
from collections.abc import Sequence
from pathlib import Path

from manipcli.atomic import write_text


def _v(xyz: Sequence[float]) -> str:
    return f"{xyz[0]} {xyz[1]} {xyz[2]}"


def box_inertial(mass: float, size: Sequence[float], xyz: Sequence[float]) -> str:
    """``<inertial>`` of a solid box of ``mass`` (kg) and ``size`` (m) centred at ``xyz``."""
    sx, sy, sz = size
    ixx, iyy, izz = (mass / 12 * (b * b + c * c) for b, c in ((sy, sz), (sx, sz), (sx, sy)))
    return (
        f'<inertial><origin xyz="{_v(xyz)}"/><mass value="{mass}"/>'
        f'<inertia ixx="{ixx:.3e}" ixy="0" ixz="0" iyy="{iyy:.3e}" iyz="0" izz="{izz:.3e}"/>'
        "</inertial>"
    )


def shape(geometry: str, xyz: Sequence[float], rgba: str) -> str:
    """The same ``<geometry>`` as ``<visual>`` (coloured ``rgba``) and ``<collision>``."""
    origin = f'<origin xyz="{_v(xyz)}"/>'
    return (
        f'<visual>{origin}<geometry>{geometry}</geometry><material name="m"><color rgba="{rgba}"/>'
        f"</material></visual><collision>{origin}<geometry>{geometry}</geometry></collision>"
    )


def box_link(name: str, mass: float, size: Sequence[float], xyz: Sequence[float], rgba: str) -> str:
    """A link that is one box of ``size`` centred at ``xyz`` in the link frame."""
    box = f'<box size="{_v(size)}"/>'
    return f'<link name="{name}">{box_inertial(mass, size, xyz)}{shape(box, xyz, rgba)}</link>'


def joint(
    name: str,
    kind: str,
    parent: str,
    child: str,
    xyz: Sequence[float],
    rpy: Sequence[float] = (0.0, 0.0, 0.0),
    *,
    axis: Sequence[float] | None = None,
    lower: float = 0.0,
    upper: float = 0.0,
    velocity: float = 10.0,
) -> str:
    """A ``<joint>``; with an ``axis``, its limits and a little damping."""
    out = (
        f'<joint name="{name}" type="{kind}"><parent link="{parent}"/><child link="{child}"/>'
        f'<origin xyz="{_v(xyz)}" rpy="{_v(rpy)}"/>'
    )
    if axis is not None:
        out += (
            f'<axis xyz="{_v(axis)}"/>'
            f'<limit lower="{lower:.6f}" upper="{upper:.6f}" effort="10" velocity="{velocity:g}"/>'
            '<dynamics damping="0.01" friction="0"/>'
        )
    return out + "</joint>"


def cached_urdf(prefix: str, text: str) -> Path:
    """``text`` written once per content as ``<tmp>/manip-hands/<prefix>-<hash>.urdf``
    (atomically, so parallel workers never read half a file); its path."""
    digest = hashlib.sha256(text.encode()).hexdigest()[:12]
    path = Path(tempfile.gettempdir()) / "manip-hands" / f"{prefix}-{digest}.urdf"
    if not path.exists():
        write_text(path, text)
    return path
