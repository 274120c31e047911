"""Costmaps in the map frame, measured: recall and precision per pose source and NO GO projection.

For every recording of a dataset ingested from simulated logs, the costmap is built from GO / NO GO predictions
(the simulator's truth labels as predictions, which isolates the costmap from the classifier; or a trained model's,
with ``--model``), at the poses each choice gives (``auto``: the recording's map-frame poses; ``odometry``), with
each NO GO projection, then planned (first -> last pose) and evaluated by ``gonogo-map evaluate``'s library
against the simulator's true map: recall and precision at the poses used (as built) and at the true poses, and
whether the plan is collision-free in the true map. The map-frame rows come twice: with the costmap's std gate
(frames the localiser was unsure of left out, ``--max-pose-std``) and without it (``map-ungated``: every frame).

Where the false marks come from: at the true poses (no pose error) with truth labels (no classifier error), every
false lethal cell is the projection's. The study rebuilds those maps with the NO GO band placed at the *true*
obstacle distance of each frame (``oracle-depth``, from the true map) and with the band as wide as the labelling
rule (``band-rule-width``): what the depth assumption and the view cone cost, against ``band`` (today) and
``nearest`` (what one NO GO frame says). Inflation never makes a lethal cell, so it costs no precision; its cost is
free cells made impassable, reported as ``free kept``.

    python -m scripts.costmap_study --sim SIM_OUT --dataset DS --out OUT [--model RUN_DIR] [--max-pose-std M]
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
import numpy.typing as npt

from costmap.build import CostmapBuilder, CostmapParams, Trajectory, build_costmap, geometry_for
from costmap.evaluate import (
    Transform2D,
    check_points,
    evaluate_map,
    read_odom_to_map,
    score_costmap,
    seen_mask,
    truth_on_grid,
)
from costmap.make import load_posed_trajectory, write_plan
from costmap.mapio import OccupancyMap, read_map_server
from costmap.planner import PlannerParams, plan_with_fallback
from costmap.poses import DEFAULT_MAX_POSE_STD_M
from costmap.store import MapSource, save_map
from pipeline.dataset.directory import open_dataset
from pipeline.dataset.manifest import read_recordings
from schemas.io import read_parquet
from schemas.layout import DatasetLayout, SimLayout
from schemas.tables import TRUTH

F64 = npt.NDArray[np.float64]
PROJECTIONS = ("band", "nearest")


def truth_p_go(sim: SimLayout, building: str, stem: str, stamps: npt.NDArray[np.int64]) -> F64:
    """The simulator's label of each frame (nearest truth row in time) as a probability of GO: 0.95 or 0.05."""
    table = read_parquet(TRUTH, sim.truth(building, stem))
    t = table["stamp_ns"].to_numpy()
    order = np.argsort(t)
    t, go = t[order], table["traversable"].to_numpy()[order]
    j = np.clip(np.searchsorted(t, stamps), 1, len(t) - 1)
    nearest = np.where(np.abs(t[j - 1] - stamps) <= np.abs(t[j] - stamps), j - 1, j)
    return np.where(go[nearest], 0.95, 0.05)


def true_poses(sim: SimLayout, building: str, stem: str, traj: Trajectory) -> Trajectory:
    """The trajectory's frames at the simulator's true poses (nearest stamp)."""
    table = read_parquet(TRUTH, sim.truth(building, stem))
    t = table["stamp_ns"].to_numpy()
    order = np.argsort(t)
    t = t[order]
    j = np.clip(np.searchsorted(t, traj.stamp_ns), 1, len(t) - 1)
    k = np.where(np.abs(t[j - 1] - traj.stamp_ns) <= np.abs(t[j] - traj.stamp_ns), j - 1, j)
    x, y, yaw = (table[c].to_numpy()[order][k] for c in ("x_m", "y_m", "yaw_rad"))
    return Trajectory(traj.frame_id, traj.stamp_ns, x, y, yaw)


