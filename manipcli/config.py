"""The one config tree shared by every subcommand, and where each value came from.

Sources, lowest priority first:

1. built-in defaults (the pydantic models below);
2. ``manip.toml`` in the working directory, or the file given by ``--config`` (a TOML
   file, or a run file ``*.mcap`` whose recorded config is re-used);
3. ``MANIP_…`` environment variables: ``MANIP_SEED=7``,
   ``MANIP_EXECUTOR__WORKERS=4`` (``__`` separates levels);
4. ``--set key.path=value`` overrides, in the order given;
5. explicit command options (``--seed``, ``--runs-dir``, ``--workers``…).

Values from environment variables and ``--set`` are read as TOML literals when they
parse as one (``3``, ``0.5``, ``true``, ``[1, 2]``, ``"text"``) and as plain strings
otherwise. Unknown keys are rejected with the closest valid key. Plugin sections live
under ``plugins.<kind>.<name>`` and are validated by the plugin's own ``Config`` model
when the plugin is used (and by ``manip config show``).
"""

from __future__ import annotations

import json
import math
import os
import tomllib
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError

from manipcli.errors import BadInput, closest

ENV_PREFIX = "MANIP_"
# Environment variables with the prefix that are not config keys.
ENV_RESERVED = {"MANIP_CONFIG"}


class Section(BaseModel):
    """Base of every config section: unknown keys are errors, values are checked."""

    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class RunsConfig(Section):
    dir: Path = Field(
        Path("runs"), description="Folder that receives one MCAP run file per invocation."
    )
    chunk_size: int = Field(
        256 * 1024,
        gt=0,
        description="Bytes per MCAP chunk; a crash loses at most the chunk in progress.",
    )
    compression: Literal["zstd", "lz4", "none"] = Field("zstd", description="Chunk compression.")


class LibraryConfig(Section):
    objects_path: list[Path] = Field(
        [Path("objects")],
        description="Folders searched for object models before the installed plugins' libraries.",
    )
    grasps_path: list[Path] = Field(
        [Path("grasps")],
        description="Folders searched for grasp databases before the built-in ones.",
    )
    objects_dir: Path = Field(Path("objects"), description="Where model-object writes new models.")
    grasps_dir: Path = Field(
        Path("grasps"), description="Where record-grasp writes grasp databases."
    )


class ExecutorConfig(Section):
    name: str = Field("local", description="Executor plugin that runs independent trials.")
    workers: int | None = Field(
        None, ge=1, description="Worker processes; default: the number of cores."
    )
    scheduler: str | None = Field(
        None, description="Dask scheduler address; default: start a local cluster on loopback."
    )


class SimConfig(Section):
    timestep: float = Field(1.0 / 240.0, gt=0, description="Physics step in seconds.")
    gravity: float = Field(-9.81, description="Vertical gravity in m/s².")
    solver_iterations: int = Field(100, ge=1, description="Constraint solver iterations per step.")
    lateral_friction: float = Field(
        0.9, ge=0, description="Friction coefficient of objects and fingers."
    )


class ModelObjectConfig(Section):
    density: float = Field(
        500.0, gt=0, description="Uniform density in kg/m³ when --mass is not given."
    )
    sdf_resolution: float = Field(
        0.005, gt=0, description="Signed distance field voxel size in metres."
    )
    sdf_padding: float = Field(
        0.03, ge=0, description="Margin of the distance field around the object."
    )
    max_convex_hulls: int = Field(
        16, ge=1, description="Upper bound on the convex decomposition's parts."
    )
    symmetry_tolerance: float = Field(
        0.003,
        gt=0,
        description="Surface deviation (m) under which a rotation counts as a symmetry.",
    )
    millimetre_threshold: float = Field(
        3.0, gt=0, description="A mesh larger than this many metres is taken to be in millimetres."
    )


class GoalToleranceConfig(Section):
    x: float = Field(0.01, gt=0, description="Goal region half-width along x (m).")
    y: float = Field(0.01, gt=0, description="Goal region half-width along y (m).")
    theta: float = Field(0.15, gt=0, description="Goal region half-width in yaw (rad).")


