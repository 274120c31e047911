"""`gonogo-map`: costmaps from GO / NO GO predictions, planning on them, evaluation against simulated truth."""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import add_global_options, choices, handle_errors, make_progress
from costmap.build import CostmapParams
from costmap.evaluate import ObstacleScores, PathCheck
from costmap.grid import LogOddsParams
from costmap.planner import ALGORITHMS, PlannerParams
from schemas.layout import MapLayout

app = typer.Typer(
    help="GoNoGo costmaps: run a classifier along a recording, build a ROS costmap, plan, evaluate.",
    no_args_is_help=True,
    add_completion=False,
    pretty_exceptions_enable=False,
)

MapOpt = Annotated[Path, typer.Option("--map", help="Costmap folder (MAP_DIR) written by `gonogo-map costmap`.")]


add_global_options(
    app, "GoNoGo costmaps (the paper's Sec. IV-G): vision-only costmaps for navigation, static and replayed.",
    name="gonogo-map",
)


def parse_xy(value: str | None, name: str) -> tuple[float, float] | None:
    """``"x,y"`` -> ``(x, y)`` in metres (None stays None)."""
    if value is None:
        return None
    parts = value.replace(" ", "").split(",")
    try:
        if len(parts) != 2:
            raise ValueError(value)
        return float(parts[0]), float(parts[1])
    except ValueError as err:
        raise typer.BadParameter(f"expected x,y in metres, got {value!r}", param_hint=name) from err


def _xy(value: str, name: str) -> tuple[float, float]:
    xy = parse_xy(value, name)
    if xy is None:
        raise typer.BadParameter("required", param_hint=name)
    return xy


if TYPE_CHECKING:
    Algorithm = str
    Device = str
else:
    Algorithm = choices("Algorithm", ALGORITHMS)
    Device = choices("Device", ("cpu", "cuda"))


