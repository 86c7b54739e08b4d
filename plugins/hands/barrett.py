"""The ``barrett`` hand: a floating Barrett BH8-280 built from primitives, with tactile sensors.

Geometry (hand frame per manip's convention: origin at the palm face centre, +z the
approach direction out of the palm; the URDF is generated from the constants below
by ``urdf_text`` and written once per content into a cache folder):

- palm: a cylinder Ø 9 cm, 6 cm tall, spanning z in [-0.06, 0];
- three fingers. F1 and F2 sit side by side on the +y side of the palm, each on its
  own vertical spread axis at (±0.025, +0.025, 0); ONE spread coordinate (0..π) turns
  F1 by -spread and F2 by +spread about the palm normal. F3 is fixed at (0, -0.025, 0)
  opposite them. At spread 0, F1 and F2 close along -y towards F3 (which closes along
  +y): the fingers close along ±y as manip's ``Hand`` convention says. At spread π/2
  F1 and F2 face each other along x.
- each finger: its flexion (knuckle) axis 2.5 cm outwards of its spread axis, a
  proximal link 7 cm long and a distal link 5.5 cm long (2 cm wide, 1.6 / 1.4 cm
  thick). Flexion is coupled as in the real hand: the distal joint follows the
  proximal at ``COUPLING`` = 1/3; proximal range 0..140°, distal 0..46.7°. At 0 the
  finger is straight along +z. Positive flexion bends the finger towards the palm
  centre; the link's local +y is its inner (gripping) side.

Joint vector (``joint_names``, also ``finger_joints`` and what ``encoders`` returns):
``spread, f1_prox, f1_dist, f2_prox, f2_dist, f3_prox, f3_dist``. In pybullet F2's
spread joint is a second joint ``f2_spread`` driven to the same value.

Sensors (``sensors``, ``manipcli.tactile.observation.SensorSpec``): a 6-axis F/T
sensor in each fingertip (it feels every contact on the distal link and reports its
location and normal), and binary contact pads on the palm face and on the inner
surfaces of each proximal and distal link (rectangles as wide as the link, 5 mm short of
each end, as the real pads do not wrap the link ends). Contacts elsewhere (the outer and side
faces of the proximal links, the palm's side and back) are not sensed.

Drive. Like ``parallel-jaw``: a dynamic body held by a fixed constraint (at most
``drive_force`` N) whose target ``move_to`` changes; targets outside the configured
workspace box are executed but flagged (``state.data["outside_workspace"]``; use
``reachable`` to decide feasibility first). ``close()`` commands every finger closed
at once with ``grasp_torque`` and returns (the ``Hand`` contract; physics stops a finger
on contact); the paper's guarded one-by-one closing (F1, F2, F3, each stopping at its
first contact, then holding its position) steps the world and lives in
``manipcli.sim.tactile.close_fingers_guarded``, at the slower ``guarded_speed``.
"""

from __future__ import annotations

import hashlib
from pathlib import Path
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, Field

from manipcli.extension_points import Hand, HandState
from manipcli.hand_urdf import box_inertial, box_link, cached_urdf, joint, shape
from manipcli.tactile.observation import SensorSpec
from manipcli.transforms import rot_x, rot_z

# ---------------------------------------------------------------- geometry (m, rad)

PALM_RADIUS = 0.045
PALM_HEIGHT = 0.06
#: spread-axis positions (x, y) in the hand frame, and the base yaw of each finger
SPREAD_AXES = ((0.025, 0.025), (-0.025, 0.025), (0.0, -0.025))
BASE_YAW = (np.pi, np.pi, 0.0)
#: sign with which the spread coordinate turns each finger about +z (F3 is fixed)
SPREAD_SIGN = (-1.0, 1.0, 0.0)
KNUCKLE_OFFSET = 0.025  # knuckle axis outwards of the spread axis (finger-local -y)
PROX_LENGTH = 0.07
DIST_LENGTH = 0.055
FINGER_WIDTH = 0.02
PROX_THICKNESS = 0.016
DIST_THICKNESS = 0.014
PROX_MAX = np.deg2rad(140.0)
COUPLING = 1.0 / 3.0  # distal angle = COUPLING * proximal angle
DIST_MAX = COUPLING * PROX_MAX
SPREAD_MAX = np.pi

FINGERS = ("f1", "f2", "f3")
JOINT_NAMES = ("spread", "f1_prox", "f1_dist", "f2_prox", "f2_dist", "f3_prox", "f3_dist")
_LOWER = np.zeros(len(JOINT_NAMES))
_UPPER = np.array([SPREAD_MAX, PROX_MAX, DIST_MAX, PROX_MAX, DIST_MAX, PROX_MAX, DIST_MAX])

