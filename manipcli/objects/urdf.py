"""The URDF of an object model: one rigid link named "base"."""

from __future__ import annotations

import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np


def _vec(values) -> str:
    return " ".join(f"{float(v):.9g}" for v in values)


def urdf_text(
    name: str,
    mass: float,
    center_of_mass: np.ndarray,
    inertia: np.ndarray,
    color: tuple[float, float, float, float],
    visual_file: str,
    collision_file: str,
) -> str:
    """URDF of one link: inertial from the mass properties, visual = the watertight mesh,
    collision = the convex parts (an OBJ whose groups pybullet loads as a compound of
    convex shapes). ``center_of_mass`` (3,) and ``inertia`` (3, 3) are in the link frame,
    the object frame; the mesh file names are relative to the URDF.
    """
    robot = ET.Element("robot", name=name)
    link = ET.SubElement(robot, "link", name="base")
    inertial = ET.SubElement(link, "inertial")
    ET.SubElement(inertial, "origin", xyz=_vec(center_of_mass), rpy="0 0 0")
    ET.SubElement(inertial, "mass", value=f"{float(mass):.9g}")
    tensor = np.asarray(inertia, dtype=float)
    ET.SubElement(
        inertial,
        "inertia",
        ixx=f"{tensor[0, 0]:.9g}",
        ixy=f"{tensor[0, 1]:.9g}",
        ixz=f"{tensor[0, 2]:.9g}",
        iyy=f"{tensor[1, 1]:.9g}",
        iyz=f"{tensor[1, 2]:.9g}",
        izz=f"{tensor[2, 2]:.9g}",
    )
    visual = ET.SubElement(link, "visual")
    ET.SubElement(visual, "origin", xyz="0 0 0", rpy="0 0 0")
    geometry = ET.SubElement(visual, "geometry")
    ET.SubElement(geometry, "mesh", filename=visual_file, scale="1 1 1")
    material = ET.SubElement(visual, "material", name=f"{name}_color")
    ET.SubElement(material, "color", rgba=_vec(color))
    collision = ET.SubElement(link, "collision")
    ET.SubElement(collision, "origin", xyz="0 0 0", rpy="0 0 0")
    geometry = ET.SubElement(collision, "geometry")
    ET.SubElement(geometry, "mesh", filename=collision_file, scale="1 1 1")
    ET.indent(robot)
    return '<?xml version="1.0"?>\n' + ET.tostring(robot, encoding="unicode") + "\n"


def write_urdf(path: Path, **kwargs) -> None:
    """Write ``urdf_text(**kwargs)`` to ``path``."""
    Path(path).write_text(urdf_text(**kwargs))