@app.command("costmap")
@handle_errors
def costmap_cmd(
    model: Annotated[list[Path], typer.Option("--model", help="Training run folder (RUN_DIR); repeat it with each "
                                              "seed's run for their seed ensemble (ens-VARIANT, the mean logit of "
                                              "the runs' models).")],
    dataset: Annotated[Path, typer.Option("--dataset", "-d", help="Dataset directory.")],
    recording: Annotated[str, typer.Option("--recording", help="recording_id or source file name.")],
    out: Annotated[Path, typer.Option("--out", help="Costmap folder to write (MAP_DIR).")],
    variant: Annotated[str, typer.Option(help="Trained variant to run.")] = "fc-RDF",
    replay_: Annotated[bool, typer.Option("--replay", help="Also write the frame-by-frame replay (replay.gif).")]
    = False,
    goal: Annotated[str | None, typer.Option(help="Goal x,y (m, the costmap's frame) of the plan and the replay; "
                                             "default: the last pose.")] = None,
    replay_every: Annotated[int | None, typer.Option(help="Re-plan every N frames in the replay (default: at most "
                                                     "90 animation frames).", min=1)] = None,
    resolution: Annotated[float, typer.Option(help="Cell size (m).")] = 0.05,
    look_ahead: Annotated[float, typer.Option(help="Where NO GO evidence ends / GO evidence reaches, ahead of "
                                              "the robot centre (m).")] = 1.0,
    hit_depth: Annotated[float, typer.Option(help="Depth of a NO GO frame's obstacle mark (m): from the nearest "
                                             "cell not seen free (nearest) or before the look-ahead (band).")] = 0.2,
    projection: Annotated[str, typer.Option(help="Where a NO GO frame's obstacle goes: band (at the look-ahead) or "
                                            "nearest (the nearest cells of the rule's rectangle not seen free).")]
    = "band",
    nogo_width: Annotated[float, typer.Option(help="Width (m) of the rectangle a NO GO view speaks of (the "
                                              "labelling rule's).")] = 0.40,
    footprint_width: Annotated[float, typer.Option(help="Width of the evidence footprint (m): the robot's less a "
                                                   "margin.")] = 0.30,
    robot_radius: Annotated[float, typer.Option(help="Inscribed radius of the robot (m).")] = 0.18,
    inflation_radius: Annotated[float, typer.Option(help="costmap_2d inflation_radius (m).")] = 0.55,
    cost_scaling_factor: Annotated[float, typer.Option(help="costmap_2d cost_scaling_factor.")] = 10.0,
    threshold: Annotated[float, typer.Option(help="p_go below this is NO GO.")] = 0.5,
    p_hit: Annotated[float, typer.Option(help="Occupancy probability of a NO GO observation.")] = 0.7,
    p_miss: Annotated[float, typer.Option(help="Occupancy probability of a GO observation.")] = 0.4,
    algorithm: Annotated[Algorithm, typer.Option(help="Planner.")] = "astar",
    plan_unknown: Annotated[bool, typer.Option("--plan-unknown", help="Let the first -> goal plan cross "
                                               "never-observed cells (the replay always may).")] = False,
    device: Annotated[Device | None, typer.Option(help="Where to run the model (default: cuda when present).")
                      ] = None,
    chunk_size: Annotated[int, typer.Option(help="Frames loaded into memory at once.", min=1)] = 256,
    batch_size: Annotated[int, typer.Option(help="Frames per forward pass.", min=1)] = 64,
    force: Annotated[bool, typer.Option(help="Rebuild even if MAP_DIR holds this costmap already.")] = False,
    poses: Annotated[str, typer.Option(help="Poses to draw at: auto (the recording's map-frame poses when it has "
                                       "them, else odometry), map, odometry.")] = "auto",
    max_pose_std: Annotated[float, typer.Option(help="In the map frame, frames whose localisation std (the "
                                                "/amcl_pose covariance, frames.map_std_m) exceeds this (m) are "
                                                "placed by odometry from the last sure pose (left out after 10 s); "
                                                "counted and said.", min=0.0)] = 0.10,
    unknown_clearance: Annotated[float, typer.Option(help="With observed cells only: cells this near never-observed "
                                                     "space cost as if beside an obstacle (m; 0: off), so the plan "
                                                     "keeps the robot's body on what the camera saw where it can.",
                                                     min=0.0)] = 0.18,
) -> None:
    """Run the model on a recording's frames and build its costmap (map_server PGM + YAML, .npy, PNG, plan).

    \b
    Example: gonogo-map costmap --model runs/demo --dataset data/ds --recording rec_000.bag --out maps/rec0 --replay
             gonogo-map costmap --model runs/s0 --model runs/s1 --dataset data/ds --recording rec_000.bag --out maps/ens
    """
    from costmap.make import Hooks, make_costmap

    params = CostmapParams(resolution=resolution, robot_radius_m=robot_radius, footprint_width_m=footprint_width,
                           look_ahead_m=look_ahead, hit_depth_m=hit_depth, decision_threshold=threshold,
                           projection=projection, nogo_width_m=nogo_width,
                           inflation_radius_m=inflation_radius, cost_scaling_factor=cost_scaling_factor,
                           log_odds=LogOddsParams(p_hit=p_hit, p_miss=p_miss))
    goal_xy = parse_xy(goal, "--goal")
    with make_progress() as progress:
        tasks: dict[str, object] = {}

        def stage(name: str, total: int) -> None:
            tasks[name] = progress.add_task(name, total=total, info="")

        def advance(name: str, k: int) -> None:
            progress.advance(tasks[name], k)  # type: ignore[arg-type]

        run = make_costmap(dataset, recording, out, model_run=tuple(model), variant=variant, params=params,
                           planner=PlannerParams(algorithm=algorithm, allow_unknown=plan_unknown,
                                                 unknown_clearance_m=unknown_clearance), goal=goal_xy,
                           with_replay=replay_,
                           replay_every=replay_every, device=device, chunk_size=chunk_size, batch_size=batch_size,
                           force=force, hooks=Hooks(stage=stage, advance=advance), poses=poses,
                           max_pose_std=max_pose_std)
    layout = run.layout
    typer.echo(run.poses.describe())
    if run.skipped:
        typer.echo(f"{layout.root}: up to date (same recording, model and parameters); --force rebuilds")
        return
    g = run.costmap.geometry
    go = int((run.p_go >= params.decision_threshold).sum())
    counts = {k: int(v) for k, v in json.loads(layout.meta_json.read_text())["cells"].items()}
    typer.echo(f"recording {run.source.recording_name} ({run.source.recording_id}, {run.source.building}): "
               f"{len(run.trajectory)} frames, {go} GO, {len(run.trajectory) - go} NO GO"
               + (f", {run.trajectory.dropped_unknown_pose} without a pose skipped"
                  if run.trajectory.dropped_unknown_pose else ""))
    typer.echo(f"grid {g.width} x {g.height} cells at {g.resolution} m, origin ({g.origin_x:g}, {g.origin_y:g}); "
               f"cells: {counts['lethal']} lethal, {counts['inscribed']} inscribed, {counts['inflated']} inflated, "
               f"{counts['free']} free, {counts['unknown']} unknown")
    if run.plan is not None:
        note = f" ({run.plan_note})" if run.plan_note else ""
        typer.echo(f"plan first -> goal pose: {run.plan.length_m:.2f} m, cost {run.plan.cost:.0f}{note}")
    else:
        typer.echo(f"plan first -> goal pose: none ({run.plan_error})")
    if run.replay is not None:
        typer.echo(f"replay: {run.replay.replans} re-plans ({run.replay.found} with a path) -> {layout.replay_gif}")
    typer.echo(f"wrote {layout.costmap_yaml} (+ .pgm), {layout.costmap_npy.name}, {layout.log_odds_npy.name}, "
               f"{layout.detections_parquet.name}, {layout.costmap_png.name}"
               + (f", {layout.path_csv.name}, {layout.plan_png.name}" if run.plan else ""))