_PALM_MASS, _BASE_MASS, _PROX_MASS, _DIST_MASS = 0.9, 0.02, 0.08, 0.05


def _sensors() -> tuple[SensorSpec, ...]:
    y = np.array([0.0, 1.0, 0.0])
    out = [
        SensorSpec(
            "palm_pad",
            "pad",
            "palm",
            np.zeros(3),
            np.array([0.0, 0.0, 1.0]),
            np.array([2 * PALM_RADIUS, 2 * PALM_RADIUS]),  # the whole palm face
        )
    ]
    for f in FINGERS:
        out += [
            SensorSpec(
                f"{f}_prox_pad",
                "pad",
                f"{f}_proximal",
                np.array([0.0, PROX_THICKNESS / 2, PROX_LENGTH / 2]),
                y,
                np.array([FINGER_WIDTH, PROX_LENGTH - 0.01]),
            ),
            SensorSpec(
                f"{f}_dist_pad",
                "pad",
                f"{f}_distal",
                np.array([0.0, DIST_THICKNESS / 2, DIST_LENGTH / 2]),
                y,
                np.array([FINGER_WIDTH, DIST_LENGTH - 0.01]),
            ),
            SensorSpec(
                f"{f}_tip",
                "fingertip",
                f"{f}_distal",
                np.array([0.0, DIST_THICKNESS / 2, DIST_LENGTH / 2]),
                y,
                np.array([FINGER_WIDTH, DIST_LENGTH]),
            ),
        ]
    return tuple(out)


def _T(R: np.ndarray | None = None, p=(0.0, 0.0, 0.0)) -> np.ndarray:
    T = np.eye(4)
    if R is not None:
        T[:3, :3] = R
    T[:3, 3] = p
    return T


# ---------------------------------------------------------------- URDF from primitives


_LIGHT = "0.8 0.8 0.8 1"


def urdf_text() -> str:
    """The hand's URDF (generated from the constants of this module)."""
    h = PALM_HEIGHT
    size = (2 * PALM_RADIUS, 2 * PALM_RADIUS, h)
    palm = (
        f'<link name="palm">{box_inertial(_PALM_MASS, size, (0, 0, -h / 2))}'
        + shape(f'<cylinder radius="{PALM_RADIUS}" length="{h}"/>', (0, 0, -h / 2), "0.3 0.3 0.3 1")
        + "</link>"
    )
    parts = ['<?xml version="1.0"?><robot name="barrett">', palm]
    for i, f in enumerate(FINGERS):
        base = f"{f}_base"
        parts.append(
            f'<link name="{base}">{box_inertial(_BASE_MASS, (0.01, 0.01, 0.01), (0, 0, 0))}</link>'
        )
        x, y = SPREAD_AXES[i]
        rpy = (0.0, 0.0, BASE_YAW[i])
        if SPREAD_SIGN[i] == 0.0:
            parts.append(joint(f"{f}_base", "fixed", "palm", base, (x, y, 0.0), rpy))
        else:
            name = "spread" if f == "f1" else f"{f}_spread"
            axis = (0.0, 0.0, SPREAD_SIGN[i])
            parts.append(
                joint(name, "revolute", "palm", base, (x, y, 0.0), rpy, axis=axis, upper=SPREAD_MAX)
            )
        prox_size = (FINGER_WIDTH, PROX_THICKNESS, PROX_LENGTH)
        dist_size = (FINGER_WIDTH, DIST_THICKNESS, DIST_LENGTH)
        parts.append(
            box_link(
                f"{f}_proximal", _PROX_MASS, prox_size, (0, 0, PROX_LENGTH / 2), "0.8 0.8 0.8 1"
            )
        )
        parts.append(
            box_link(f"{f}_distal", _DIST_MASS, dist_size, (0, 0, DIST_LENGTH / 2), "0.6 0.6 0.7 1")
        )
        parts.append(
            joint(
                f"{f}_prox",
                "revolute",
                base,
                f"{f}_proximal",
                (0.0, -KNUCKLE_OFFSET, 0.0),
                axis=(-1.0, 0.0, 0.0),
                upper=PROX_MAX,
            )
        )
        parts.append(
            joint(
                f"{f}_dist",
                "revolute",
                f"{f}_proximal",
                f"{f}_distal",
                (0.0, 0.0, PROX_LENGTH),
                axis=(-1.0, 0.0, 0.0),
                upper=DIST_MAX,
            )
        )
    parts.append("</robot>")
    return "".join(parts)


