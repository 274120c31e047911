"""The library behind `gonogo-map`: one function per command.

- :func:`make_costmap`: a recording + a trained model -> ``MAP_DIR`` (predictions streamed in chunks, costmap,
  map_server files, picture, a plan from the first to the goal pose, optionally the replay animation).
- :func:`plan_on_map`: plan on a stored costmap, write ``path.csv`` and ``plan.png``.
- :func:`costmap.evaluate.evaluate_map`: compare with the simulator's truth.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, replace
from datetime import UTC, datetime
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from costmap.build import Costmap, CostmapParams, Trajectory, build_costmap, geometry_for
from costmap.errors import CostmapError, MapFormatError
from costmap.planner import Plan, PlannerParams, plan_path, plan_with_fallback
from costmap.poses import DEFAULT_MAX_POSE_STD_M, ODOM, ODOMETRY_POSES, PoseChoice, load_posed_frames
from costmap.predict import GoClassifier, load_model, model_runs, predict_trajectory
from costmap.render import render_costmap
from costmap.replay import ReplayResult, replay
from costmap.store import MapSource, load_map, read_meta, save_map
from pipeline import __version__
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.images import write_png
from pipeline.dataset.manifest import read_recordings
from schemas.digest import canonical_sha256
from schemas.io import write_csv
from schemas.layout import DatasetLayout, MapLayout, RunLayout
from schemas.tables import PLAN_PATH

Progress = Callable[[str, int], None]  # (stage, frames done since the last call)
Stage = Callable[[str, int], None]  # (stage, total frames): a stage starts


@dataclass(frozen=True)
class Hooks:
    """Progress callbacks (the CLI wires them to a progress bar)."""

    stage: Stage | None = None
    advance: Progress | None = None


@dataclass(frozen=True)
class RecordingRef:
    recording_id: str
    name: str
    building: str


@dataclass(frozen=True)
class CostmapRun:
    """What :func:`make_costmap` did."""

    layout: MapLayout
    costmap: Costmap
    trajectory: Trajectory
    p_go: npt.NDArray[np.float64]
    source: MapSource
    plan: Plan | None
    plan_error: str | None
    replay: ReplayResult | None
    skipped: bool = False
    plan_note: str | None = None  # e.g. the plan had to cross unknown space
    poses: PoseChoice = ODOMETRY_POSES  # which poses the costmap was drawn at


def resolve_recording(layout: DatasetLayout, recording: str) -> RecordingRef:
    """Find a recording by ``recording_id`` or by ``name`` (the source file/folder name).

    Raises:
        CostmapError: no such recording, or the name is ambiguous.
    """
    table = read_recordings(layout)
    rows = table.select(["recording_id", "name", "building"]).to_pylist()
    by_id = [r for r in rows if r["recording_id"] == recording]
    matches = by_id or [r for r in rows if r["name"] == recording]
    if not matches:
        known = ", ".join(f"{r['recording_id']} ({r['name']})" for r in rows[:6])
        raise CostmapError(f"recording {recording!r}", f"not in the dataset (have: {known or 'none'})",
                           "pass a recording_id or a source file name from `gonogo-data status`")
    if len(matches) > 1:
        ids = ", ".join(f"{r['recording_id']} ({r['building']})" for r in matches)
        raise CostmapError(f"recording {recording!r}", f"the name matches several recordings: {ids}",
                           "pass the recording_id instead")
    r = matches[0]
    return RecordingRef(str(r["recording_id"]), str(r["name"]), str(r["building"]))


def load_trajectory(layout: DatasetLayout, recording_id: str, poses: str = "auto") -> Trajectory:
    """The recording's unflipped frames with poses (map frame when it has them, see :mod:`costmap.poses`)."""
    return load_posed_trajectory(layout, recording_id, poses)[0]


def load_posed_trajectory(layout: DatasetLayout, recording_id: str, poses: str = "auto",
                          max_pose_std: float | None = DEFAULT_MAX_POSE_STD_M) -> tuple[Trajectory, PoseChoice]:
    """The recording's unflipped frames with poses in time order, and which poses they are (frames the
    localiser was unsure of left out: :func:`costmap.poses.load_posed_frames`)."""
    frames, choice = load_posed_frames(layout, recording_id, poses, max_pose_std)
    return Trajectory.from_frames(frames), choice


def _advancer(hooks: Hooks, stage: str) -> Callable[[int], None] | None:
    advance = hooks.advance
    if advance is None:
        return None
    return lambda k: advance(stage, k)


def _fingerprint(parts: dict[str, Any]) -> str:
    return canonical_sha256(parts, length=16)