class RecordGraspConfig(Section):
    pregrasp_offset: float = Field(
        0.10, gt=0, description="Retreat of the pregrasp along the approach (m)."
    )
    pregrasp_from: Literal["approach", "above"] = Field(
        "approach",
        description="Where an explicit grasp's pregrasp lies: back along the hand's approach, "
        "or straight above the grasp (the hand comes down vertically onto a tilted grasp).",
    )
    postgrasp_lifts: list[float] = Field(
        [0.05, 0.10, 0.15], description="Heights of the postgrasp lifts above the grasp (m)."
    )
    lift_height: float = Field(0.15, gt=0, description="How high --verify lifts the object (m).")
    hold_seconds: float = Field(
        1.0, gt=0, description="How long a verified grasp must hold after lifting."
    )
    friction_cone: float = Field(
        0.35, gt=0, description="Antipodal sampling: friction coefficient of the contact cones."
    )
    goal_tolerance: GoalToleranceConfig = GoalToleranceConfig()
    error_set_cells: str = Field(
        "9x9x9",
        description="--goal-region map: errors tried per axis, NXxNYxNT (θ: 1 for C∞).",
    )
    error_theta_max: float = Field(
        0.6,
        gt=0,
        le=3.141592653589793,
        description="--goal-region auto/map: the largest yaw error tried alone (rad; at most "
        "half the symmetry period), e.g. 3.0 for a round body with a handle.",
    )


class WRTConfig(Section):
    """How world-relative trajectories are generated (tactile system)."""

    home_xyz: list[float] = Field(
        [0.0, -0.35, 0.45], description="Home position of the hand frame in the world (m)."
    )
    costs: dict[str, float] = Field(
        {"goal": 1.0, "info": 1.0, "sweep": 1.5, "reorient": 3.0},
        description="Per-action cost of each WRT kind (RRG-Info).",
    )
    approach_distance: float = Field(
        0.10, gt=0, description="Straight approach before an information grasp (m)."
    )
    info_count: int = Field(4, ge=0, description="Information WRTs to keep per object.")
    parallel_tolerance_deg: float = Field(
        15.0, gt=0, lt=90, description="Faces within this angle of antiparallel are a pair."
    )
    finger_clearance: float = Field(
        0.005, ge=0, description="Spare opening each side of a face pair (m)."
    )
    sweep_height: float = Field(
        0.02, gt=0, description="Height of the fingertips above the table in the sweep (m)."
    )
    sweep_half_length: float = Field(
        0.25, gt=0, description="The sweep runs from -L to +L across the estimated pose (m)."
    )
    reorient_angle: float = Field(math.pi / 2, description="Yaw (rad) of the reorientation WRT.")
    lift: float = Field(0.10, gt=0, description="Lift after the goal grasp (success test, m).")


class SimulateTactileConfig(Section):
    """How ``manip simulate-tactile`` runs its episodes (tactile system, paper section 5)."""

    strategy: str = Field("rrg-info", description="Decision procedure (a strategies plugin).")
    depth: int = Field(1, ge=1, le=4, description="Lookahead depth of rrg-info strategies.")
    uncertainty: str = Field(
        "high", description="Initial uncertainty: low, high, or σx,σy,σθ (m, m, rad)."
    )
    trials: int = Field(100, ge=1, description="Episodes to simulate.")
    target_success: float = Field(
        0.9, gt=0, lt=1, description="Target success rate; the risk threshold δ is 1 - it."
    )
    max_actions: int = Field(10, ge=0, description="WRTs before the goal grasp is forced.")
    guard: Literal["any", "sensors"] = Field(
        "sensors", description="What stops a guarded move: any hand contact or a sensed one."
    )
    speed: float = Field(0.1, gt=0, description="Speed of guarded moves (m/s).")
    snapshots: bool = Field(True, description="Record a belief snapshot after every step.")
    refine: str = Field(
        "0.015,0.015,0.11",
        description="Finer grid (±3σ of σx,σy,σθ, low, or none) the belief moves onto once "
        "refine_mass of it lies inside that grid around the MAP (the paper's adaptive grid).",
    )
    refine_mass: float = Field(
        0.95,
        gt=0,
        le=1,
        description="Belief mass the finer grid must hold to move onto it (the rest is dropped).",
    )
    lift_from_goal: bool = Field(
        True,
        description="Lift from a goal WRT whose own observation leaves its grasp's risk under "
        "δ (the paper's step 4); false: grasp anew at the MAP once the risk is under δ.",
    )