def obstacle_distance(truth: OccupancyMap, x: float, y: float, yaw: float, look_ahead: float,
                      half: float) -> float:
    """Distance ahead of the nearest true obstacle cell in the rule's rectangle (inf when none)."""
    g = truth.geometry
    rows, cols = g.rectangle_cells(x, y, yaw, (0.0, look_ahead), half)
    occ = truth.data[rows, cols] == 100
    if not occ.any():
        return math.inf
    wx, wy = g.cell_to_world(rows[occ], cols[occ])
    return float(((wx - x) * math.cos(yaw) + (wy - y) * math.sin(yaw)).min())


def oracle_costmap(traj: Trajectory, p_go: F64, params: CostmapParams, truth: OccupancyMap):  # type: ignore[no-untyped-def]
    """The band costmap with each NO GO band at the frame's true obstacle distance (needs true poses)."""
    band = replace(params, projection="band")
    builder = CostmapBuilder(geometry_for(traj, band), band)
    half_rule = params.nogo_width_m / 2
    for x, y, yaw, p in zip(traj.x, traj.y, traj.yaw, p_go, strict=True):
        if p >= params.decision_threshold:
            builder.update(float(x), float(y), float(yaw), float(p))
            continue
        d = obstacle_distance(truth, float(x), float(y), float(yaw), params.look_ahead_m, half_rule)
        if math.isfinite(d):
            rows, cols = builder.geometry.rectangle_cells(float(x), float(y), float(yaw),
                                                          (d, d + params.hit_depth_m), params.footprint_width_m / 2)
            builder.grid.hit(rows, cols)
        builder.grid.add(*builder.geometry.disc_cells(float(x), float(y), params.robot_radius_m),
                         params.log_odds.l_body)
    return builder.costmap()


def attribution(traj_true: Trajectory, p_go: F64, truth: OccupancyMap, tol: float,
                settings: dict[str, CostmapParams]) -> dict[str, dict[str, Any]]:
    """Precision / recall at the true poses for the projection variants (see the module docstring)."""
    base = CostmapParams(projection="band")
    variants = {
        "band (default: depth 0.2, p_hit 0.7)": build_costmap(traj_true, p_go, base),
        "band, depth 0.1": build_costmap(traj_true, p_go, replace(base, hit_depth_m=0.1)),
        "band, depth 0.4": build_costmap(traj_true, p_go, replace(base, hit_depth_m=0.4)),
        "band, the rule's width 0.40": build_costmap(traj_true, p_go, replace(base, footprint_width_m=0.40)),
        "band at the true obstacle distance": oracle_costmap(traj_true, p_go, base, truth),
        **{name: build_costmap(traj_true, p_go, params) for name, params in settings.items()},
    }
    out = {}
    identity = Transform2D(0.0, 0.0, 0.0)
    for name, cm in variants.items():
        obstacle, free = truth_on_grid(truth, identity, cm.geometry)
        s = score_costmap(cm.costs, cm.geometry, seen_mask(traj_true, base, cm.geometry), obstacle, free, tol)
        out[name] = {"recall": s.recall, "precision": s.precision, "free_kept": s.free_kept,
                     "lethal": s.lethal_cells, "inscribed_on_free": _inscribed_on_free(cm, free, traj_true, base)}
    return out


def variants() -> dict[str, CostmapParams]:
    """The settings chosen among on the validation buildings."""
    from costmap.grid import LogOddsParams

    out = {}
    for projection in PROJECTIONS:
        for depth in (0.1, 0.2, 0.3):
            for p_hit in (0.6, 0.7):
                out[f"{projection} depth {depth} p_hit {p_hit}"] = CostmapParams(
                    projection=projection, hit_depth_m=depth, log_odds=LogOddsParams(p_hit=p_hit))
    return out


def _scores_true(layout: DatasetLayout, sim: SimLayout, row: dict[str, Any], params: CostmapParams, tol: float,
                 classifier: Any) -> dict[str, Any]:
    """Recall / precision of a costmap at the true poses (the projection and labels alone)."""
    rid, name, building = str(row["recording_id"]), str(row["name"]), str(row["building"])
    stem = name.split(".")[0]
    traj, _ = load_posed_trajectory(layout, rid, "odometry")
    p_go = _p_go(layout, sim, building, stem, traj, classifier)
    true = true_poses(sim, building, stem, traj)
    truth = read_map_server(sim.map_yaml(building))
    cm = build_costmap(true, p_go, params)
    obstacle, free = truth_on_grid(truth, Transform2D(0.0, 0.0, 0.0), cm.geometry)
    sc = score_costmap(cm.costs, cm.geometry, seen_mask(true, params, cm.geometry), obstacle, free, tol)
    return {"recall": sc.recall, "precision": sc.precision, "free_kept": sc.free_kept}