def _checkpoint_stamp(run_dir: Path, variant: str) -> str:
    ckpt = RunLayout(run_dir).checkpoint(variant)
    try:
        st = ckpt.stat()
    except OSError:
        return "missing"
    return f"{st.st_size}:{st.st_mtime_ns}"


def render_map_png(path: Path, costmap: Costmap, trajectory: Trajectory, p_go: npt.NDArray[np.float64],
                   plan: Plan | None = None, start: tuple[float, float] | None = None,
                   goal: tuple[float, float] | None = None, title: str = "") -> None:
    """Draw a costmap with the trajectory, the NO GO detections and optionally a plan, as PNG."""
    params = costmap.params
    nogo = p_go < params.decision_threshold
    dx, dy = params.detection_points(trajectory.x[nogo], trajectory.y[nogo], trajectory.yaw[nogo])
    rgb = render_costmap(costmap.costs, costmap.geometry, trajectory=(trajectory.x, trajectory.y),
                         detections=(dx, dy), path=(plan.x, plan.y) if plan else None,
                         start=start if start is not None else (float(trajectory.x[0]), float(trajectory.y[0])),
                         goal=goal, title=title)
    write_png(path, rgb)


def write_plan(layout: MapLayout, plan: Plan) -> None:
    """``path.csv`` (table ``plan_path``)."""
    write_csv(PLAN_PATH, PLAN_PATH.from_columns({
        "index": np.arange(len(plan.x), dtype=np.int32), "x_m": plan.x, "y_m": plan.y,
        "cost": plan.cell_costs.astype(np.int32)}), layout.path_csv)