class TactileConfig(Section):
    tables_dir: Path = Field(
        Path("wrt"), description="Where precompute-wrt writes <object>/<hand>/wrts.toml and tables."
    )
    grid: str = Field(
        "31x31x25", description="Cells of the offset grid and the belief grid, NXxNYxNT."
    )
    extent: list[float] = Field(
        [0.15, 0.15, math.pi / 2],
        description="Half-ranges x, y, θ (m, m, rad) of the offset grid (±3σ of high uncertainty).",
    )
    wrt: WRTConfig = WRTConfig()
    simulate: SimulateTactileConfig = SimulateTactileConfig()


class AnalyseConfig(Section):
    confidence: float = Field(
        0.95, gt=0.5, lt=1, description="Level of analyse's binomial intervals (--confidence)."
    )
    interval: Literal["wilson", "clopper-pearson"] = Field(
        "wilson", description="Binomial interval of success rates (--interval)."
    )
    dpi: int = Field(110, ge=30, le=600, description="Resolution of analyse's PNG figures.")


class BinConfig(Section):
    """The bin that blind grasps pick from (post-grasp system)."""

    count: int = Field(6, ge=1, le=40, description="Objects dropped into the bin per trial.")
    inner_size: list[float] = Field(
        [0.22, 0.18], description="Inner size x, y of the bin (m); walls and floor are static."
    )
    wall_height: float = Field(0.06, gt=0, description="Height of the bin's walls (m).")
    settle_seconds: float = Field(
        1.0, gt=0, description="Longest the dropped objects get to come to rest (s)."
    )


class BlindGraspConfig(Section):
    """The scripted open-loop grasp from the bin (post-grasp system)."""

    region: list[float] = Field(
        [0.05, 0.04],
        description="Half-ranges x, y (m) of the random grasp point around the bin centre.",
    )
    start_height: float = Field(0.15, gt=0, description="Palm height where the descent starts (m).")
    grasp_height: float = Field(
        0.087,
        gt=0,
        description="Palm height where the hand closes (m); the simple hand's open fingertips "
        "then skim the floor, 1-5 mm above it.",
    )
    lift_height: float = Field(0.13, gt=0, description="How far the hand lifts after closing (m).")
    speed: float = Field(0.4, gt=0, description="Speed of the descent and the lift (m/s).")
    close_seconds: float = Field(
        0.8, gt=0, description="Longest wait for the closing fingers to stop (s)."
    )
    stop_tol: float = Field(
        0.01,
        gt=0,
        description="The fingers count as stopped when no finger encoder moved more than "
        "this over the last stop_window (rad).",
    )
    stop_window: float = Field(0.05, gt=0, description="Window of the fingers' stop test (s).")
    hold_seconds: float = Field(
        0.2, gt=0, description="Still hold after the lift, before judging what is held (s)."
    )
    held_margin: float = Field(
        0.03, ge=0, description="An object is held when its centre is this far above the walls (m)."
    )
    max_attempts: int = Field(
        10, ge=1, description="collect task: grasps tried (each from a refilled bin) per trial."
    )
    settle_seconds: float = Field(
        0.1, ge=0, description="Physics after moving the held object to a task's start (s)."
    )