def urdf_path() -> Path:
    """The generated URDF, written atomically once per content into the temp folder."""
    return cached_urdf("barrett", urdf_text())


# ---------------------------------------------------------------- config


class BarrettConfig(BaseModel):
    """Settings of the barrett hand (config section ``plugins.hands.barrett``)."""

    model_config = ConfigDict(extra="forbid")

    grasp_torque: float = Field(
        1.5, gt=0, description="Largest torque of each finger joint's motor (N m)."
    )
    spread_torque: float = Field(3.0, gt=0, description="Largest torque of the spread motor (N m).")
    finger_speed: float = Field(
        2.0, gt=0, description="Proximal joint speed when closing or opening (rad/s)."
    )
    guarded_speed: float = Field(
        0.6,
        gt=0,
        description="Proximal joint speed of the guarded one-by-one closing (rad/s); slow "
        "enough that a finger stops at first touch instead of shoving a light object.",
    )
    drive_force: float = Field(
        400.0, gt=0, description="Largest force of the kinematic drive holding the hand's pose (N)."
    )
    workspace_min: tuple[float, float, float] = Field(
        (-0.2, -0.6, 0.0), description="Lower corner of the reachable box of the hand origin (m)."
    )
    workspace_max: tuple[float, float, float] = Field(
        (0.9, 0.6, 0.8), description="Upper corner of the reachable box of the hand origin (m)."
    )
    fingertip_position_sigma: float = Field(
        0.005, ge=0, description="Fingertip contact location noise, per axis (m)."
    )
    fingertip_normal_sigma: float = Field(
        float(np.deg2rad(30.0)), ge=0, description="Fingertip contact normal noise (rad)."
    )
    pad_position_sigma: float = Field(
        0.01, ge=0, description="Pad contact location noise around the pad centre, per axis (m)."
    )
    pad_normal_sigma: float = Field(
        float(np.deg2rad(90.0)), ge=0, description="Pad contact normal noise (rad)."
    )
    contact_distance: float = Field(
        0.001, ge=0, description="pybullet contact points closer than this count as touching (m)."
    )


# ---------------------------------------------------------------- the hand