def make_costmap(dataset: Path, recording: str, out: Path, *, model_run: Path | Sequence[Path] | None = None,
                 variant: str = "fc-RDF", classifier: GoClassifier | None = None,
                 params: CostmapParams | None = None, planner: PlannerParams | None = None,
                 goal: tuple[float, float] | None = None, with_replay: bool = False,
                 replay_every: int | None = None, device: str | None = None, chunk_size: int = 256,
                 batch_size: int = 64, force: bool = False, hooks: Hooks | None = None,
                 poses: str = "auto", max_pose_std: float | None = DEFAULT_MAX_POSE_STD_M) -> CostmapRun:
    """Run a model over a recording and write its costmap folder.

    Args:
        dataset: the dataset directory.
        recording: a recording_id or source file name.
        out: ``MAP_DIR``.
        model_run: the training run (``RUN_DIR``), or two or more runs for their seed ensemble (the mean logit of
            each run's ``variant``; recorded as ``ens-<variant>``); or pass ``classifier`` directly.
        variant: which trained variant.
        classifier: an already loaded model (then ``model_run`` is only recorded).
        params: costmap parameters.
        planner: planner parameters of the plan (default: observed cells only); the replay plans through
            unknown space.
        goal: plan goal (default: the trajectory's last pose).
        with_replay: also write ``replay.gif``.
        replay_every: re-plan every this many frames in the replay.
        device: ``cpu`` / ``cuda`` / None for the model.
        chunk_size: frames loaded at once.
        batch_size: frames per forward pass.
        force: rebuild even when ``out`` already holds this exact costmap.
        hooks: progress callbacks.
        poses: ``auto`` (map-frame poses when the recording has them), ``map`` or ``odometry``
            (:mod:`costmap.poses`).
        max_pose_std: in the map frame, leave out frames localised with a larger std (metres; None keeps all).

    Raises:
        CostmapError: unknown recording, no poses, no model, or ``out`` holds another recording's costmap.
    """
    params = params or CostmapParams()
    planner = planner or PlannerParams(allow_unknown=False)
    hooks = hooks or Hooks()
    layout = open_dataset(dataset)
    ref = resolve_recording(layout, recording)
    runs = model_runs(model_run) if model_run is not None else ()
    if classifier is None and not runs:
        raise CostmapError("model", "no model given", "pass --model RUN_DIR")
    resolved = [str(r.resolve()) for r in runs]
    stamps = [_checkpoint_stamp(r, variant) for r in runs]
    one = len(runs) == 1  # one run keeps the fingerprint it always had
    inputs = {"recording_id": ref.recording_id, "variant": variant, "params": params.to_dict(),
              "model": (resolved[0] if one else resolved) if runs else None,
              "checkpoint": (stamps[0] if one else stamps) if runs else None,
              "goal": goal, "planner": asdict(planner), "replay": with_replay, "replay_every": replay_every,
              "poses": poses, "max_pose_std": max_pose_std}
    fingerprint = _fingerprint(inputs)
    map_layout = MapLayout(out)
    if map_layout.meta_json.exists():
        try:
            old = read_meta(out)
        except MapFormatError:
            old = {}
        old_source = old.get("source", {}) if isinstance(old.get("source"), dict) else {}
        if not force and old_source.get("recording_id") not in (None, ref.recording_id):
            raise CostmapError(out, f"holds the costmap of another recording ({old_source.get('recording_id')})",
                               "pick another --out or pass --force")
        if (not force and classifier is None and old_source.get("inputs_fingerprint") == fingerprint
                and (not with_replay or map_layout.replay_gif.exists())):
            stored = load_map(out)
            return CostmapRun(map_layout, stored.costmap, stored.trajectory, stored.p_go, stored.source, None,
                              None, None, skipped=True, poses=stored_choice(stored.source))
    trajectory, choice = load_posed_trajectory(layout, ref.recording_id, poses, max_pose_std)
    model = classifier if classifier is not None else load_model(runs, variant, device, building=ref.building)
    shown = f"ens-{variant}" if len(runs) > 1 else variant
    if hooks.stage:
        hooks.stage("predict", len(trajectory))
    p_go = predict_trajectory(layout, trajectory, model, chunk_size=chunk_size, batch_size=batch_size,
                              on_chunk=_advancer(hooks, "predict"))
    geometry = geometry_for(trajectory, params)
    costmap = build_costmap(trajectory, p_go, params, geometry)
    source = MapSource(recording_id=ref.recording_id, recording_name=ref.name, building=ref.building,
                       dataset=str(Path(dataset).resolve()), model_run=resolved[0] if runs else None,
                       variant=shown, inputs_fingerprint=fingerprint,
                       created_at=datetime.now(UTC).isoformat(timespec="seconds"), tool_version=__version__,
                       pose_frame=choice.frame, pose_source=choice.source, pose_topic=choice.topic,
                       ensemble_runs=tuple(resolved) if len(runs) > 1 else None)
    start = (float(trajectory.x[0]), float(trajectory.y[0]))
    goal = goal or (float(trajectory.x[-1]), float(trajectory.y[-1]))
    plan, plan_note, plan_error = plan_with_fallback(costmap.costs, geometry, start, goal, planner)
    result_replay: ReplayResult | None = None
    if with_replay:
        if hooks.stage:
            hooks.stage("replay", len(trajectory))
        # while exploring, the goal usually lies in unknown space: plan optimistically through it
        result_replay = replay(trajectory, p_go, params, geometry, goal, map_layout.replay_gif,
                               replace(planner, allow_unknown=True),
                               every=replay_every,
                               on_frame=_advancer(hooks, "replay"))
    extra = {"plan": {"start": list(start), "goal": list(goal), "error": plan_error, "note": plan_note,
                      "length_m": plan.length_m if plan else None, "cost": plan.cost if plan else None},
             "replay": {"replans": result_replay.replans, "found": result_replay.found} if result_replay else None}
    save_map(out, costmap, trajectory, p_go, source, extra)
    title = f"{ref.name} ({ref.building}) {shown}"
    render_map_png(map_layout.costmap_png, costmap, trajectory, p_go, title=title)
    if plan is None:  # no stale plan from an earlier build
        map_layout.path_csv.unlink(missing_ok=True)
        map_layout.plan_png.unlink(missing_ok=True)
    else:
        write_plan(map_layout, plan)
        render_map_png(map_layout.plan_png, costmap, trajectory, p_go, plan=plan, start=start, goal=goal,
                       title=f"{title}: path {plan.length_m:.2f} m")
    return CostmapRun(map_layout, costmap, trajectory, p_go, source, plan, plan_error, result_replay,
                      plan_note=plan_note, poses=choice)


def stored_choice(source: MapSource) -> PoseChoice:
    """The poses a stored costmap was drawn at (an older costmap: the odometry frame)."""
    return PoseChoice(source.pose_frame or ODOM, source.pose_source or "odometry", source.pose_topic)


def plan_on_map(map_dir: Path, start: tuple[float, float], goal: tuple[float, float],
                planner: PlannerParams | None = None) -> Plan:
    """Plan on a stored costmap; writes ``path.csv`` and ``plan.png``.

    Raises:
        PlanError: no path (start/goal outside the map, in a lethal or inscribed cell, or no free route).
        MapFormatError: the folder is not a complete costmap.
    """
    stored = load_map(map_dir)
    plan = plan_path(stored.costmap.costs, stored.costmap.geometry, start, goal, planner)
    write_plan(stored.layout, plan)
    render_map_png(stored.layout.plan_png, stored.costmap, stored.trajectory, stored.p_go, plan=plan, start=start,
                   goal=goal, title=f"path {plan.length_m:.2f} m, cost {plan.cost:.0f}")
    return plan