class CollectConfig(Section):
    """``manip collect``: blind grasps and perturbed or predicted task trials."""

    hand: str = Field("simple-hand", description="Hand plugin that grasps from the bin.")
    object: str = Field("marker", description="Object model that fills the bin.")
    bin: BinConfig = BinConfig()
    grasp: BlindGraspConfig = BlindGraspConfig()
    timestep: float = Field(
        1.0 / 240.0,
        gt=0,
        description="Physics step of grasping and tasks (s); a hand squeezing a 15 g marker "
        "against its palm needs 1/240 s and many solver iterations, or the marker sinks in.",
    )
    solver_iterations: int = Field(
        80, ge=1, description="Constraint solver iterations per step while grasping and in tasks."
    )
    settle_timestep: float = Field(
        1.0 / 120.0, gt=0, description="Physics step while the dropped objects settle (s)."
    )
    settle_iterations: int = Field(
        10, ge=1, description="Solver iterations per step while the dropped objects settle."
    )
    axis_height: float = Field(
        0.011,
        gt=0,
        description="The actions' assumed height of the object's axis above the palm (m): "
        "the median of the simple hand's held markers (on the palm).",
    )


class PostGraspConfig(Section):
    """The post-grasp statistical framework (collect, fit-sensing, fit-task)."""

    collect: CollectConfig = CollectConfig()


class FitConfig(Section):
    """``manip fit-sensing`` and ``manip fit-task``: the post-grasp statistical models."""

    models_dir: Path = Field(
        Path("models"), description="Default folder of fitted models (sensing, task-<T>)."
    )
    grid: str = Field(
        "81x90", description="Posterior grid NRxNTHETA over r (symmetric about 0) and θ (period π)."
    )
    holdout: float = Field(
        0.2, ge=0, lt=1, description="Fraction of held grasps kept out of the fit to evaluate it."
    )
    min_grasps: int = Field(30, ge=8, description="Fewest held grasps fit-sensing accepts.")
    min_trials: int = Field(30, ge=4, description="Fewest perturbed task trials fit-task accepts.")
    topology: Literal["mobius", "cylinder"] = Field(
        "mobius",
        description="State space of x = (r, θ) when the runs do not record it "
        "(mobius: (r, θ) is (-r, θ + π)).",
    )
    gp_optimise: int = Field(
        200, ge=10, description="Points per sensing GP used to fit its hyperparameters."
    )
    task_gp_optimise: int = Field(
        600, ge=10, description="Trials used to fit the hyperparameters of the φ(ε) GP."
    )
    task_condition: Literal["readings", "none"] = Field(
        "readings",
        description="What φ depends on besides ε = p - x: 'readings' the grasp's sensor "
        "readings z, φ(ε; z) (success depends on the grasp, not only on ε: "
        "docs/post-grasp.md); 'none' the paper's φ(ε).",
    )
    task_axes: Literal["auto", "paper"] = Field(
        "auto",
        description="Axes of ε in the φ GP: 'auto' the principal axes of the successful "
        "trials' perturbations when they predict the held-out outcomes better (a band of "
        "success lying across the paper's axes: docs/post-grasp.md), 'paper' (ε_r, ε_θ).",
    )
    gp_max_train: int = Field(1500, ge=10, description="At most this many points per GP solve.")
    variance_floor: float = Field(
        0.01, gt=0, description="σ² floor as a fraction of a sensor's mean squared residual."
    )
    kde_grid: int = Field(256, ge=16, description="Bins per axis of Botev's bandwidth selector.")
    likelihood: Literal["student-t", "gaussian"] = Field(
        "student-t",
        description="Shape of each sensor's P(z_j|x) around μ_j(x), σ_j²(x): gaussian (the "
        "paper's, sensors independent) or student-t (one multivariate Student-t of the "
        "standardised residuals of all sensors, fitted leave-one-out: heavy tails, sensors "
        "that err together).",
    )
    power: Annotated[float, Field(gt=0, le=1)] | Literal["auto"] = Field(
        "auto",
        description="Power τ of the likelihood in the posterior P(z|x)^τ P(x): 1 is Bayes' "
        "rule; auto chooses it by two-fold cross-validation of the log posterior of the true "
        "states (a likelihood that leaves out hidden causes, such as where along its axis the "
        "marker is held, is overconfident).",
    )
    adaptive_prior: bool = Field(
        True,
        description="Prior P(x) with sample-point adaptive kernels (Abramson's square-root law "
        "on Botev's bandwidth); false: the paper's fixed kernels.",
    )
    std_curve_points: int = Field(
        8, ge=1, description="Points of fit-task's predictive std vs number of trials curve."
    )


