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

Free-space skips (``skip=True``, the default of ``execute_wrt``). Most of a WRT's time is
the hand travelling through empty space at 0.1 m/s and fingers swinging towards the
object; stepping the physics 240 times a second there only integrates a hand that
follows its set-point while nothing else moves. So while (a) the hand follows its
set-point in steady state (its velocity is the commanded one; the closing finger's joint
speeds are the commanded ones; everything else on the hand is still), (b) every other
body is still (``World.at_rest``), and (c) the moving part stays clear of every
other body by more than ``SKIP_MARGIN`` over the whole skip (a bound of how far any of
its points can move, against ``World.clearance``), the set-points are passed without
stepping: the moving part is put where steady tracking takes it (its lag behind the
set-point and its velocities kept), the clock advances by the skipped steps
(``World.elapse``) and the next set-point runs in the physics again, which re-checks
contacts. At most ``SKIP_MAX`` set-points go at once, the last ``SKIP_TAIL`` set-points of
a straight segment and of a finger's travel always run in the physics, and within
``SKIP_MARGIN`` of anything (the object, the table) every step is simulated, so guarded
moves stop at the first sensed contact exactly as without skips (``tests/
test_sim_tactile.py`` compares both on the same offsets). The hand's links do not collide
with each other (pybullet's default), so a finger's clearance is to other bodies only.

The hand must offer the barrett hand's interface (``sensors``, ``joint_names``,
``finger_chains``, ``finger_links``, ``drive``, ``upper``, ``coupling`` and the
sensor-noise settings in its config).
"""

from __future__ import annotations

import itertools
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
SKIP_MARGIN = 0.005  # m: within this of any other body every step is simulated
SKIP_MAX = 120  # set-points passed at most in one skip (0.5 s at 240 Hz)
SKIP_TAIL = 8  # set-points at the end of a segment or a finger's travel always simulated
SKIP_RETRY = 4  # steps simulated before trying again when a skip was not possible
_TRACK_LINEAR = 1e-3  # m/s: "follows its set-point" and "still" tolerances
_TRACK_ANGULAR = 1e-2  # rad/s
_STILL_STEPS = 4  # steps everything must have been still before a wait ends early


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
    world: World,
    hand: Any,
    state: HandState,
    *,
    only_body: int | None = None,
    links: set[str] | None = None,
) -> dict[str, list[Contact]]:
    """Sensor name → the contact points it feels now (from the last step's contacts).

    Only sensors that feel something appear; contacts between the hand and itself are
    ignored, and so are contacts with bodies other than ``only_body`` if it is given, and
    sensors on links other than ``links`` if it is given.
    """
    limit = hand.config.contact_distance
    links_by_index = {i: name for name, i in state.data["links"].items()}
    by_link: dict[str, list] = {}
    for spec in hand.sensors:
        if links is None or spec.link in links:
            by_link.setdefault(spec.link, []).append(spec)
    out: dict[str, list[Contact]] = {}
    touching = {
        i
        for i in world.touching_links(state.body, only_body, limit)
        if links_by_index.get(i) in by_link
    }
    if not touching:
        return out  # nothing on a sensor's link (the common case: no points to build)
    poses: dict[int, np.ndarray] = {}
    for c in world.contacts(state.body, only_body):
        if c.link_a not in touching or c.body_b == state.body or c.distance > limit:
            continue
        specs = by_link[links_by_index[c.link_a]]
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
    links_by_index = {i: name for name, i in state.data["links"].items()}
    touching = world.touching_links(state.body, only_body, hand.config.contact_distance)
    return {links_by_index[i] for i in touching if i in links_by_index}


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
        half_axes = None
        if spec.kind == "fingertip":
            position = np.mean([c.position_on_b for c in contacts], axis=0)
            normal = np.sum([c.normal_on_b for c in contacts], axis=0)
            sp, sn = cfg.fingertip_position_sigma, cfg.fingertip_normal_sigma
        else:
            T = world.link_pose(state.body, state.data["links"][spec.link])
            position = T[:3, :3] @ spec.centre + T[:3, 3]
            normal = T[:3, :3] @ spec.normal
            half_axes = spec.half_axes() @ T[:3, :3].T  # the hand's own kinematics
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
                half_axes=half_axes,
            )
        )
    return tuple(out)


def _finger_touched(
    world: World, hand: Any, state: HandState, finger: int, guard: str, only_body: int | None = None
) -> bool:
    links = set(hand.finger_links[finger])
    if guard == "any":
        return bool(links & touched_links(world, hand, state, only_body=only_body))
    return bool(touched_sensors(world, hand, state, only_body=only_body, links=links))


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
    skip: bool = False,
) -> list[str]:
    """Close the fingers one by one, each until its first contact or fully closed.

    ``only_body``: only contacts with that body stop a finger (a robot that knows where
    the table is ignores the table); default: any contact. ``skip``: a finger swinging
    freely passes set-points without stepping (the module docstring's free-space skips).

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
        budget, used = world.steps_for(max_seconds), 0
        links = [state.data["links"][name] for name in hand.finger_links[finger]]
        joints = [state.data["joints"][hand.joint_names[i]] for i in (ip, idist)]
        reach = _reach(world, state.body, links[0], links) if skip else 0.0
        next_try = 1
        while used < budget:
            if skip and used >= next_try:
                room = min(budget - used - 1, int((top - s) / (rate * dt)) - SKIP_TAIL)
                m = _skip_finger(world, hand, state, joints, links, room, rate * dt, reach)
                next_try = used + m + (1 if m else SKIP_RETRY)
                if m:
                    s += m * rate * dt
                    q_cmd[ip], q_cmd[idist] = s, hand.coupling * s
                    hand.drive(world, state, q_cmd, indices=(ip, idist), max_velocity=2 * rate)
                    used += m
            used += 1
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


def _wait(world: World, seconds: float, skip: bool = False) -> None:
    """Let ``seconds`` pass with the set-points held; ``skip``: once everything (the hand
    included) has been still for ``_STILL_STEPS`` steps, the rest passes without stepping
    (a still world whose set-points do not change stays as it is)."""
    n = world.steps_for(seconds)
    if not skip:
        world.step(n)
        return
    still = 0
    for i in range(n):
        world.step()
        still = still + 1 if world.at_rest(None, _TRACK_LINEAR, _TRACK_ANGULAR) else 0
        if still >= _STILL_STEPS:
            world.elapse(n - i - 1)
            return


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
    skip: bool = False,
) -> tuple[float, bool]:
    """Move the hand's target along ``path`` (m+1, 4, 4) in straight lines, guarded.

    Starts from ``path[0]``; ``sensed()`` runs after every simulated step and a True
    answer stops the motion. ``skip``: pass set-points in free space without stepping
    (the module docstring's free-space skips). Returns ``(u, stopped)``: u the path
    parameter of the last commanded set-point (segment i + fraction t), ``stopped``
    whether a contact stopped it.
    """
    k = len(path) - 1
    dt = world.config.timestep
    reach = _reach(world, state.body, -1) if skip else 0.0
    for i in range(k):
        T_a, T_b = path[i], path[i + 1]
        distance = float(np.linalg.norm(T_b[:3, 3] - T_a[:3, 3]))
        rotvec = Rotation.from_matrix(T_a[:3, :3].T @ T_b[:3, :3]).as_rotvec()
        angle = float(np.linalg.norm(rotvec))
        n = world.steps_for(max(distance / speed, angle / angular_speed))
        poses = interpolate_poses(T_a, T_b, n)
        # the set-point's constant twist (world frame) and how far any hand point moves
        # per set-point: |Δp| + reach·|Δθ|
        twist = ((T_b[:3, 3] - T_a[:3, 3]) / (n * dt), T_a[:3, :3] @ rotvec / (n * dt))
        per_step = (distance + reach * angle) / n
        j, next_try = 0, 1
        while j < n:
            if skip and j >= next_try:
                m = _skip_hand(world, hand, state, poses, j, n - SKIP_TAIL - j, per_step, twist)
                if record is not None:
                    record.extend(poses[j : j + m])
                j += m
                next_try = j + (1 if m else SKIP_RETRY)
            hand.move_to(world, state, poses[j])
            world.step()
            if record is not None:
                record.append(poses[j])
            j += 1
            if sensed():
                return i + j / n, True
    return float(k), False


def _reach(world: World, body: int, link: int, links: Sequence[int] | None = None) -> float:
    """Largest distance from ``link``'s frame origin to a corner of the bounds of
    ``links`` of ``body`` (default: every link): a bound of how far those links reach."""
    origin = world.link_pose(body, link)[:3, 3]
    corners = []
    for i in world.link_indices(body) if links is None else links:
        lo, hi = world.aabb(body, i)
        corners.extend(itertools.product(*zip(lo, hi, strict=True)))
    return float(np.max(np.linalg.norm(np.asarray(corners) - origin, axis=1)))


def _hand_still(world: World, state: HandState, except_joints: Sequence[int] = ()) -> bool:
    """Whether every joint of the hand but ``except_joints`` is still."""
    joints = [j for j in state.data["joints"].values() if j not in except_joints]
    speeds = world.joint_velocities(state.body, joints)
    return bool(np.all(np.abs(speeds) <= _TRACK_ANGULAR))


def _skip_hand(
    world: World,
    hand: Any,
    state: HandState,
    poses: np.ndarray,
    j: int,
    room: int,
    per_step: float,
    twist: tuple[np.ndarray, np.ndarray],
) -> int:
    """Pass set-points ``poses[j:j+m]`` of a straight segment without stepping, if the
    hand moves freely (the module docstring's conditions); m (0: nothing skipped).

    ``room``: set-points that may be skipped; ``per_step``: how far any hand point moves
    per set-point at most; ``twist``: the set-point's (linear, angular) world velocity.
    """
    m = min(room, SKIP_MAX)
    if m < 2 or per_step <= 0.0:
        return 0
    lin, ang = world.body_velocity(state.body)
    p_com = world.body_com(state.body)
    T_body = world.body_pose(state.body)
    r = p_com - T_body[:3, 3]
    v, w = twist
    if (
        float(np.linalg.norm(ang - w)) > _TRACK_ANGULAR
        or float(np.linalg.norm(lin - v - np.cross(w, r))) > _TRACK_LINEAR
        or not _hand_still(world, state)
    ):
        return 0
    d = world.clearance(state.body, m * per_step + SKIP_MARGIN)
    m = min(m, int((d - SKIP_MARGIN) / per_step))
    if m < 2 or not world.at_rest(state.body, _TRACK_LINEAR, _TRACK_ANGULAR):
        return 0
    # steady tracking: the hand is where the set-point was a fixed time ago, so it moves
    # as the set-point does (translation in the world, rotation about its own origin)
    T_prev, T_new = poses[j - 1], poses[j + m - 1]
    dR = T_new[:3, :3] @ T_prev[:3, :3].T
    moved = T_body.copy()
    moved[:3, :3] = dR @ T_body[:3, :3]
    moved[:3, 3] = T_body[:3, 3] + T_new[:3, 3] - T_prev[:3, 3]
    world.set_body_pose(state.body, moved, zero_velocity=False)
    world.set_body_velocity(state.body, v + np.cross(w, dR @ r), ang)
    hand.move_to(world, state, T_new)
    world.elapse(m)
    return m


def _skip_finger(
    world: World,
    hand: Any,
    state: HandState,
    joints: Sequence[int],
    links: Sequence[int],
    room: int,
    dq: float,
    reach: float,
) -> int:
    """Pass m set-points of a closing finger without stepping, if it swings freely (the
    module docstring's conditions); m (0: nothing skipped).

    ``joints``: its (proximal, distal) joint indices, whose set-points advance by ``dq``
    and ``coupling``·``dq`` per step; ``links``: its link indices; ``reach``: how far
    they reach from the proximal link's origin. A point moves at most
    dq·(1 + 2·coupling)·reach per step: the proximal turn about an axis through that
    origin, the distal turn about one at most ``reach`` from it.
    """
    m = min(room, SKIP_MAX)
    c = float(hand.coupling)
    per_step = dq * (1.0 + 2.0 * c) * reach
    if m < 2 or per_step <= 0.0:
        return 0
    rate = dq / world.config.timestep
    speeds = world.joint_velocities(state.body, joints)
    lin, ang = world.body_velocity(state.body)
    if (
        abs(speeds[0] - rate) > _TRACK_ANGULAR
        or abs(speeds[1] - c * rate) > _TRACK_ANGULAR
        or float(np.linalg.norm(lin)) > _TRACK_LINEAR
        or float(np.linalg.norm(ang)) > _TRACK_ANGULAR
        or not _hand_still(world, state, except_joints=joints)
    ):
        return 0
    d = world.clearance(state.body, m * per_step + SKIP_MARGIN, links=links)
    m = min(m, int((d - SKIP_MARGIN) / per_step))
    if m < 2 or not world.at_rest(state.body, _TRACK_LINEAR, _TRACK_ANGULAR):
        return 0
    q = world.joint_positions(state.body, joints)
    world.reset_joints(state.body, joints, q + m * dq * np.array([1.0, c]), speeds)
    world.elapse(m)
    return m


def _go_home(
    world: World, hand: Any, state: HandState, T_home: np.ndarray, preshape, skip: bool = False
) -> None:
    """Open, then put the hand at its home pose in its preshape (the start of every WRT).

    The return to home is not part of any WRT's observation, so it is done by
    teleporting (after opening the fingers, so that nothing held is carried along).
    """
    hand.open(world, state, preshape)
    if float(np.linalg.norm(hand.pose(world, state)[:3, 3] - T_home[:3, 3])) > 1e-3:
        _wait(world, 0.3, skip)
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
    _wait(world, 0.05, skip)


def reorient(
    world: World,
    hand: Any,
    state: HandState,
    angle: float,
    *,
    lift: float = 0.02,
    skip: bool = False,
) -> None:
    """Squeeze, lift by ``lift``, turn by ``angle`` about the vertical through the grasp
    point (the hand's +z at ``finger_depth``), lower, open and retreat along -z.

    Whether the object turns with the hand is up to physics (it may slip).
    """
    hand.close(world, state)
    _wait(world, 0.3, skip)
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
    _wait(world, 0.1, skip)
    down = hand.pose(world, state)
    down[2, 3] -= lift
    move_linear(world, hand, state, down, speed=0.1, settle_steps=world.steps_for(0.1))
    hand.open(world, state)
    _wait(world, 0.4, skip)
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
    skip: bool = True,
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
    observation). ``skip``: free-space skips in the guarded moves and the closing (the
    module docstring); False steps the physics through every set-point.
    """
    path = np.asarray(wrt.world_path(np.asarray(T_world_obj_est, dtype=float)), dtype=float)
    _go_home(world, hand, state, path[0], dict(wrt.preshape), skip)
    _wait(world, 0.2, skip)  # fingers reach the preshape before the hand moves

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
        skip=skip,
    )
    if stopped:
        hand.move_to(world, state, hand.pose(world, state))  # hold where the contact was felt
    _wait(world, 0.05, skip)
    T_world_hand = hand.pose(world, state)
    if before_close is not None:
        before_close()
    if wrt.close:
        close_fingers_guarded(world, hand, state, guard=guard, only_body=only, skip=skip)
    contacts = read_sensors(world, hand, state, obj_body, rng, noise=noise, only_object=only_object)
    joints = hand.encoders(world, state)
    if wrt.close and float(wrt.rotate) != 0.0:
        reorient(world, hand, state, float(wrt.rotate), skip=skip)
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