def _p_go(layout: DatasetLayout, sim: SimLayout, building: str, stem: str, traj: Trajectory,
          classifier: Any) -> F64:
    if classifier is None:
        return truth_p_go(sim, building, stem, traj.stamp_ns)
    from costmap.predict import predict_trajectory

    return predict_trajectory(layout, traj, classifier)


def choose(layout: DatasetLayout, sim: SimLayout, rows: list[dict[str, Any]], tol: float,
           classifier: Any) -> tuple[str, list[dict[str, Any]]]:
    """The setting with the best mean precision among those with mean recall >= 0.95 on these recordings."""
    table = []
    for name, params in variants().items():
        got = [_scores_true(layout, sim, r, params, tol, classifier) for r in rows]
        rec = statistics.mean(float(g["recall"]) for g in got)
        pre = statistics.mean(float(g["precision"]) for g in got)
        table.append({"setting": name, "recall": rec, "precision": pre})
        print(json.dumps(table[-1]), flush=True)
    ok = [t for t in table if t["recall"] >= 0.95] or table
    best = max(ok, key=lambda t: (t["precision"], t["recall"]))
    return str(best["setting"]), table


POSE_MODES = (("map", "auto", True), ("map-ungated", "auto", False), ("odom", "odometry", False))


def run_recording(layout: DatasetLayout, sim: SimLayout, row: dict[str, Any], out: Path, tol: float,
                  classifier: Any, settings: dict[str, CostmapParams], max_pose_std: float) -> list[dict[str, Any]]:
    """Every pose mode (map-frame poses with and without the std gate, odometry) x setting on one recording."""
    rid, name, building = str(row["recording_id"]), str(row["name"]), str(row["building"])
    stem = name.split(".")[0]
    truth = read_map_server(sim.map_yaml(building))
    rows: list[dict[str, Any]] = []
    for label, poses, gated in POSE_MODES:
        traj, choice = load_posed_trajectory(layout, rid, poses, max_pose_std if gated else None)
        p_go = _p_go(layout, sim, building, stem, traj, classifier)
        for setting, params in settings.items():
            cm = build_costmap(traj, p_go, params)
            folder = out / f"{building}-{stem}-{label}-{list(settings).index(setting)}"
            save_map(folder, cm, traj, p_go, MapSource(recording_id=rid, recording_name=name, building=building,
                                                       pose_frame=choice.frame, pose_source=choice.source))
            ends = ((float(traj.x[0]), float(traj.y[0])), (float(traj.x[-1]), float(traj.y[-1])))
            plan, note, _err = plan_with_fallback(cm.costs, cm.geometry, *ends, PlannerParams(allow_unknown=False))
            if plan is not None:
                write_plan(folder_layout(folder), plan)
            plain, plain_note, _e = plan_with_fallback(cm.costs, cm.geometry, *ends,
                                                       PlannerParams(allow_unknown=False, unknown_clearance_m=0.0))
            to_map = Transform2D(0.0, 0.0, 0.0) if choice.frame == "map" else read_odom_to_map(
                sim.odom_to_map(building), name)
            plain_check = check_points("plain", plain.x, plain.y, truth, to_map, params.robot_radius_m) \
                if plain is not None else None
            ev = evaluate_map(folder, sim.root / building, tolerance_m=tol)
            rows.append({
                "recording": f"{building}/{name}", "poses": label if choice.frame == "map" else choice.frame,
                "pose_source": choice.source, "frames_unsure": choice.frames_unsure,
                "projection": setting, "recall": ev.as_built.recall, "precision": ev.as_built.precision,
                "true_recall": ev.true_poses.recall if ev.true_poses else None,
                "true_precision": ev.true_poses.precision if ev.true_poses else None,
                "free_kept": ev.as_built.free_kept,
                "path_ok": all(p.collision_free for p in ev.paths) if ev.paths else None,
                "path_clearance_m": min(p.min_clearance_m or 0.0 for p in ev.paths) if ev.paths else None,
                "path_note": note,
                "path_ok_plain": plain_check.collision_free if plain_check is not None else None,
                "path_clearance_plain_m": plain_check.min_clearance_m if plain_check is not None else None,
                "path_note_plain": plain_note,
                "pose_error_max_m": ev.drift_max_m, "frames": len(traj)})
    traj, _ = load_posed_trajectory(layout, rid, "odometry")
    p_go = _p_go(layout, sim, building, stem, traj, classifier)
    rows.append({"recording": f"{building}/{name}", "attribution": attribution(
        true_poses(sim, building, stem, traj), p_go, truth, tol, settings)})
    return rows