class PerceptionConfig(Section):
    """The conveyor system's perception and tracking (paper section III)."""

    stride: int = Field(
        2, ge=1, le=8, description="Use every stride-th pixel of each image row and column."
    )
    surface_period: float = Field(
        10.0, gt=0, description="Re-estimate the work surface this often (s of frame time)."
    )
    surface_min_height: float = Field(
        0.1, description="Ignore points below this height (m, the floor) when finding the surface."
    )
    surface_band: float = Field(
        0.02, gt=0, description="Surface inliers lie within a band this thick in height (m)."
    )
    surface_min_fraction: float = Field(
        0.1, gt=0, le=1, description="Least fraction of valid points a surface must hold."
    )
    above_min: float = Field(
        0.008, ge=0, description="Points lower than this above the surface are dropped (m)."
    )
    above_max: float = Field(
        0.5, gt=0, description="Points higher than this above the surface are dropped (m)."
    )
    edge_margin: float = Field(
        0.01, ge=0, description="Points this close to the surface's side edges are dropped (m)."
    )
    cluster_bin: float = Field(
        0.01, gt=0, description="Histogram bin along the belt direction for clustering (m)."
    )
    cluster_gap: float = Field(
        0.02, ge=0, description="Empty stretch along the belt that separates two clusters (m)."
    )
    cluster_min_points: int = Field(
        40, ge=1, description="Clusters with fewer points are ignored (at the decimated stride)."
    )
    hue_tolerance_deg: float = Field(
        25.0, gt=0, le=180, description="Coarse recognition: largest hue difference (degrees)."
    )
    min_saturation: float = Field(
        0.25, ge=0, le=1, description="Colour statistics use only pixels at least this saturated."
    )
    height_tolerance: float = Field(
        0.04, ge=0, description="Coarse recognition: largest height difference to the model (m)."
    )
    extent_tolerance: float = Field(
        0.04, ge=0, description="Coarse recognition: slack on the horizontal extent (m)."
    )
    max_points: int = Field(
        200, ge=10, description="Localization uses at most this many points of a cluster."
    )
    truncation: float = Field(
        0.02, gt=0, description="The distance-field cost is truncated at this distance (m)."
    )
    yaw_starts: int = Field(
        12, ge=1, description="Initial yaws tried per symmetry period (batch, best refined)."
    )
    method: Literal["dogleg", "dogbox", "trf"] = Field(
        "dogleg",
        description="Localization optimiser: Powell's dogleg, or scipy least_squares' method.",
    )
    max_evaluations: int = Field(40, ge=2, description="Most cost evaluations of one localization.")
    accept_mean_distance: float = Field(
        0.006, gt=0, description="Accept a localization when its mean point distance is below (m)."
    )
    position_sigma: float = Field(
        0.004, gt=0, description="Tracking: measurement noise of a detection's x and y (m)."
    )
    acceleration_sigma: float = Field(
        0.02, ge=0, description="Tracking: process noise, white acceleration density (m/s²)."
    )
    initial_velocity_sigma: float = Field(
        0.5, gt=0, description="Tracking: velocity σ of the first track (m/s)."
    )
    gate: float = Field(
        16.0, gt=0, description="Tracking: largest squared Mahalanobis distance of a match."
    )
    gap_penalty: float = Field(
        4.0, ge=0, description="Tracking: alignment score of a skip (a missed or a new object)."
    )
    track_timeout: float = Field(
        1.0, gt=0, description="Tracking: drop a track not observed for this long (s)."
    )
    report_after: int = Field(
        3, ge=1, description="Tracking: report a track after this many observations."
    )
    yaw_history: int = Field(
        10, ge=1, description="Tracking: the RANSAC yaw uses this many recent yaw estimates."
    )
    yaw_inlier_deg: float = Field(
        8.0, gt=0, description="Tracking: RANSAC inlier tolerance of a yaw estimate (degrees)."
    )


