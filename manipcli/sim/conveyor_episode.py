"""One pick of the conveyor experiment, simulated: the trial function of ``simulate-conveyor``.

A trial builds its own world (belt, two Pandas, bins, camera), puts one object on the
belt (dynamic: at the far end, random lateral offset and yaw; static: in front of one
arm, belt stopped) from the trial's generator, and runs the system as the paper does:

1. Sense. The camera delivers frames at ``camera_rate``; each is rendered (rendering is
   the sensor, its cost is not charged) and processed by the perception
   (``manipcli.conveyor.perception.Perception``) and the tracker
   (``manipcli.conveyor.tracking.Tracker``). Time is honest: the results of a frame are
   available ``max(measured wall time, perception_latency)`` after its capture, the
   belt moving meanwhile, and the next frame processed is the next one captured after
   that.
2. Decide. For a reported track, each arm in turn (the one the object reaches first,
   the other as fallback; in static mode the arm it was placed at first) predicts
   t_pred and x_pred, builds X_pg, plans and times traj_p and traj_g
   (``manipcli.conveyor.pipeline.ArmPlanner``). The wall time of all that is charged
   to the simulation clock before the paper's test t_pred > t_now + d_p + d_g.
3. Act. traj_p at once, wait until t_pred − d_g, traj_g to the grasp with the fingers
   closing ``close_lead`` before it, lift, the upright place path, open, return.
4. Judge (ground truth, after the fact): lifted and held, dropped into the bin, or the
   cause of failure: ``not_detected``, ``no_plan_in_time``, ``missed_or_fumbled``,
   ``dropped``, ``bounced``.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from manipcli.executors.trials import Trial

#: the shortest pregrasp + grasp motion of the arms (s; ruckig at the Panda's limits gives
#: 1.0–1.8 s from the waiting configuration to a grasp on the belt)
MIN_MOTION = 0.9
#: a typical one (s): what grasp selection leaves for the motions when it budgets its time
TYPICAL_MOTION = 1.6

CAUSES = ("not_detected", "no_plan_in_time", "missed_or_fumbled", "dropped", "bounced")


def _planner(name: str, config: dict[str, Any]):
    """The planner plugin ``name`` (``ompl``, ``ompl:ALGORITHM``, ``arastar``...) with its
    config section ``config[name]`` (``plugins.planners.<name>`` of the run's config)."""
    from manipcli import plugins

    base, _, algorithm = name.partition(":")
    cls = plugins.plugin_class("planners", base)
    cfg = dict(config.get(base, {}))
    if algorithm:
        cfg["algorithm"] = algorithm
    return cls(cls.Config(**cfg))


def simulate_pick(trial: Trial) -> dict[str, Any]:
    """Run one pick (see the module docstring); a JSON-ready record of what happened."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(1):  # small arrays: BLAS threads only cost time here
        return _simulate_pick(trial)


def _simulate_pick(trial: Trial) -> dict[str, Any]:
    from pathlib import Path

    from manipcli.config import ConveyorConfig, SimConfig
    from manipcli.conveyor.camera import CameraModel
    from manipcli.conveyor.follow import GRASP_HOLD
    from manipcli.conveyor.grasping import predict_arrival
    from manipcli.conveyor.layout import ConveyorLayout
    from manipcli.conveyor.perception import Perception
    from manipcli.conveyor.pipeline import ArmPlanner, RestingObject
    from manipcli.conveyor.timing import pick_feasible
    from manipcli.conveyor.tracking import Tracker
    from manipcli.grasps.database import load_database
    from manipcli.objects.model import load_model
    from manipcli.sim.camera import render
    from manipcli.sim.conveyor_scene import FINGER_OPEN, build_scene
    from manipcli.sim.world import World

    p = trial.payload
    cfg = ConveyorConfig(**p["conveyor"])
    mode = p["mode"]
    rng = trial.rng()
    name = p["object"]
    models = {n: load_model(Path(d)) for n, d in p["models"].items()}
    model = models[name]
    grasps = load_database(p["grasps"]).for_hand("parallel-jaw")
    belt_speed = 0.0 if mode == "static" else float(p["belt_speed"])
    layout = ConveyorLayout()
    rec: dict[str, Any] = {
        "object": name,
        "mode": mode,
        "planner": p["planner"],
        "belt_speed": belt_speed,
        "outcome": "failure",
        "cause": None,
        "perception_ms": [],
        "planning_ms": [],
        "localization_error_mm": [],
        "attempts": [],
        "clouds": [],
        "tracks": [],
    }
    planner = _planner(p["planner"], p.get("planner_config", {}))
    place_planner = _planner(p.get("place_planner", p["planner"]), p.get("planner_config", {}))

    with World(SimConfig(**p["sim"])) as world:
        scene = build_scene(world, layout, belt_speed)
        camera = CameraModel.kinect(layout.camera_pose(mode), cfg.image_width, cfg.image_height)
        perception = Perception(models, cfg.perception, camera, layout.direction)
        tracker = Tracker(cfg.perception, layout.direction)
        arm_planners = [
            ArmPlanner(
                site.T_world_base,
                layout.arm_obstacles(site),
                planner,
                drop_point=site.drop_point,
                margin=cfg.collision_margin,
                time_limit=cfg.planning_time,
                place_time_limit=cfg.place_planning_time,
                speed_scale=cfg.speed_scale,
                chase_angle=math.radians(cfg.chase_angle_deg),
                upright_tolerance=math.radians(cfg.upright_tolerance_deg),
                place_obstacles=layout.arm_place_obstacles(site),
                place_planner=place_planner,
            )
            for site in layout.arms
        ]
        # the object, placed by ground truth
        yaw = float(rng.uniform(-math.pi, math.pi))
        if mode == "static":
            home = int(p.get("arm", trial.index % 2))
            c = layout.arms[home].workspace_centre
            r = cfg.static_region
            x, y = c[0] + rng.uniform(-r, r), c[1] + rng.uniform(-r, r)
        else:
            home = 0
            x, y = layout.entry_x, float(rng.uniform(-cfg.entry_y, cfg.entry_y))
        body = scene.spawn(model, float(x), float(y), yaw)
        t_spawn = world.time
        rec["spawn"] = {"x": float(x), "y": float(y), "yaw": yaw}
        period = 1.0 / cfg.camera_rate
        cloud_every = max(1, int(round(cfg.camera_rate / 2)))
        detected_at = None
        plan_found = False
        # the camera: the next capture time, and the newest processed result
        cam_state: dict[str, Any] = {"t_frame": world.time, "frames": 0, "latest": None}

        def advance_to(t: float) -> None:
            n = int(math.ceil((t - world.time) / world.config.timestep - 1e-9))
            if n > 0:
                scene.step(n)

        def object_pose() -> np.ndarray:
            return world.body_pose(body)

        def gone() -> bool:
            T = object_pose()
            if T[2, 3] < layout.belt_height - 0.1:
                return True
            if mode == "dynamic":
                return T[0, 3] < min(layout.arm_x) - 0.3
            return world.time - t_spawn > cfg.detect_timeout + 8.0

        def sense() -> tuple[float, list, float]:
            """Capture and process one frame now: (frame time, tracks, time results are ready)."""
            frame = render(world, camera, world.time, rng)
            T_true = object_pose()
            w0 = time.perf_counter()
            result = perception.process(frame)
            tracks = tracker.update(result.detections, frame.t)
            w_perc = time.perf_counter() - w0
            rec["perception_ms"].append(1e3 * w_perc)
            for det in result.detections:
                if det.object == name:
                    err = math.hypot(det.x - T_true[0, 3], det.y - T_true[1, 3])
                    rec["localization_error_mm"].append(1e3 * err)
            k_frame = cam_state["frames"]
            if (
                cfg.clouds_per_pick
                and k_frame % cloud_every == 0
                and (len(rec["clouds"]) < cfg.clouds_per_pick)
            ):
                pts = np.asarray(result.points, dtype=float)
                if len(pts) > cfg.cloud_points:
                    pts = pts[rng.choice(len(pts), cfg.cloud_points, replace=False)]
                rec["clouds"].append({"t": frame.t, "points": np.round(pts, 4).tolist()})
            rec["tracks"].append({"t": frame.t, "tracks": [_track_dict(tr) for tr in tracks]})
            cam_state["frames"] = k_frame + 1
            t_ready = frame.t + max(w_perc, cfg.perception_latency)
            # the camera runs at a fixed rate; the next frame processed is the first
            # captured once this one is done
            cam_state["t_frame"] = frame.t + period * max(
                1, math.ceil((t_ready - frame.t) / period - 1e-9)
            )
            cam_state["latest"] = (t_ready, tracks, frame.t)
            return frame.t, tracks, t_ready

        def on_step() -> None:
            """Called every physics step while the arm moves: the camera keeps running."""
            if mode == "dynamic" and world.time >= cam_state["t_frame"]:
                sense()

        chosen = None
        while chosen is None:
            advance_to(cam_state["t_frame"])
            if gone():
                rec["cause"] = "no_plan_in_time" if detected_at is not None else "not_detected"
                break
            if (
                mode == "static"
                and detected_at is None
                and (world.time - t_spawn > cfg.detect_timeout)
            ):
                rec["cause"] = "not_detected"
                break
            t_captured, tracks, t_ready = sense()
            reported = [tr for tr in tracks if tr.reported and tr.object == name]
            if not reported:
                continue
            if detected_at is None:
                detected_at = t_captured
                rec["t_detect"] = t_captured - t_spawn
            track = max(reported, key=lambda tr: tr.n_obs)
            rec["belt_speed_at_decision"] = tracker.belt_speed
            # then after the last frame that saw the object on its way (below)
            rec["belt_speed_estimate"] = tracker.belt_speed
            t_now = t_ready
            # arms in the order the object reaches them (static: its own arm first)
            order = list(range(len(layout.arms)))
            if mode == "static":
                order.sort(key=lambda k: k != home)
            else:
                order.sort(key=lambda k: -layout.arms[k].workspace_centre[0])
            for k in order:
                site = layout.arms[k]
                arrival = predict_arrival(
                    track.x,
                    track.y,
                    track.yaw,
                    track.vx,
                    track.vy,
                    track.t,
                    site.workspace_centre,
                    # a stopped belt is known: a static object's track jitters (a basket's
                    # fit hops between local minima) and must not read as motion
                    min_speed=0.1 if mode == "static" else 0.02,
                    direction=layout.direction,
                )
                if arrival.t_pred is not None and arrival.t_pred < t_now + MIN_MOTION:
                    continue  # passing this arm sooner than any motion reaches it
                # grasp selection may take what the arrival leaves after the motions and
                # the planner's time limit (it stops then with the tuples it has)
                budget = (
                    None
                    if arrival.t_pred is None
                    else arrival.t_pred - t_now - TYPICAL_MOTION - cfg.planning_time
                )
                w1 = time.perf_counter()
                # a static object stands where the arm moves all along: traj_p keeps
                # clear of it as perceived (a moving one is upstream meanwhile)
                resting = None
                if arrival.t_pred is None:
                    resting = RestingObject(
                        model.sdf(),
                        arrival.T_world_obj(layout.belt_height),
                        arm_planners[k].collision,
                    )
                plan, info = arm_planners[k].plan_pick(
                    arrival,
                    grasps,
                    model.symmetry_order,
                    layout.belt_height,
                    rng,
                    grasp_budget=budget,
                    resting=resting,
                )
                t_now += max(time.perf_counter() - w1, cfg.planning_latency)
                attempt = {
                    "arm": site.name,
                    "t": t_now - t_spawn,
                    "t_pred": None if arrival.t_pred is None else arrival.t_pred - t_spawn,
                    "grasps": info.get("grasp_counts"),
                    "reason": info.get("reason"),
                }
                if "detour" in info:
                    attempt["detour"] = info["detour"]
                if "planning_ms" in info:
                    rec["planning_ms"].append(info["planning_ms"])
                    attempt["planning_ms"] = info["planning_ms"]
                if plan is None:
                    rec["attempts"].append(attempt)
                    continue
                plan_found = True
                attempt["d_pregrasp"] = plan.d_pregrasp
                attempt["d_grasp"] = plan.d_grasp
                feasible = arrival.t_pred is None or pick_feasible(
                    arrival.t_pred, t_now, plan.d_pregrasp, plan.d_grasp
                )
                attempt["feasible"] = bool(feasible)
                rec["attempts"].append(attempt)
                if feasible:
                    chosen = (k, arrival, plan, t_now, track.id, info)
                    break
            if chosen is None:
                # think again on the first frame captured after this round
                cam_state["t_frame"] = max(
                    cam_state["t_frame"],
                    t_captured + period * math.ceil((t_now - t_captured) / period - 1e-9),
                )

        if chosen is None:
            if rec["cause"] is None:
                rec["cause"] = "no_plan_in_time"
            rec["plan_found"] = plan_found
            return _finish(rec, world.time - t_spawn, world, body)

        k, arrival, plan, t_now, track_id, plan_info = chosen
        arm = scene.arms[k]
        ap = arm_planners[k]
        rec["arm"] = layout.arms[k].name
        rec["grasp"] = plan.tuple.grasp.name
        rec["plan"] = {
            "hand_path": [np.round(ap.kinematics.fk(q)[:3, 3], 4).tolist() for q in plan.path],
            "d_pregrasp": plan.d_pregrasp,
            "d_grasp": plan.d_grasp,
            "waypoints": int(len(plan.path)),
            "follows": plan.follows,
        }
        if "follow" in plan_info:
            rec["plan"]["follow"] = plan_info["follow"]
        # the arm waited while the pipeline thought (the camera kept running)
        while world.time < t_now:
            scene.step(1)
            on_step()
        _run(scene, arm, plan.traj_p, on_step)
        # wait until t_pred − d_grasp; newer tracks of the object re-time the grasp
        # (when it reaches the planned grasp point along the belt), the pose stays
        t_pred = arrival.t_pred
        seen = None
        rec["retimed_ms"] = 0.0
        arm.command(world, plan.traj_p.waypoints[-1], np.zeros(7))
        while t_pred is not None and world.time < t_pred - plan.d_grasp:
            scene.step(1)
            on_step()
            latest = cam_state["latest"]
            if latest is not None and latest is not seen and world.time >= latest[0]:
                seen = latest
                for tr in latest[1]:
                    if tr.id == track_id and tr.t_obs == latest[2]:
                        # the running estimate after a frame that saw the object
                        rec["belt_speed_estimate"] = tracker.belt_speed
                    if tr.id == track_id:
                        again = predict_arrival(
                            tr.x,
                            tr.y,
                            tr.yaw,
                            tr.vx,
                            tr.vy,
                            tr.t,
                            np.array([arrival.x, arrival.y]),
                            direction=layout.direction,
                        )
                        if again.t_pred is not None:
                            rec["retimed_ms"] = 1e3 * (again.t_pred - arrival.t_pred)
                            t_pred = again.t_pred
        tracker.remove(track_id)
        rec["wait"] = max(0.0, world.time - plan.d_pregrasp - t_now)
        t_close = (
            world.time + plan.d_grasp - cfg.close_lead
            if t_pred is None
            else t_pred - cfg.close_lead
        )
        if arrival.t_pred is not None:  # the prediction, judged before any contact
            T_obj = world.body_pose(body)
            free = T_obj[:2, 3] + scene.belt_velocity * (t_pred - world.time)
            rec["prediction_error_mm"] = float(
                1e3 * math.hypot(free[0] - arrival.x, free[1] - arrival.y)
            )
        # pregrasp → grasp, closing on the way
        seg = plan.traj_g
        t0 = world.time
        t_at_grasp = t0 + seg.time_at_waypoint(1)
        closing = False
        while world.time < t_at_grasp:
            if not closing and world.time >= t_close:
                arm.set_fingers(world, 0.0)
                closing = True
            q, qd = seg.sample(world.time - t0)
            arm.command(world, q, qd)
            scene.step(1)
        if not closing:
            arm.set_fingers(world, 0.0)
        rec["timing_error_ms"] = 1e3 * (0.0 if t_pred is None else (world.time - t_pred))
        q_grasp = seg.waypoints[1]
        # where the hand really is relative to the object at the grasp (ground truth, judging)
        T_obj = world.body_pose(body)
        T_hand = ap.kinematics.fk(arm.q(world))
        planned = plan.tuple.T_grasp[:3, 3]
        rec["grasp_error_mm"] = {
            "hand_vs_plan": float(1e3 * np.linalg.norm(T_hand[:3, 3] - planned)),
            "object_vs_prediction": float(
                1e3 * math.hypot(T_obj[0, 3] - arrival.x, T_obj[1, 3] - arrival.y)
            ),
        }
        if plan.follows:
            # the hand moves on with the object while the fingers close, then lifts
            # (one motion: hold and lift are traj_g's second and third segments)
            while world.time < t0 + seg.duration:
                q, qd = seg.sample(world.time - t0)
                arm.command(world, q, qd)
                scene.step(1)
        else:
            _hold(scene, arm, q_grasp, until=world.time + GRASP_HOLD)
            # lift
            t1 = world.time
            while world.time - t1 < seg.duration - seg.time_at_waypoint(1):
                q, qd = seg.sample(seg.time_at_waypoint(1) + world.time - t1)
                arm.command(world, q, qd)
                scene.step(1)
        _hold(scene, arm, seg.waypoints[-1], until=world.time + 0.05)
        if not _held(world, arm, body, layout):
            rec["cause"] = "bounced" if _knocked(world, body, layout) else "missed_or_fumbled"
            return _finish(rec, world.time - t_spawn, world, body)
        # place, upright
        w2 = time.perf_counter()
        attached = np.array([0.0, 0.0, 0.045, 0.04])
        hang = float(plan.tuple.T_grasp[2, 3] - layout.belt_height)
        place, info = ap.plan_place(arm.q(world), rng, attached, hang=hang)
        advance_hold = max(time.perf_counter() - w2, cfg.planning_latency)
        _hold(scene, arm, seg.waypoints[-1], until=world.time + advance_hold)
        rec["place"] = {k2: v for k2, v in info.items() if k2 != "grasp_counts"}
        if place is None:
            rec["place"]["q_postgrasp"] = arm.q(world).tolist()  # to reproduce the query
            rec["cause"] = "dropped"  # never reached the bin with the object
            return _finish(rec, world.time - t_spawn, world, body)
        _run(scene, arm, place)
        rec["release"] = {
            "object": np.round(world.body_pose(body)[:3, 3], 4).tolist(),
            "hand": np.round(ap.kinematics.fk(arm.q(world))[:3, 3], 4).tolist(),
            "held": _held(world, arm, body, None),
        }
        _hold(scene, arm, place.waypoints[-1], until=world.time + 0.1)  # let it settle
        arm.set_fingers(world, FINGER_OPEN)
        _hold(scene, arm, place.waypoints[-1], until=world.time + 0.3)
        # back the open hand out along its approach (an object hooked over the fingers,
        # a candlestick's cup or a basket's handle, slides off them), then up, clear of
        # the object standing in the bin, before the return motion
        retreat = None
        # (back, rise on the way back, then up): far enough back that the fingertips clear
        # a candlestick's drip pan before going up, rising if the forearm meets the rim
        for back, rise, up in (
            (0.10, 0.0, 0.25),
            (0.10, 0.03, 0.25),
            (0.08, 0.03, 0.25),
            (0.10, 0.06, 0.22),
            (0.10, 0.10, 0.2),
            (0.08, 0.08, 0.2),
            (0.06, 0.02, 0.25),
            (0.05, 0.0, 0.25),
            (0.0, 0.0, 0.3),
        ):
            retreat = ap.retreat(arm.q(world), back, up=up, rise=rise)
            if retreat is not None:
                break
        rec["release"]["retreat"] = None if retreat is None else [back, rise, up]
        rec["release"]["fingers"] = arm.finger_positions(world).tolist()
        rec["release"]["after_open"] = np.round(world.body_pose(body)[:3, 3], 4).tolist()
        if retreat is not None:
            _run(scene, arm, retreat)
        # return to the waiting configuration (part of the cycle time; its planning too)
        w3 = time.perf_counter()
        ret, _ = ap.plan_return(arm.q(world), rng)
        charged = max(time.perf_counter() - w3, cfg.planning_latency)  # the latency model too
        _hold(scene, arm, arm.q(world), world.time + charged)
        rec["returned"] = ret is not None
        if ret is not None:
            _run(scene, arm, ret)
        # judged once the arm is back: the object has settled in the bin meanwhile
        if _in_bin(world, body, layout.arms[k].bin):
            rec["outcome"] = "success"
        else:
            rec["cause"] = "dropped"
        return _finish(rec, world.time - t_spawn, world, body)


def _finish(rec: dict[str, Any], seconds: float, world, body: int) -> dict[str, Any]:
    rec["seconds"] = float(seconds)
    rec["final_position"] = np.round(world.body_pose(body)[:3, 3], 4).tolist()
    if rec["outcome"] != "success" and rec["cause"] is None:
        rec["cause"] = "missed_or_fumbled"
    return rec


def _run(scene, arm, traj, on_step=None) -> None:
    """Follow a timed trajectory, one motor command per physics step."""
    world = scene.world
    t0 = world.time
    while world.time - t0 < traj.duration:
        q, qd = traj.sample(world.time - t0)
        arm.command(world, q, qd)
        scene.step(1)
        if on_step is not None:
            on_step()
    arm.command(world, traj.waypoints[-1], np.zeros(7))


def _track_dict(tr) -> dict[str, Any]:
    return {
        "id": tr.id,
        "object": tr.object,
        "x": tr.x,
        "y": tr.y,
        "yaw": tr.yaw,
        "vx": tr.vx,
        "vy": tr.vy,
        "reported": tr.reported,
    }


def _hold(scene, arm, q: np.ndarray, until: float) -> None:
    world = scene.world
    arm.command(world, q, np.zeros(7))
    n = int(math.ceil((until - world.time) / world.config.timestep - 1e-9))
    if n > 0:
        scene.step(n)


def _held(world, arm, body: int, layout) -> bool:
    """Both fingers touch the object and (given the layout) it is clear of the belt."""
    touching = {c.link_a for c in world.contacts(arm.body, body)}
    if not all(f in touching for f in arm.fingers):
        return False
    return layout is None or world.aabb(body)[0][2] > layout.belt_height + 0.01


def _knocked(world, body: int, layout) -> bool:
    """Knocked over or off the belt (bounced off the hand) rather than simply missed."""
    T = world.body_pose(body)
    tipped = T[2, 2] < math.cos(math.radians(35.0))
    off = abs(T[1, 3]) > 0.5 * layout.belt_width or T[2, 3] < layout.belt_height - 0.05
    return bool(tipped or off)


def _in_bin(world, body: int, box) -> bool:
    p = world.aabb(body).mean(axis=0)
    lo, hi = box.lower, box.upper
    return bool(np.all(p[:2] > lo[:2]) and np.all(p[:2] < hi[:2]) and p[2] < hi[2])