class BarrettHand(Hand):
    """Barrett BH8-280: three fingers (two on a spread joint), tactile sensors, floating base."""

    name: ClassVar[str] = "barrett"
    Config: ClassVar[type[BaseModel]] = BarrettConfig
    joint_names: ClassVar[tuple[str, ...]] = JOINT_NAMES
    finger_joints: ClassVar[tuple[str, ...]] = JOINT_NAMES
    finger_chains: ClassVar[tuple[tuple[str, ...], ...]] = tuple(
        (f"{f}_prox", f"{f}_dist") for f in FINGERS
    )
    #: finger link names per finger (proximal, distal), parallel to ``finger_chains``
    finger_links: ClassVar[tuple[tuple[str, ...], ...]] = tuple(
        (f"{f}_proximal", f"{f}_distal") for f in FINGERS
    )
    #: gap between F3's and F1/F2's inner faces with straight fingers at spread 0
    max_opening: ClassVar[float] = 2 * (SPREAD_AXES[0][1] + KNUCKLE_OFFSET - PROX_THICKNESS / 2)
    #: the middle of the distal links, where a grasp centres the object
    finger_depth: ClassVar[float] = PROX_LENGTH + DIST_LENGTH / 2
    sensors: ClassVar[tuple[SensorSpec, ...]] = _sensors()
    lower: ClassVar[np.ndarray] = _LOWER
    upper: ClassVar[np.ndarray] = _UPPER
    coupling: ClassVar[float] = COUPLING

    # ------------------------------------------------------------ pure geometry

    def forward_kinematics(self, q: np.ndarray) -> dict[str, np.ndarray]:
        """(4, 4) ``T_hand_link`` per link for the joint vector ``q`` (7,) (``joint_names``).

        Links: ``palm`` and, per finger, ``fN_base``, ``fN_proximal``, ``fN_distal``.
        """
        q = np.asarray(q, dtype=float).reshape(len(JOINT_NAMES))
        out = {"palm": np.eye(4)}
        for i, f in enumerate(FINGERS):
            x, y = SPREAD_AXES[i]
            T_base = _T(rot_z(BASE_YAW[i] + SPREAD_SIGN[i] * q[0]), (x, y, 0.0))
            T_prox = T_base @ _T(rot_x(-q[1 + 2 * i]), (0.0, -KNUCKLE_OFFSET, 0.0))
            T_dist = T_prox @ _T(rot_x(-q[2 + 2 * i]), (0.0, 0.0, PROX_LENGTH))
            out[f"{f}_base"] = T_base
            out[f"{f}_proximal"] = T_prox
            out[f"{f}_distal"] = T_dist
        return out

    def link_shapes(self) -> dict[str, list[tuple[str, np.ndarray, np.ndarray]]]:
        """Collision primitives per link, in the link frame (links without geometry omitted).

        ``("box", size (3,), T_link_shape)`` (box centred at the shape frame) or
        ``("cylinder", (radius, height), T_link_shape)`` (axis = the shape frame's z).
        """
        out: dict[str, list[tuple[str, np.ndarray, np.ndarray]]] = {
            "palm": [
                ("cylinder", np.array([PALM_RADIUS, PALM_HEIGHT]), _T(p=(0, 0, -PALM_HEIGHT / 2)))
            ]
        }
        for f in FINGERS:
            out[f"{f}_proximal"] = [
                (
                    "box",
                    np.array([FINGER_WIDTH, PROX_THICKNESS, PROX_LENGTH]),
                    _T(p=(0, 0, PROX_LENGTH / 2)),
                )
            ]
            out[f"{f}_distal"] = [
                (
                    "box",
                    np.array([FINGER_WIDTH, DIST_THICKNESS, DIST_LENGTH]),
                    _T(p=(0, 0, DIST_LENGTH / 2)),
                )
            ]
        return out

    def surface_points(self, spacing: float) -> dict[str, np.ndarray]:
        """(m, 3) points on each link's surface (link frame), about ``spacing`` m apart."""
        out = {}
        for link, shapes in self.link_shapes().items():
            pts = []
            for kind, dims, T in shapes:
                local = (
                    _box_surface(dims, spacing) if kind == "box" else _cyl_surface(dims, spacing)
                )
                pts.append(local @ T[:3, :3].T + T[:3, 3])
            out[link] = np.vstack(pts)
        return out

    def closing_path(self, finger: int, n: int, q_open: np.ndarray | None = None) -> np.ndarray:
        """(n, 7) joint vectors closing finger ``finger`` (0, 1, 2) from open to fully closed.

        The other joints stay at ``q_open`` (default all zero); the finger's proximal
        joint goes linearly from its ``q_open`` value to 140°, the distal follows at
        ``COUPLING``.
        """
        if finger not in (0, 1, 2):
            raise ValueError(f"finger must be 0, 1 or 2, got {finger}")
        q0 = np.zeros(len(JOINT_NAMES)) if q_open is None else np.asarray(q_open, dtype=float)
        out = np.tile(q0, (int(n), 1))
        prox = np.linspace(q0[1 + 2 * finger], PROX_MAX, int(n))
        out[:, 1 + 2 * finger] = prox
        out[:, 2 + 2 * finger] = COUPLING * prox
        return out

    def reachable(self, T_world_hand: np.ndarray) -> bool:
        """Whether the hand origin of ``T_world_hand`` (4, 4) lies in the workspace box."""
        p = np.asarray(T_world_hand, dtype=float)[:3, 3]
        lo = np.asarray(self.config.workspace_min)
        hi = np.asarray(self.config.workspace_max)
        return bool(np.all(p >= lo) and np.all(p <= hi))

    def sensor(self, name: str) -> SensorSpec:
        for s in self.sensors:
            if s.name == name:
                return s
        raise KeyError(f"barrett has no sensor {name!r}")

    # ------------------------------------------------------------ simulation

    def spawn(self, world: Any, T_world_hand: np.ndarray) -> HandState:
        body = world.load_urdf(urdf_path(), T_world_hand)
        joints = {j.name: j.index for j in world.joints(body)}
        links = {j.link_name: j.index for j in world.joints(body)}
        links["palm"] = -1
        world.set_friction(body, world.config.lateral_friction, links=world.link_indices(body))
        movable = [joints[n] for n in (*JOINT_NAMES, "f2_spread")]
        world.reset_joints(body, movable, [0.0] * len(movable))
        cid = world.add_fixed_constraint(body, T_world_hand, self.config.drive_force)
        state = HandState(
            body=body,
            data={
                "joints": joints,
                "links": links,
                "constraint": cid,
                "outside_workspace": not self.reachable(T_world_hand),
                "target": np.asarray(T_world_hand, dtype=float).copy(),
            },
        )
        self.open(world, state)
        return state

    def move_to(self, world: Any, state: HandState, T_world_hand: np.ndarray) -> None:
        if not self.reachable(T_world_hand):
            state.data["outside_workspace"] = True  # executed, but flagged (floating hand)
        state.data["target"] = np.asarray(T_world_hand, dtype=float).copy()
        world.move_constraint(state.data["constraint"], T_world_hand, self.config.drive_force)

    def drive(
        self,
        world: Any,
        state: HandState,
        q: np.ndarray,
        *,
        indices: tuple[int, ...] | None = None,
        max_velocity: float | None = None,
    ) -> None:
        """Position-control the joints ``indices`` (into ``joint_names``; all by default)
        towards ``q`` (7,), flexion with ``grasp_torque``, spread with ``spread_torque``.

        ``max_velocity`` (rad/s) caps proximal and spread joints; distal joints get
        ``COUPLING`` times it, so an unobstructed finger keeps its coupling.
        """
        q = np.clip(np.asarray(q, dtype=float), _LOWER, _UPPER)
        idx = range(len(JOINT_NAMES)) if indices is None else indices
        joints = state.data["joints"]
        for k in idx:
            name = JOINT_NAMES[k]
            torque = self.config.spread_torque if k == 0 else self.config.grasp_torque
            vel = None
            if max_velocity is not None:
                vel = max_velocity * (COUPLING if name.endswith("_dist") else 1.0)
            targets = [joints[name]] + ([joints["f2_spread"]] if k == 0 else [])
            world.drive_joints(
                state.body, targets, [q[k]] * len(targets), max_force=torque, max_velocity=vel
            )

    def open(self, world: Any, state: HandState, preshape: dict[str, float] | None = None) -> None:
        q = np.zeros(len(JOINT_NAMES))
        for k, name in enumerate(JOINT_NAMES):
            if preshape and name in preshape:
                q[k] = float(preshape[name])
        self.drive(world, state, q, max_velocity=self.config.finger_speed)

    def close(self, world: Any, state: HandState) -> None:
        q = _UPPER.copy()
        q[0] = self.encoders(world, state)[0]  # the spread stays where it is
        self.drive(world, state, q, max_velocity=self.config.finger_speed)

    def encoders(self, world: Any, state: HandState) -> np.ndarray:
        """(7,) float joint positions (rad) in ``joint_names`` order."""
        joints = state.data["joints"]
        return world.joint_positions(state.body, [joints[n] for n in JOINT_NAMES])

    def describe(self) -> dict[str, Any]:
        out = super().describe()
        out.update(self.config.model_dump(mode="json"))
        out["sensors"] = [s.name for s in self.sensors]
        out["urdf_sha256"] = hashlib.sha256(urdf_text().encode()).hexdigest()
        return out