@app.command("plan")
@handle_errors
def plan_cmd(
    map_dir: MapOpt,
    start: Annotated[str, typer.Option(help="Start x,y (m, in the costmap's frame: map, or odometry).")],
    goal: Annotated[str, typer.Option(help="Goal x,y (m).")],
    algorithm: Annotated[Algorithm, typer.Option(help="Planner.")] = "astar",
    allow_unknown: Annotated[bool, typer.Option("--allow-unknown/--known-only",
                                                help="Also plan through never-observed cells (at cost 252, as "
                                                "global_planner's allow_unknown); default: observed cells only.")]
    = False,
    unknown_clearance: Annotated[float, typer.Option(help="With observed cells only: cells this near never-observed "
                                                     "space cost as if beside an obstacle (m; 0: off), so the plan "
                                                     "keeps the robot's body on what the camera saw where it can.",
                                                     min=0.0)] = 0.18,
) -> None:
    """Plan a path on a costmap (global_planner's cost model); writes path.csv and plan.png.

    \b
    Example: gonogo-map plan --map maps/rec0 --start 0,0 --goal 4.5,2
    """
    from costmap.make import plan_on_map

    start_xy, goal_xy = _xy(start, "--start"), _xy(goal, "--goal")
    plan = plan_on_map(map_dir, start_xy, goal_xy, PlannerParams(algorithm=algorithm, allow_unknown=allow_unknown,
                                                                 unknown_clearance_m=unknown_clearance))
    from costmap.make import stored_choice
    from costmap.store import MapSource, read_meta

    typer.echo(stored_choice(MapSource(**read_meta(map_dir).get("source", {}))).describe()
               + " (start and goal are in this frame)")
    typer.echo(f"path length {plan.length_m:.2f} m, cost {plan.cost:.0f}, {len(plan.x)} waypoints, "
               f"highest cell cost {plan.max_cell_cost} ({plan.algorithm}, {plan.expanded} cells expanded)")
    layout = MapLayout(map_dir)
    typer.echo(f"wrote {layout.path_csv} and {layout.plan_png}")


def _pct(value: float | None) -> str:
    return "n/a" if value is None else f"{100 * value:.1f}%"


def _print_scores(title: str, scores: ObstacleScores) -> None:
    typer.echo(f"{title}: {scores.seen_cells} seen cells, {scores.true_obstacle_cells} true obstacle cells, "
               f"{scores.lethal_cells} lethal")
    typer.echo(f"  recall (lethal or inscribed) {_pct(scores.recall)}, lethal only {_pct(scores.recall_lethal)}; "
               f"precision {_pct(scores.precision)}, strict {_pct(scores.precision_strict)}; "
               f"free cells kept passable {_pct(scores.free_kept)}")


def _print_path(check: PathCheck) -> None:
    verdict = "collision-free" if check.collision_free else (
        "leaves the known map" if check.first_collision is None else
        f"COLLIDES near ({check.first_collision[0]:.2f}, {check.first_collision[1]:.2f})")
    clearance = "n/a" if check.min_clearance_m is None else f"{check.min_clearance_m:.2f} m"
    typer.echo(f"  path {check.path}: {check.length_m:.2f} m, {verdict} (min clearance {clearance})")


@app.command("evaluate")
@handle_errors
def evaluate_cmd(
    map_dir: MapOpt,
    truth: Annotated[Path, typer.Option("--truth", help="Simulator building folder SIM_OUT/<building>.")],
    tolerance: Annotated[float | None, typer.Option(help="A lethal cell within this distance (m) of a true "
                                                    "obstacle counts as right (default: the robot radius).")]
    = None,
    path: Annotated[list[Path] | None, typer.Option("--path", help="Path CSVs to check (default: MAP_DIR/path.csv)"
                                                    ".")] = None,
    as_json: Annotated[bool, typer.Option("--json", help="Print machine-readable JSON.")] = False,
) -> None:
    """Obstacle precision / recall where the robot saw, and path safety, against the simulator's true map.

    \b
    Example: gonogo-map evaluate --map maps/rec0 --truth sim/hall
    """
    from costmap.evaluate import evaluate_map

    result = evaluate_map(map_dir, truth, tolerance_m=tolerance, paths=path or None)
    if as_json:
        typer.echo(json.dumps(result.to_dict(), indent=2))
        return
    typer.echo(f"recording {result.recording} vs {result.truth} (tolerance {result.tolerance_m:.2f} m, "
               f"robot radius {result.robot_radius_m:.2f} m)")
    used = (f"map-frame poses from {result.pose_source}" if result.poses == "map"
            else "odometry poses" + (" (no localisation in the recording)" if result.pose_source == "odometry" else ""))
    _print_scores(f"as built, at the poses used ({used})", result.as_built)
    for check in result.paths:
        _print_path(check)
    if not result.paths:
        typer.echo("  paths: none checked (no path.csv)")
    if result.true_poses is not None:
        what = "localisation error" if result.poses == "map" else "odometry drift"
        drift = (f"{what} up to {result.drift_max_m:.2f} m, {result.drift_final_m:.2f} m at the end"
                 if result.drift_max_m is not None and result.drift_final_m is not None else "")
        _print_scores(f"true poses ({result.frames_matched} frames; {drift})", result.true_poses)
        if result.true_pose_path is not None:
            _print_path(result.true_pose_path)
    typer.echo(f"wrote {MapLayout(map_dir).evaluation_json}")


def _register_live() -> None:
    from costmap.cli_live import register

    register(app)


_register_live()