def folder_layout(folder: Path):  # type: ignore[no-untyped-def]
    from schemas.layout import MapLayout

    return MapLayout(folder)


def _stats(values: list[float]) -> str:
    if not values:
        return "n/a"
    sd = statistics.pstdev(values) if len(values) > 1 else 0.0
    return f"{statistics.mean(values):.3f} +- {sd:.3f} (min {min(values):.3f})"


def summarise(rows: list[dict[str, Any]], predictions: str = "truth labels") -> list[str]:
    lines = ["| poses | setting | recall (poses used) | precision (poses used) | recall (true) | "
             "precision (true) | paths collision-free | without the unknown-space clearance | "
             "frames over --max-pose-std |",
             "|---|---|---|---|---|---|---|---|---|"]
    settings = list(dict.fromkeys(r["projection"] for r in rows if "projection" in r))
    for poses in [m[0] for m in POSE_MODES]:
        for setting in settings:
            sel = [r for r in rows if r.get("poses") == poses and r.get("projection") == setting]
            if not sel:
                continue
            ok = [r["path_ok"] for r in sel if r["path_ok"] is not None]

            def col(key: str, sel: list[dict[str, Any]] = sel) -> str:
                return _stats([float(r[key]) for r in sel if r[key] is not None])

            unsure = sum(int(r.get("frames_unsure") or 0) for r in sel)
            plain = [r["path_ok_plain"] for r in sel if r.get("path_ok_plain") is not None]
            lines.append(f"| {poses} | {setting} | {col('recall')} | {col('precision')} | {col('true_recall')} | "
                         f"{col('true_precision')} | {sum(ok)}/{len(ok)} | {sum(plain)}/{len(plain)} | {unsure} |")
    attr = [r["attribution"] for r in rows if "attribution" in r]
    if attr:
        lines += ["", f"| at true poses, {predictions} | recall | precision | free kept | lethal cells | "
                  "inscribed cells on free seen cells |", "|---|---|---|---|---|---|"]
        for name in attr[0]:
            vals = {k: [float(a[name][k]) for a in attr if a[name][k] is not None]
                    for k in ("recall", "precision", "free_kept", "lethal", "inscribed_on_free")}
            lines.append(f"| {name} | {_stats(vals['recall'])} | {_stats(vals['precision'])} | "
                         f"{_stats(vals['free_kept'])} | {statistics.mean(vals['lethal']):.0f} | "
                         f"{statistics.mean(vals['inscribed_on_free']):.0f} |")
    return lines


def _inscribed_on_free(cm: Any, free: Any, traj: Trajectory, params: CostmapParams) -> int:
    """Truly free seen cells the inflation makes impassable (inscribed, not lethal): inflation's cost."""
    from costmap.inflation import INSCRIBED_INFLATED_OBSTACLE, LETHAL_OBSTACLE

    seen = seen_mask(traj, params, cm.geometry)
    return int((seen & free & (cm.costs == INSCRIBED_INFLATED_OBSTACLE) & (cm.costs != LETHAL_OBSTACLE)).sum())