# ---------------------------------------------------------------- surface sampling


def _axis_samples(length: float, spacing: float) -> np.ndarray:
    n = max(2, int(np.ceil(length / spacing)) + 1)
    return np.linspace(-length / 2, length / 2, n)


def _box_surface(size: np.ndarray, spacing: float) -> np.ndarray:
    """(m, 3) points on the surface of a box of ``size`` (3,) centred at the origin."""
    pts = []
    for axis in range(3):
        a, b = [i for i in range(3) if i != axis]
        ua, ub = _axis_samples(size[a], spacing), _axis_samples(size[b], spacing)
        ga, gb = np.meshgrid(ua, ub, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((ga.size, 3))
            p[:, a], p[:, b], p[:, axis] = ga.ravel(), gb.ravel(), sign * size[axis] / 2
            pts.append(p)
    return np.unique(np.round(np.vstack(pts), 12), axis=0)


def _cyl_surface(dims: np.ndarray, spacing: float) -> np.ndarray:
    """(m, 3) points on a cylinder of (radius, height) along z, centred at the origin."""
    r, h = float(dims[0]), float(dims[1])
    n_around = max(8, int(np.ceil(2 * np.pi * r / spacing)))
    ang = np.linspace(0, 2 * np.pi, n_around, endpoint=False)
    zs = _axis_samples(h, spacing)
    side = np.array([(r * np.cos(a), r * np.sin(a), z) for z in zs for a in ang])
    caps = []
    for rr in np.arange(0.0, r, spacing):
        k = max(1, int(np.ceil(2 * np.pi * rr / spacing)))
        for a in np.linspace(0, 2 * np.pi, k, endpoint=False):
            caps += [
                (rr * np.cos(a), rr * np.sin(a), -h / 2),
                (rr * np.cos(a), rr * np.sin(a), h / 2),
            ]
    return np.vstack([side, np.array(caps)])
