"""`gonogo-data ingest`: robot logs -> sampled, cropped, auto-labelled frames in a dataset.

A thin layer: parse the options, call :func:`pipeline.ingest.engine.ingest_paths`, print one line per source,
then one ``summary:`` line for the whole call (see :func:`summary_line`), and exit 1 if any source failed (every
other source is still ingested).
"""

from __future__ import annotations

import dataclasses
import json
import sys
from collections import Counter
from collections.abc import Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, error_line, handle_errors
from pipeline.errors import IngestError
from schemas.safe_text import terminal_safe
from schemas.tables import POSE_SOURCES

if TYPE_CHECKING:
    from pipeline.ingest.engine import SourceResult

    CameraProfile = str
    SpeedSource = str
    Lens = str
    Executor = str
    PoseSource = str
else:  # the values of pipeline.ingest.crop.PROFILES, .topics.SPEED_SOURCES, schemas.camera.LENSES, .jobs.EXECUTORS,
    # schemas.tables.POSE_SOURCES (and auto)
    CameraProfile = choices("CameraProfile", ("auto", "theta-s-1280", "theta-s-1920", "dual-fisheye", "plain"))
    SpeedSource = choices("SpeedSource", ("odometry", "cmd_vel"))
    Lens = choices("Lens", ("front", "back"))
    Executor = choices("Executor", ("local", "dask"))
    PoseSource = choices("PoseSource", ("auto", *POSE_SOURCES))

#: The order of the statuses in the summary line.
STATUSES = ("ingested", "relabelled", "would ingest", "would relabel", "up to date", "failed")


def _parse_center(value: str | None) -> tuple[float, float] | None:
    if value is None:
        return None
    parts = [p.strip() for p in value.split(",")]
    try:
        if len(parts) != 2:
            raise ValueError(value)
        return float(parts[0]), float(parts[1])
    except ValueError as err:
        raise IngestError("--lens-center", f"{value!r} is not 'x,y' in pixels", "pass e.g. --lens-center 640,640") \
            from err


def summary_line(results: Sequence[SourceResult]) -> str:
    """One line for the whole call: recordings per status, then frames and positives.

    Frames and positives count every recording the call covered (up to date ones included), unflipped; a dry run
    gives its frame estimate ("about"). Statuses without a recording are left out, e.g.
    ``summary: 3 ingested, 1 up to date, 1 failed; 1,234 frames, 456 positive``.
    """
    counts = Counter(r.status for r in results)
    parts = [f"{counts[s]} {s}" for s in STATUSES if counts[s]]
    parts += [f"{n} {s}" for s, n in sorted(counts.items()) if s not in STATUSES]
    ok = [r for r in results if r.ok]
    frames = sum(r.frames for r in ok)
    if any(r.status.startswith("would") for r in ok):
        tail = f"about {frames:,} frames"
    else:
        tail = f"{frames:,} frames, {sum(r.positives for r in ok):,} positive"
    return f"summary: {', '.join(parts) or 'no recording'}; {tail}"


def results_json(dataset: Path, results: Sequence[SourceResult]) -> dict[str, object]:
    """``ingest --json``: every source's result and the summary's counts, for a script to read."""
    counts = Counter(r.status for r in results)
    ok = [r for r in results if r.ok]
    sources = []
    for r in results:
        row = dataclasses.asdict(r)
        row["path"] = str(r.path)
        row["warnings"] = list(r.warnings)
        sources.append(row)
    return {"dataset": str(dataset), "sources": sources,
            "summary": {"statuses": dict(sorted(counts.items())), "frames": sum(r.frames for r in ok),
                        "positives": sum(r.positives for r in ok),
                        "estimate": any(r.status.startswith("would") for r in ok)}}


def _warning_line(message: str) -> None:
    sys.stderr.write(f"warning: {terminal_safe(message)}\n")
    sys.stderr.flush()