def tum_check(sim: SimLayout, building: str, stem: str, out: Path) -> dict[str, Any]:
    """A TUM file of the true poses, ingested with --trajectory: its costmap against the one at the true poses."""
    import subprocess
    import sys

    table = read_parquet(TRUTH, sim.truth(building, stem))
    tum = out / f"{building}-{stem}.true.tum"
    out.mkdir(parents=True, exist_ok=True)
    tum.write_text("".join(f"{s // 10**9}.{s % 10**9:09d} {x!r} {y!r} 0 0 0 {math.sin(a / 2)!r} {math.cos(a / 2)!r}\n"
                           for s, x, y, a in zip(*(table[c].to_pylist() for c in ("stamp_ns", "x_m", "y_m",
                                                                                  "yaw_rad")), strict=True)))
    ds = out / "tum-dataset"
    bag = sim.recording(building, stem, ".bag")
    tool = str(Path(sys.executable).parent / "gonogo-data")
    subprocess.run([tool, "ingest", str(bag), "--dataset", str(ds), "--no-preview", "--jobs", "1", "--trajectory",
                    str(tum)], check=True, capture_output=True)
    layout = open_dataset(ds)
    rid = str(read_recordings(layout)["recording_id"][0].as_py())
    traj, choice = load_posed_trajectory(layout, rid, "map")
    p_go = truth_p_go(sim, building, stem, traj.stamp_ns)
    true = true_poses(sim, building, stem, traj)
    a, b = build_costmap(traj, p_go), build_costmap(true, p_go)
    same = a.geometry == b.geometry and bool(np.array_equal(a.costs, b.costs))
    return {"recording": f"{building}/{stem}", "pose_source": choice.source, "frames": len(traj),
            "max_pose_difference_m": float(np.hypot(traj.x - true.x, traj.y - true.y).max()),
            "same_costmap": same, "cells_differing": int((a.costs != b.costs).sum()) if a.geometry == b.geometry
            else None}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim", type=Path, required=True)
    ap.add_argument("--dataset", type=Path, required=True)
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--tolerance", type=float, default=0.18)
    ap.add_argument("--model", type=Path, default=None)
    ap.add_argument("--variant", default="fc-RDF")
    ap.add_argument("--val-buildings", default="building_a,building_b",
                    help="buildings the projection's setting is chosen on (the rest are reported)")
    ap.add_argument("--max-pose-std", type=float, default=DEFAULT_MAX_POSE_STD_M,
                    help="the std gate of the map-frame rows (the ungated rows keep every frame)")
    ap.add_argument("--chosen-from", type=Path, default=None,
                    help="a JSON list of the validation table (from an earlier run) instead of computing it")
    args = ap.parse_args()
    layout = open_dataset(args.dataset)
    sim = SimLayout(args.sim)
    classifier = None
    if args.model is not None:
        from costmap.predict import load_model

        classifier = load_model(args.model, args.variant)
    val = {b for b in args.val_buildings.split(",") if b}
    recs = read_recordings(layout).sort_by("name").to_pylist()
    val_rows = [r for r in recs if r["building"] in val]
    test_rows = [r for r in recs if r["building"] not in val]
    if args.chosen_from is not None:
        table = json.loads(args.chosen_from.read_text())
        ok = [t for t in table if t["recall"] >= 0.95] or table
        chosen = str(max(ok, key=lambda t: (t["precision"], t["recall"]))["setting"])
    else:
        chosen, table = choose(layout, sim, val_rows, args.tolerance, classifier)
    print(f"chosen on {sorted(val)}: {chosen}", flush=True)
    settings = {"default (band depth 0.2 p_hit 0.7)": CostmapParams(), f"chosen: {chosen}": variants()[chosen],
                "nearest depth 0.3 p_hit 0.7": variants()["nearest depth 0.3 p_hit 0.7"]}
    rows: list[dict[str, Any]] = []
    for rec in test_rows:
        rows += run_recording(layout, sim, rec, args.out, args.tolerance, classifier, settings, args.max_pose_std)
        for r in rows[-1 - len(POSE_MODES) * len(settings):-1]:
            print(json.dumps(r), flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    tum = tum_check(sim, str(test_rows[0]["building"]), str(test_rows[0]["name"]).split(".")[0], args.out / "tum")
    print(f"TUM of the true poses: {json.dumps(tum)}")
    (args.out / "study.json").write_text(json.dumps({"validation": table, "chosen": chosen, "rows": rows,
                                                     "tum": tum}, indent=1))
    print(f"validation buildings {sorted(val)}; reported on {sorted({r['building'] for r in test_rows})}")
    print("\n".join(summarise(rows, "truth labels" if args.model is None else f"{args.variant} predictions")))


if __name__ == "__main__":
    main()