class ConveyorConfig(Section):
    """The conveyor pick-and-place system (``simulate-conveyor``; paper sections IV, V)."""

    belt_speed: float = Field(
        0.33, ge=0, description="Belt surface speed in dynamic mode (m/s); the paper's top speed."
    )
    camera_rate: float = Field(
        15.0, ge=10, le=30, description="Camera frame rate (Hz, the Kinect delivers 10 to 30)."
    )
    image_width: int = Field(640, ge=64, description="Rendered image width (px).")
    image_height: int = Field(480, ge=48, description="Rendered image height (px).")
    objects: list[str] = Field(
        ["candlestick", "tallbottle", "shoe", "spritzer", "smallbasket", "bigbasket"],
        description="Object types put on the belt, drawn uniformly per pick.",
    )
    planner: str = Field(
        "ompl", description="Planner plugin (manip.planners): ompl, ompl:ALGORITHM or arastar."
    )
    place_planner: str = Field(
        "ompl",
        description="Planner plugin for the upright place path and the return, when their "
        "straight moves fail (the planner setting is the pick's, the one the paper compared).",
    )
    planning_time: float = Field(0.2, gt=0, description="Time limit of one planner call (s).")
    place_planning_time: float = Field(
        2.0,
        gt=0,
        description="Time limit of a planner call for an upright place path (s): the "
        "upright constraint leaves a narrow passage; the arm holds the object meanwhile.",
    )
    speed_scale: float = Field(
        1.0, gt=0, le=1, description="Fraction of the Panda's velocity/acceleration/jerk limits."
    )
    chase_angle_deg: float = Field(
        60.0,
        ge=0,
        le=180,
        description="Reject grasps approaching within this angle of the "
        "object's velocity (chase grasps).",
    )
    upright_tolerance_deg: float = Field(
        15.0, gt=0, description="Largest tilt of the grasped object while placing (degrees)."
    )
    close_lead: float = Field(
        0.05, ge=0, description="Start closing the fingers this long before the grasp pose (s)."
    )
    collision_margin: float = Field(
        0.01, ge=0, description="Clearance the planner keeps from belt, bins and pedestals (m)."
    )
    entry_y: float = Field(
        0.08, ge=0, description="Objects enter at a lateral offset uniform in ±entry_y (m)."
    )
    static_region: float = Field(
        0.06,
        ge=0,
        description="Static mode: objects placed uniformly within ±this of the "
        "workspace centre in x and y (m).",
    )
    detect_timeout: float = Field(
        2.0, gt=0, description="Static mode: give up when no track is reported within (s)."
    )
    perception_latency: float = Field(
        0.0,
        ge=0,
        description="Latency model: least time a frame's processing takes (s); "
        "the simulation advances by max(this, the measured time).",
    )
    planning_latency: float = Field(
        0.0, ge=0, description="Latency model: least time a planning round takes (s)."
    )
    clouds_per_pick: int = Field(
        4, ge=0, description="Decimated point clouds per pick written to the run."
    )
    cloud_points: int = Field(1500, ge=10, description="Points per logged cloud (decimated).")
    perception: PerceptionConfig = PerceptionConfig()


class ManipConfig(Section):
    """The root of the config tree."""

    seed: int = Field(
        0, ge=0, description="Run seed; trial i draws from the generator of (seed, i)."
    )
    runs: RunsConfig = RunsConfig()
    library: LibraryConfig = LibraryConfig()
    executor: ExecutorConfig = ExecutorConfig()
    sim: SimConfig = SimConfig()
    model_object: ModelObjectConfig = ModelObjectConfig()
    record_grasp: RecordGraspConfig = RecordGraspConfig()
    tactile: TactileConfig = TactileConfig()
    analyse: AnalyseConfig = AnalyseConfig()
    postgrasp: PostGraspConfig = PostGraspConfig()
    fit: FitConfig = FitConfig()
    conveyor: ConveyorConfig = ConveyorConfig()
    plugins: dict[str, dict[str, dict[str, Any]]] = Field(
        {}, description="Plugin sections, plugins.<kind>.<name>, validated by each plugin's Config."
    )


