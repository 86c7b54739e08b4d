"""Tactile sensing and guarded execution of world-relative trajectories in pybullet.

Sensor model (the tactile paper, section 4.3). Readings come only from pybullet's
contact points between the hand and other bodies (the object, but also the table or
anything else a real sensor would feel; ``only_body`` restricts them to one body).
A contact point counts when its separation is at most the hand's
``config.contact_distance``. Each contact is mapped to the sensors of the hand link it
lies on (``hand.sensors``, ``SensorSpec``):

- a fingertip F/T sensor feels every contact on its (distal) link and reports the
  contact location (pybullet's point on the touched body, i.e. on the object's
  surface) and the touched body's outward surface normal there (pybullet's
  ``normal_on_b``: from the object into the hand);
- a pad feels a contact inside its rectangle (2 mm tolerance in-plane and off-plane)
  and reports its own centre and surface normal (world frame).

One reading per touched sensor: its contact points are merged (mean location, mean
normal), then noise is added from the ``rng`` argument: position, an isotropic
Gaussian of σ ``*_position_sigma`` per axis; normal, a rotation by a Gaussian rotation
vector tangent to the normal with σ ``*_normal_sigma`` per tangent axis. Every reading
draws the same six numbers whether or not σ is 0, so results are reproducible from the
seed. ``noise=False`` turns the noise off (exact readings).

Guarded execution (section 4.3: "the arm is moved through the specified trajectory
until a contact is felt anywhere on the hand or until the trajectory completes; then
the three fingers are closed, each one terminating when it feels a contact or when it
is fully closed"): ``execute_wrt``. Only proprioception and the sensors enter the
returned ``Observation``; the object's pose is never read. What STOPS a motion is, by
default (``guard="any"``), any contact of the hand or of that finger, sensed by a pad or
not: the paper assumes no actual contact goes unnoticed (the arm's and the finger
motors' torques feel it too), and the observation tables (``manipcli.tactile.precompute``)
stop on any hand–object contact, so the simulator and the tables agree. ``guard=
"sensors"`` stops only on contacts the tactile sensors feel.

The hand must offer the barrett hand's interface (``sensors``, ``joint_names``,
``finger_chains``, ``finger_links``, ``drive``, ``upper``, ``coupling`` and the
sensor-noise settings in its config).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol

import numpy as np
from scipy.spatial.transform import Rotation

from manipcli.extension_points import Hand, HandState
from manipcli.sim.hand_motion import interpolate_poses, move_linear
from manipcli.sim.world import Contact, World
from manipcli.tactile.observation import ContactReading, Observation
from manipcli.transforms import inv, rot_z

_PAD_TOL = 0.002  # m: in-plane and off-plane tolerance of a pad's rectangle
#: what stops a guarded motion: any contact of the hand ("any", the paper's assumption
#: that no actual contact goes unnoticed, section 4.3) or only a contact a sensor feels
GUARDS = ("any", "sensors")


class WRTLike(Protocol):
    """What ``execute_wrt`` needs of a WRT (``manipcli.tactile.wrt.WRT`` has it)."""

    name: str
    waypoints: np.ndarray
    T_world_home: np.ndarray
    preshape: dict[str, float]
    close: bool
    rotate: float

    def world_path(self, T_world_obj_est: np.ndarray) -> np.ndarray: ...


# ---------------------------------------------------------------- sensing


def touched_sensors(
    world: World, hand: Any, state: HandState, *, only_body: int | None = None
) -> dict[str, list[Contact]]:
    """Sensor name → the contact points it feels now (from the last step's contacts).

    Only sensors that feel something appear; contacts between the hand and itself are
    ignored, and so are contacts with bodies other than ``only_body`` if it is given.
    """
    limit = hand.config.contact_distance
    links_by_index = {i: name for name, i in state.data["links"].items()}
    by_link: dict[str, list] = {}
    for spec in hand.sensors:
        by_link.setdefault(spec.link, []).append(spec)
    out: dict[str, list[Contact]] = {}
    poses: dict[int, np.ndarray] = {}
    for c in world.contacts(state.body, only_body):
        if c.body_b == state.body or c.distance > limit:
            continue
        link = links_by_index.get(c.link_a)
        specs = by_link.get(link, ())
        if not specs:
            continue
        if c.link_a not in poses:
            poses[c.link_a] = inv(world.link_pose(state.body, c.link_a))
        T_link_world = poses[c.link_a]
        p = T_link_world[:3, :3] @ c.position_on_a + T_link_world[:3, 3]
        for spec in specs:
            if spec.kind == "pad" and not _on_pad(spec, p):
                continue
            out.setdefault(spec.name, []).append(c)
    return out


def touched_links(
    world: World, hand: Any, state: HandState, *, only_body: int | None = None
) -> set[str]:
    """Names of the hand links touching another body now (any surface, sensed or not)."""
    limit = hand.config.contact_distance
    links_by_index = {i: name for name, i in state.data["links"].items()}
    return {
        links_by_index[c.link_a]
        for c in world.contacts(state.body, only_body)
        if c.body_b != state.body and c.distance <= limit and c.link_a in links_by_index
    }


def _on_pad(spec: Any, p_link: np.ndarray) -> bool:
    """Whether a link-frame point lies on the pad's rectangle (within ``_PAD_TOL``)."""
    n = np.asarray(spec.normal, dtype=float)
    d = p_link - spec.centre
    if abs(float(d @ n)) > _PAD_TOL:
        return False
    # the pad's in-plane axes: the link axis most orthogonal to n first (x for finger pads)
    axes = [a for a in np.eye(3) if abs(a @ n) < 0.5]
    u, v = axes[0], axes[1]
    return bool(
        abs(float(d @ u)) <= spec.size[0] / 2 + _PAD_TOL
        and abs(float(d @ v)) <= spec.size[1] / 2 + _PAD_TOL
    )


def _perturb_direction(n: np.ndarray, sigma: float, rng: np.random.Generator) -> np.ndarray:
    """Unit ``n`` rotated by a Gaussian rotation vector tangent to it (σ rad per axis)."""
    rv = rng.normal(0.0, 1.0, 3) * sigma
    rv -= (rv @ n) * n
    out = Rotation.from_rotvec(rv).apply(n)
    return out / np.linalg.norm(out)


def read_sensors(
    world: World,
    hand: Any,
    state: HandState,
    obj_body: int | None,
    rng: np.random.Generator,
    *,
    noise: bool = True,
    only_object: bool = False,
) -> tuple[ContactReading, ...]:
    """The hand's contact readings now, one per touched sensor, in ``hand.sensors`` order.

    ``obj_body`` is the object's body; contacts with any other body (the table…) are
    sensed too unless ``only_object``. Noise from ``rng`` (see the module docstring).
    """
    felt = touched_sensors(world, hand, state, only_body=obj_body if only_object else None)
    cfg = hand.config
    out = []
    for spec in hand.sensors:
        contacts = felt.get(spec.name)
        if not contacts:
            continue
        if spec.kind == "fingertip":
            position = np.mean([c.position_on_b for c in contacts], axis=0)
            normal = np.sum([c.normal_on_b for c in contacts], axis=0)
            sp, sn = cfg.fingertip_position_sigma, cfg.fingertip_normal_sigma
        else:
            T = world.link_pose(state.body, state.data["links"][spec.link])
            position = T[:3, :3] @ spec.centre + T[:3, 3]
            normal = T[:3, :3] @ spec.normal
            sp, sn = cfg.pad_position_sigma, cfg.pad_normal_sigma
        normal = normal / max(float(np.linalg.norm(normal)), 1e-12)
        dp = rng.normal(0.0, 1.0, 3)
        normal_noisy = _perturb_direction(normal, sn if noise else 0.0, rng)
        out.append(
            ContactReading(
                sensor=spec.name,
                kind=spec.kind,
                position=position + (dp * sp if noise else 0.0),
                normal=normal_noisy,
            )
        )
    return tuple(out)


def _finger_touched(
    world: World, hand: Any, state: HandState, finger: int, guard: str, only_body: int | None = None
) -> bool:
    links = set(hand.finger_links[finger])
    if guard == "any":
        return bool(links & touched_links(world, hand, state, only_body=only_body))
    felt = touched_sensors(world, hand, state, only_body=only_body)
    return any(spec.link in links and spec.name in felt for spec in hand.sensors)


def _check_guard(guard: str) -> None:
    if guard not in GUARDS:
        raise ValueError(f"guard must be one of {GUARDS}, got {guard!r}")


# ---------------------------------------------------------------- fingers


def close_fingers_guarded(
    world: World,
    hand: Any,
    state: HandState,
    *,
    order: Sequence[int] = (0, 1, 2),
    squeeze: float = 0.0,
    stall: float = 0.35,
    max_seconds: float = 6.0,
    guard: str = "any",
    only_body: int | None = None,
) -> list[str]:
    """Close the fingers one by one, each until its first contact or fully closed.

    ``only_body``: only contacts with that body stop a finger (a robot that knows where
    the table is ignores the table); default: any contact.

    Each finger's proximal set-point advances at ``config.guarded_speed`` (the distal
    follows at ``hand.coupling``); when the finger touches something (``guard`` "any":
    anywhere on its links, as the real hand's motor feels it; "sensors": only contacts
    one of its sensors feels) the finger holds its measured position plus ``squeeze``
    rad (0: just hold). A finger lagging its set-point by more than ``stall`` rad is
    blocked (an unnoticed contact) and holds too. Returns per finger in ``order``:
    "contact", "closed" or "blocked".
    """
    _check_guard(guard)
    dt = world.config.timestep
    rate = hand.config.guarded_speed
    reasons = []
    for finger in order:
        ip, idist = 1 + 2 * finger, 2 + 2 * finger
        q_cmd = hand.encoders(world, state).copy()
        s = float(q_cmd[ip])
        top = float(hand.upper[ip])
        reason = "closed"
        for _ in range(world.steps_for(max_seconds)):
            s = min(s + rate * dt, top)
            q_cmd[ip], q_cmd[idist] = s, hand.coupling * s
            hand.drive(world, state, q_cmd, indices=(ip, idist), max_velocity=2 * rate)
            world.step()
            q = hand.encoders(world, state)
            if _finger_touched(world, hand, state, finger, guard, only_body):
                reason = "contact"
                break
            if s - q[ip] > stall:
                reason = "blocked"
                break
            if s >= top and abs(q[ip] - top) < 1e-2:
                break
        if reason != "closed":
            q = hand.encoders(world, state)
            q_cmd[ip] = q[ip] + squeeze
            q_cmd[idist] = q[idist] + hand.coupling * squeeze
            hand.drive(world, state, q_cmd, indices=(ip, idist))
            world.step(world.steps_for(0.02))
        reasons.append(reason)
    return reasons


def _wait(world: World, seconds: float) -> None:
    world.step(world.steps_for(seconds))


# ---------------------------------------------------------------- guarded execution


def guarded_path(
    world: World,
    hand: Hand,
    state: HandState,
    path: np.ndarray,
    *,
    speed: float = 0.1,
    angular_speed: float = 1.0,
    sensed: Callable[[], bool],
    record: list[np.ndarray] | None = None,
) -> tuple[float, bool]:
    """Move the hand's target along ``path`` (m+1, 4, 4) in straight lines, guarded.

    Starts from ``path[0]``; ``sensed()`` runs after every step and a True answer stops
    the motion. Returns ``(u, stopped)``: u the path parameter of the last commanded
    set-point (segment i + fraction t), ``stopped`` whether a contact stopped it.
    """
    k = len(path) - 1
    for i in range(k):
        T_a, T_b = path[i], path[i + 1]
        distance = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
        angle = float(Rotation.from_matrix(T_a[:3, :3].T @ T_b[:3, :3]).magnitude())
        n = world.steps_for(max(distance / speed, angle / angular_speed))
        for j, T in enumerate(interpolate_poses(T_a, T_b, n)):
            hand.move_to(world, state, T)
            world.step()
            if record is not None:
                record.append(T)
            if sensed():
                return i + (j + 1) / n, True
    return float(k), False


def _go_home(world: World, hand: Any, state: HandState, T_home: np.ndarray, preshape) -> None:
    """Open, then put the hand at its home pose in its preshape (the start of every WRT).

    The return to home is not part of any WRT's observation, so it is done by
    teleporting (after opening the fingers, so that nothing held is carried along).
    """
    hand.open(world, state, preshape)
    if float(np.linalg.norm(hand.pose(world, state)[:3, 3] - T_home[:3, 3])) > 1e-3:
        _wait(world, 0.3)
        world.set_body_pose(state.body, T_home)
        q = np.zeros(len(hand.joint_names))
        for k, name in enumerate(hand.joint_names):
            q[k] = float(preshape.get(name, 0.0)) if preshape else 0.0
        joints = state.data["joints"]
        idx = [joints[n] for n in hand.joint_names]
        world.reset_joints(state.body, idx, q)
        if "f2_spread" in joints:
            world.reset_joints(state.body, [joints["f2_spread"]], [q[0]])
    hand.move_to(world, state, T_home)
    _wait(world, 0.05)


def reorient(
    world: World, hand: Any, state: HandState, angle: float, *, lift: float = 0.02
) -> None:
    """Squeeze, lift by ``lift``, turn by ``angle`` about the vertical through the grasp
    point (the hand's +z at ``finger_depth``), lower, open and retreat along -z.

    Whether the object turns with the hand is up to physics (it may slip).
    """
    hand.close(world, state)
    _wait(world, 0.3)
    up = np.eye(4)
    up[2, 3] = lift
    start = hand.pose(world, state)
    move_linear(world, hand, state, up @ start, speed=0.1, settle_steps=world.steps_for(0.1))
    T0 = hand.pose(world, state)
    p = T0[:3, :3] @ np.array([0.0, 0.0, hand.finger_depth]) + T0[:3, 3]
    n = world.steps_for(abs(angle) / 1.0)
    for a in np.linspace(0.0, angle, n + 1)[1:]:
        R = np.eye(4)
        R[:3, :3] = rot_z(a)
        R[:3, 3] = p - rot_z(a) @ p
        hand.move_to(world, state, R @ T0)
        world.step()
    _wait(world, 0.1)
    down = hand.pose(world, state)
    down[2, 3] -= lift
    move_linear(world, hand, state, down, speed=0.1, settle_steps=world.steps_for(0.1))
    hand.open(world, state)
    _wait(world, 0.4)
    T = hand.pose(world, state)
    back = T.copy()
    back[:3, 3] -= 0.08 * T[:3, 2]
    move_linear(world, hand, state, back, speed=0.2)


def execute_wrt(
    world: World,
    hand: Any,
    state: HandState,
    wrt: WRTLike,
    T_world_obj_est: np.ndarray,
    obj_body: int | None,
    rng: np.random.Generator,
    *,
    speed: float = 0.1,
    angular_speed: float = 1.0,
    record_path: bool = False,
    noise: bool = True,
    only_object: bool = False,
    guard: str = "any",
    before_close: Callable[[], None] | None = None,
) -> Observation:
    """Run ``wrt`` for the estimated object pose ``T_world_obj_est`` (4, 4); its observation.

    1. the hand opens to ``wrt.preshape`` at ``wrt.T_world_home`` (teleported there if
       it is elsewhere);
    2. guarded straight-line moves through ``wrt.world_path(T_world_obj_est)`` at
       ``speed`` m/s / ``angular_speed`` rad/s, stopping at the first contact anywhere
       on the hand (``guard`` "any"; "sensors": the first contact a sensor feels;
       ``stop_u`` < k, ``arm_contact`` True) or at the end (``stop_u`` == k); the hand
       then holds where it is and φ is read;
    3. if ``wrt.close``: the fingers close one by one (``close_fingers_guarded``), then
       the sensors are read (noise from ``rng``) and the encoders;
    4. if ``wrt.rotate`` != 0 (reorientation WRTs): squeeze, lift, rotate, lower,
       open, retreat (``reorient``) — after the readings, which come from the grasp.

    ``obj_body`` is only used with ``only_object`` (sense and stop on that body alone);
    the object's pose is never read. Readings always come from the sensors only.
    ``before_close()`` is called when the hand has stopped, before the fingers close (a
    judge's hook: the caller may look at the world there; nothing it does enters the
    observation).
    """
    path = np.asarray(wrt.world_path(np.asarray(T_world_obj_est, dtype=float)), dtype=float)
    _go_home(world, hand, state, path[0], dict(wrt.preshape))
    _wait(world, 0.2)  # fingers reach the preshape before the hand moves

    only = obj_body if only_object else None

    _check_guard(guard)

    def sensed() -> bool:
        if guard == "any":
            return bool(touched_links(world, hand, state, only_body=only))
        return bool(touched_sensors(world, hand, state, only_body=only))

    record: list[np.ndarray] | None = [path[0]] if record_path else None
    stop_u, stopped = guarded_path(
        world,
        hand,
        state,
        path,
        speed=speed,
        angular_speed=angular_speed,
        sensed=sensed,
        record=record,
    )
    if stopped:
        hand.move_to(world, state, hand.pose(world, state))  # hold where the contact was felt
    _wait(world, 0.05)
    T_world_hand = hand.pose(world, state)
    if before_close is not None:
        before_close()
    if wrt.close:
        close_fingers_guarded(world, hand, state, guard=guard, only_body=only)
    contacts = read_sensors(world, hand, state, obj_body, rng, noise=noise, only_object=only_object)
    joints = hand.encoders(world, state)
    if wrt.close and float(wrt.rotate) != 0.0:
        reorient(world, hand, state, float(wrt.rotate))
    return Observation(
        wrt=wrt.name,
        T_world_obj_est=np.asarray(T_world_obj_est, dtype=float).copy(),
        stop_u=float(stop_u),
        arm_contact=bool(stopped),
        T_world_hand=T_world_hand,
        joints=np.asarray(joints, dtype=float),
        contacts=contacts,
        swept_path=None if record is None else np.array(record),
    )