@handle_errors
def ingest_command(
    sources: Annotated[list[Path], typer.Argument(
        help="Logs: ROS1 .bag, ROS2 bag folders or .db3, .mcap, videos (.mp4, .avi, .mkv ...) or folders "
             "searched for them.", show_default=False)],
    dataset: Annotated[Path, typer.Option("--dataset", "-d", help="Dataset directory (created if missing).")],
    camera_topic: Annotated[str | None, typer.Option(
        "--camera-topic", help="Camera topic (default: the only Image/CompressedImage topic).")] = None,
    odom_topic: Annotated[str | None, typer.Option(
        "--odom-topic", help="Motion topic: an Odometry, Twist or TwistStamped topic (default: the only Odometry "
                             "topic).")] = None,
    speed_source: Annotated[SpeedSource, typer.Option(
        "--speed-source", help="odometry: label from odometry only; cmd_vel: a log without odometry labels from "
                               "its cmd_vel topic (commanded speed: a robot pushing against a wall gets GO "
                               "labels).")] = "odometry",
    odometry: Annotated[Path | None, typer.Option(
        "--odometry", help="Odometry for a single video: a CSV or a bag holding odometry.")] = None,
    odometry_columns: Annotated[str | None, typer.Option(
        "--odometry-columns", help="CSV column mapping, e.g. 'time=t,vx=v' or 'sec=sec,nsec=nsec,vx=vx'.")] = None,
    time_offset: Annotated[float | None, typer.Option(
        "--time-offset", help="Seconds from the odometry's first message to the video's first frame.")] = None,
    fps: Annotated[float, typer.Option("--fps", help="Sampling rate of the time grid.")] = 3.0,
    camera: Annotated[CameraProfile, typer.Option(
        "--camera", help="Crop profile (auto: theta-s-* for a dual-fisheye 1280x720 / 1920x1080 frame, else "
        "plain).")] = "auto",
    lens: Annotated[Lens, typer.Option("--lens", help="Lens of a dual-fisheye camera.")] = "front",
    lens_center: Annotated[str | None, typer.Option(
        "--lens-center", help="dual-fisheye: centre 'x,y' (px, full frame) of the chosen lens.")] = None,
    lens_radius: Annotated[float | None, typer.Option(
        "--lens-radius", help="dual-fisheye: radius (px) of the chosen lens's image circle.")] = None,
    rotate: Annotated[int | None, typer.Option(
        "--rotate", help="Rotate the crop clockwise by 0, 90, 180 or 270 degrees (default: per profile).")] = None,
    image_size: Annotated[int, typer.Option("--image-size", help="Side of the square output images (px).")] = 128,
    v_th: Annotated[float, typer.Option("--v-th", help="Algorithm 1 speed threshold (m/s).")] = 0.3,
    past: Annotated[int, typer.Option("--past", help="Algorithm 1: sampled frames before.")] = 5,
    future: Annotated[int, typer.Option("--future", help="Algorithm 1: sampled frames after.")] = 3,
    max_odom_gap: Annotated[float, typer.Option(
        "--max-odom-gap", help="Longest motion gap (s) interpolated across; frames in longer gaps get NaN speed.")
    ] = 0.5,
    pose_source: Annotated[PoseSource, typer.Option(
        "--pose-source", help="Map-frame poses from: auto (the first the log has of trajectory, tf, amcl), "
                              "odometry (none), tf (map -> odom on /tf), amcl (/amcl_pose), trajectory "
                              "(--trajectory FILE).")] = "auto",
    trajectory: Annotated[Path | None, typer.Option(
        "--trajectory", help="A TUM trajectory file (t x y z qx qy qz qw, map frame, seconds on the log's "
                             "clock) of the one source given.")] = None,
    max_pose_gap: Annotated[float, typer.Option(
        "--max-pose-gap", help="Longest time (s) a localisation correction is held without an update; "
                               "frames further from one have no map-frame pose.")] = 1.0,
    building: Annotated[str | None, typer.Option(
        "--building", help="Building name (default: each source's parent folder name).")] = None,
    workers: Annotated[int, typer.Option(
        "--workers", help="Decode threads per source (0: 2 for one source at a time, else the cores divided "
                          "among the --jobs).")] = 0,
    jobs: Annotated[int, typer.Option(
        "--jobs", help="Sources ingested at once, each in its own process (0: as many as cores are free; "
                       "1: one after another in this process).")] = 0,
    executor: Annotated[Executor, typer.Option(
        "--executor", help="local: this machine (--jobs processes); dask: tasks on a dask cluster (needs "
                           "the cluster extra; a local one of --jobs workers unless --scheduler).")] = "local",
    scheduler: Annotated[str | None, typer.Option(
        "--scheduler", help="--executor dask: the address of a running dask scheduler, e.g. tcp://host:8786 "
                            "(logs and dataset on a file system every worker shares, absolute paths).")] = None,
    preview: Annotated[bool, typer.Option(
        "--preview/--no-preview", help="Write a contact sheet + speed trace per recording into DIR/figures.")
    ] = True,
    dry_run: Annotated[bool, typer.Option(
        "--dry-run", help="Show what would be ingested (topics, clock, camera profile); write nothing.")] = False,
    as_json: Annotated[bool, typer.Option(
        "--json", help="Print one JSON object (per source: status, frames, positives, topics, clock, camera, "
        "building, recording id, seconds, warnings, error; and the summary) instead of the lines.")] = False,
    force: Annotated[bool, typer.Option(
        "--force", help="Re-ingest even where hand labels cannot be re-attached to a new frame (they stay in "
        "labels.sqlite, detached; without it such a re-ingest is refused and changes nothing).")] = False,
) -> None:
    """Ingest robot logs into a GoNoGo dataset: sample, crop, auto-label (Algorithm 1), write manifests.

    Examples:
        gonogo-data ingest logs/ --dataset ds --camera theta-s-1280

        gonogo-data ingest walk.mp4 --odometry walk_odom.bag --time-offset 2.5 --dataset ds --camera plain

        gonogo-data ingest logs/ --dataset ds --jobs 4

        gonogo-data ingest /shared/logs --dataset /shared/ds --executor dask --scheduler tcp://head:8786

    \f
    Long (about 115 lines) for a reason: its typer options are its signature; the body is about 25 lines.
    """
    from pipeline.ingest.engine import IngestParams, ingest_paths

    if trajectory is not None and (len(sources) != 1 or (Path(sources[0]).is_dir() and
                                   not (Path(sources[0]) / "metadata.yaml").exists())):
        raise typer.BadParameter("--trajectory belongs to one recording: pass exactly one source log",
                                 param_hint="--trajectory")
    params = IngestParams(
        camera_topic=camera_topic, odom_topic=odom_topic, fps=fps, camera=camera, lens=lens,
        lens_center=_parse_center(lens_center), lens_radius=lens_radius, rotate=rotate, image_size=image_size,
        v_th=v_th, past=past, future=future, max_odom_gap_s=max_odom_gap, building=building, workers=workers,
        preview=preview, dry_run=dry_run, speed_source=speed_source, force=force, pose_source=pose_source,
        trajectory=trajectory.resolve() if trajectory is not None else None, max_pose_gap_s=max_pose_gap,
    )
    results = ingest_paths(
        sources, dataset, params, odometry=odometry, odometry_columns=odometry_columns,
        time_offset_s=time_offset, on_error=error_line, on_warning=_warning_line, jobs=jobs,
        executor=executor, scheduler=scheduler,
    )
    if as_json:
        typer.echo(json.dumps(results_json(dataset, results), indent=2, default=str))
    else:
        for res in results:
            if res.ok:
                typer.echo(terminal_safe(res.summary()))  # paths and building names from the file system
        typer.echo(summary_line(results))
    if any(not r.ok for r in results) or not results:
        raise typer.Exit(code=1)


def register(app: typer.Typer) -> None:
    """Add the ``ingest`` command to the ``gonogo-data`` app."""
    app.command("ingest")(ingest_command)