# --------------------------------------------------------------------------------------
# Resolution with provenance


def _parse_literal(text: str) -> Any:
    """A TOML literal if ``text`` is one, else the text itself."""
    try:
        return tomllib.loads(f"v = {text}")["v"]
    except tomllib.TOMLDecodeError:
        return text


def _set_path(tree: dict, path: list[str], value: Any) -> None:
    node = tree
    for key in path[:-1]:
        nxt = node.get(key)
        if not isinstance(nxt, dict):
            nxt = {}
            node[key] = nxt
        node = nxt
    node[path[-1]] = value


def _leaves(tree: Any, prefix: str = "") -> dict[str, Any]:
    """Dotted path → value of every leaf of a nested dict (non-empty dicts recurse)."""
    if isinstance(tree, dict) and tree:
        out: dict[str, Any] = {}
        for key, value in tree.items():
            out.update(_leaves(value, f"{prefix}.{key}" if prefix else str(key)))
        return out
    return {prefix: tree}


def _merge(base: dict, layer: dict, sources: dict[str, str], label: str) -> None:
    for path, value in _leaves(layer).items():
        if not path:
            continue
        _set_path(base, path.split("."), value)
        sources[path] = label


def _model_at(path: list[str]) -> tuple[type[BaseModel] | None, str]:
    """The section model that holds the last key of ``path``, and the dotted prefix."""
    model: type[BaseModel] | None = ManipConfig
    for key in path[:-1]:
        if model is None or key not in model.model_fields:
            return None, ""
        ann = model.model_fields[key].annotation
        model = ann if isinstance(ann, type) and issubclass(ann, BaseModel) else None
    return model, ".".join(path[:-1])


def _describe_error(err: dict, sources: dict[str, str]) -> BadInput:
    loc = [str(p) for p in err["loc"]]
    # a union's error names the member it tried after the field ("fit.power.constrained-
    # float"): the key is the field
    while len(loc) > 1 and err["type"] != "extra_forbidden":
        parent, _ = _model_at(loc[:-1])
        field = parent.model_fields.get(loc[-2]) if parent is not None else None
        ann = None if field is None else field.annotation
        if field is None or (isinstance(ann, type) and issubclass(ann, BaseModel)):
            break  # loc[-2] is a section (or not ours): loc[-1] is a key
        loc.pop()
    dotted = ".".join(loc)
    origin = sources.get(dotted) or next(
        (s for p, s in sources.items() if p.startswith(dotted + ".")), "defaults"
    )
    if err["type"] == "extra_forbidden":
        model, prefix = _model_at(loc)
        near = closest(loc[-1], list(model.model_fields)) if model else None
        fix = (
            f"did you mean '{prefix + '.' if prefix else ''}{near}'?"
            if near
            else ("see `manip config show` for the valid keys")
        )
        return BadInput(f"unknown config key '{dotted}' (from {origin})", fix)
    return BadInput(
        f"config key '{dotted}' (from {origin}): {err['msg']}",
        "correct the value (see `manip config show`)",
    )


class ResolvedConfig:
    """A validated ``ManipConfig`` with the source of every value."""

    def __init__(self, config: ManipConfig, sources: dict[str, str], raw: dict):
        self.config = config
        self.sources = sources
        self.raw = raw

    def source_of(self, dotted: str) -> str:
        return self.sources.get(dotted, "default")

    def as_dict(self) -> dict:
        return self.config.model_dump(mode="json")

    def to_json(self) -> str:
        return json.dumps(self.as_dict(), sort_keys=True)

    def plugin_config(self, kind: str, name: str, model: type[BaseModel]) -> BaseModel:
        """Validate the section ``plugins.<kind>.<name>`` with the plugin's own model."""
        section = self.config.plugins.get(kind, {}).get(name, {})
        try:
            return model.model_validate(section)
        except ValidationError as exc:
            err = exc.errors()[0]
            loc = ["plugins", kind, name, *[str(p) for p in err["loc"]]]
            dotted = ".".join(loc)
            origin = self.sources.get(dotted, "config")
            if err["type"] == "extra_forbidden":
                near = closest(loc[-1], list(model.model_fields))
                fix = (
                    f"did you mean 'plugins.{kind}.{name}.{near}'?"
                    if near
                    else (f"valid keys: {', '.join(model.model_fields) or 'none'}")
                )
                raise BadInput(f"unknown config key '{dotted}' (from {origin})", fix) from None
            raise BadInput(
                f"config key '{dotted}' (from {origin}): {err['msg']}", "correct the value"
            ) from None


