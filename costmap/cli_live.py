"""`gonogo-map live`: run a model over a bag or MCAP as a robot would while driving."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, console, handle_errors, make_progress

if TYPE_CHECKING:
    LivePoseSource = str
else:  # costmap.live.localisation.LIVE_POSE_SOURCES (ingest's --pose-source without a trajectory file)
    LivePoseSource = choices("LivePoseSource", ("auto", "tf", "amcl", "odometry"))


def register(app: typer.Typer) -> None:
    """Add the ``live`` command to the ``gonogo-map`` app."""

    @app.command("live")
    @handle_errors
    def live(
        source: Annotated[Path, typer.Argument(help="A .bag, ROS2 bag folder, .db3 or .mcap (an .mcap may still "
                                               "be being written: --follow).")],
        model: Annotated[list[Path], typer.Option("--model", help="An exported model (.onnx, .pt2: `gonogo-train "
                                                  "export`) or a training run folder (RUN_DIR); repeat it with "
                                                  "each seed's run folder for their seed ensemble.")],
        out: Annotated[Path, typer.Option("--out", help="Output folder: costmap (map_server), live.parquet, "
                                          "live.mcap, live.json.")],
        variant: Annotated[str, typer.Option(help="Variant of a run folder.")] = "fc-RDF",
        follow: Annotated[bool, typer.Option("--follow", help="Keep reading an MCAP file that is still being "
                                             "written until it stops growing for --idle-timeout.")] = False,
        idle_timeout: Annotated[float, typer.Option(help="--follow: stop when the file has not grown for this "
                                                    "many seconds.", min=0.1)] = 5.0,
        map_every: Annotated[float, typer.Option(help="Write the costmap (map_server files, the MCAP's grid) every "
                                                 "this many seconds of the stream.", min=0.1)] = 10.0,
        threshold: Annotated[float | None, typer.Option(help="p_go below this is NO GO (default: the model's "
                                                        "threshold).")] = None,
        resolution: Annotated[float, typer.Option(help="Cell size (m).")] = 0.05,
        camera_topic: Annotated[str | None, typer.Option(help="Camera topic (default: the only one, or for an "
                                                         "MCAP the first seen).")] = None,
        odom_topic: Annotated[str | None, typer.Option(help="Odometry topic (default: as for the camera).")]
        = None,
        dataset: Annotated[Path | None, typer.Option("--dataset", "-d", help="A run folder's dataset, if it moved (its "
                                                     "input contract comes from it).")] = None,
        calibration_frames: Annotated[int, typer.Option(help="A calibrated variant of a run folder: auto-positive "
                                                        "frames to see before calibrating online.")] = 30,
        check_frames: Annotated[int, typer.Option(help="Warn when, over this many first frames, the model calls most "
                                                  "of the frames the robot drives steadily forward NO GO, or "
                                                  "every frame one class (0: no check).", min=0)] = 30,
        threads: Annotated[int, typer.Option(help="Threads of the model's runtime (0: its default).", min=0)] = 0,
        foxglove: Annotated[bool, typer.Option("--mcap/--no-mcap", help="Write live.mcap for Foxglove.")] = True,
        force: Annotated[bool, typer.Option(help="Overwrite an --out that holds another log's costmap.")] = False,
        pose_source: Annotated[LivePoseSource, typer.Option(
            "--pose-source", help="Map-frame poses from: auto (tf, else amcl: what arrived before the first frame), "
                                  "tf (map -> odom on /tf), amcl (/amcl_pose), odometry (none).")] = "auto",
        max_pose_std: Annotated[float, typer.Option(help="Frames whose localisation std (the /amcl_pose covariance) "
                                                    "exceeds this (m) are placed by odometry from the last sure "
                                                    "pose (left off the costmap after 10 s); counted and said.",
                                                    min=0.0)] = 0.10,
    ) -> None:
        """Classify each sampled frame as it arrives and grow the costmap, as a robot would while driving.

        \b
        Example: gonogo-map live sim/hall/rec_000.bag --model fc-RDF.onnx --out live/rec0
                 gonogo-map live /data/recording.mcap --model runs/demo --out live/now --follow
                 gonogo-map live sim/hall/rec_000.bag --model runs/s0 --model runs/s1 --out live/ens
        """
        from costmap.live.folder import LiveRequest, live_to_folder
        from costmap.live.messages import LivePrediction
        from costmap.live.runner import LiveOptions, describe_summary

        req = LiveRequest(source=source, model=model[0], ensemble=tuple(model[1:]), out=out, variant=variant,
                          dataset=dataset, follow=follow,
                          idle_s=idle_timeout, camera_topic=camera_topic, odom_topic=odom_topic,
                          calibration_frames=calibration_frames, threads=threads, foxglove=foxglove, force=force,
                          options=LiveOptions(threshold=threshold, resolution=resolution, map_every_s=map_every,
                                              check_frames=check_frames, pose_source=pose_source,
                                              max_pose_std=max_pose_std))
        with make_progress() as progress:
            task = progress.add_task(f"live {source.name}", total=None, info="")

            def on_prediction(p: LivePrediction) -> None:
                progress.update(task, advance=1, info=f"p_go {p.p_go:.2f} {'GO' if p.go else 'NO GO'}, "
                                f"{p.latency_s * 1e3:.0f} ms")

            def on_event(line: str) -> None:
                console.print(line, highlight=False)

            summary, layout = live_to_folder(req, on_prediction=on_prediction, on_event=on_event)
        for line in describe_summary(summary):
            typer.echo(line)
        wrote = [p.name for p in (layout.costmap_yaml, layout.live_parquet, layout.live_mcap, layout.live_json)
                 if p.is_file() and (foxglove or p != layout.live_mcap)]
        typer.echo(f"wrote {', '.join(wrote) or 'nothing'} in {layout.root}")