def load_config_file(path: Path) -> tuple[dict, str]:
    """The raw tree and source label of a TOML config file or a run file's recorded config."""
    if not path.exists():
        raise BadInput(
            f"config file {path} does not exist", "give an existing TOML or .mcap run file"
        )
    if path.suffix == ".mcap":
        from manipcli.runs.reader import read_run

        try:
            run = read_run(path)
        except BadInput:
            raise
        except Exception as exc:  # noqa: BLE001 - any reader failure is the file's fault
            raise BadInput(f"cannot read run file {path}: {exc}", "give a manip run file") from None
        if run.config is None:
            raise BadInput(f"run file {path} records no config", "give a run file written by manip")
        return run.config, f"run:{path}"
    try:
        return tomllib.loads(path.read_text()), f"file:{path}"
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        raise BadInput(
            f"config file {path} is not valid TOML ({exc})", "fix the file's syntax"
        ) from None


def parse_set(item: str) -> tuple[list[str], Any]:
    if "=" not in item:
        raise BadInput(f"--set '{item}' has no '='", "write --set key.path=value")
    key, _, value = item.partition("=")
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise BadInput(f"--set '{item}' has an empty key", "write --set key.path=value")
    return key.split("."), _parse_literal(value.strip())


def resolve(
    config_file: Path | None = None,
    sets: list[str] | None = None,
    options: dict[str, Any] | None = None,
    env: dict[str, str] | None = None,
    cwd: Path | None = None,
) -> ResolvedConfig:
    """Build the config from every source; raise ``BadInput`` naming the first bad value."""
    env = os.environ if env is None else env
    cwd = Path.cwd() if cwd is None else cwd
    raw: dict = ManipConfig().model_dump(mode="json")
    sources: dict[str, str] = {}

    if config_file is None and (cwd / "manip.toml").exists():
        config_file = cwd / "manip.toml"
    if config_file is not None:
        tree, label = load_config_file(Path(config_file))
        _merge(raw, tree, sources, label)

    for name in sorted(env):
        if not name.startswith(ENV_PREFIX) or name in ENV_RESERVED:
            continue
        path = name[len(ENV_PREFIX) :].lower().split("__")
        _set_path(raw, path, _parse_literal(env[name]))
        sources[".".join(path)] = f"env:{name}"

    for item in sets or []:
        path, value = parse_set(item)
        _set_path(raw, path, value)
        sources[".".join(path)] = "--set"

    for dotted, value in (options or {}).items():
        if value is None:
            continue
        _set_path(raw, dotted.split("."), value)
        sources[dotted] = "option"

    try:
        config = ManipConfig.model_validate(raw)
    except ValidationError as exc:
        raise _describe_error(exc.errors()[0], sources) from None
    return ResolvedConfig(config, sources, raw)


def reference_markdown() -> str:
    """The table of every config key, its default and description (docs/config.md)."""

    def rows(model: type[BaseModel], prefix: str = ""):
        for name, field in model.model_fields.items():
            ann = field.annotation
            if isinstance(ann, type) and issubclass(ann, Section):
                yield from rows(ann, f"{prefix}{name}.")
                continue
            default = field.get_default(call_default_factory=True)
            if isinstance(default, BaseModel):
                default = default.model_dump(mode="json")
            default = json.dumps(default, default=str)
            yield f"| `{prefix}{name}` | `{default}` | {field.description or ''} |"

    return "\n".join(["| key | default | meaning |", "| --- | --- | --- |", *rows(ManipConfig)])


if __name__ == "__main__":  # python -m manipcli.config > table for docs/config.md
    print(reference_markdown())
