"""`gonogo-data simulate`: a thin command over :func:`simulator.simulate.simulate`."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Annotated

import typer

from clikit import choices, handle_errors
from schemas.camera import THETA_S_PROFILES

FORMATS = ("rosbag1", "rosbag2-sqlite3", "rosbag2-mcap", "mcap", "video")
CAMERAS = tuple(THETA_S_PROFILES)

if TYPE_CHECKING:
    LogFormat = str
    SimCamera = str
    ImageKind = str
else:
    LogFormat = choices("LogFormat", FORMATS)
    SimCamera = choices("SimCamera", CAMERAS)
    ImageKind = choices("ImageKind", ("jpeg", "raw"))  # simulator.simulate.IMAGES


def register(app: typer.Typer) -> None:
    """Add the ``simulate`` command to ``app``."""
    app.command("simulate")(simulate_command)


@handle_errors
def simulate_command(
    out: Annotated[Path, typer.Argument(help="Output folder (created; must be empty or absent).")],
    fmt: Annotated[LogFormat, typer.Option("--format", help="Log format to write.")] = (
        "rosbag1"
    ),
    buildings: Annotated[int, typer.Option("--buildings", min=1, help="Number of buildings.")] = 4,
    minutes: Annotated[float, typer.Option("--minutes", min=0.05, help="Simulated minutes per recording.")] = 4.0,
    recordings_per_building: Annotated[
        int, typer.Option("--recordings-per-building", min=1, help="Recordings per building.")
    ] = 1,
    seed: Annotated[int, typer.Option("--seed", help="Seed: the same seed gives the same logs and truth.")] = 0,
    camera: Annotated[SimCamera, typer.Option("--camera", help="THETA S at 1280x720 or 1920x1080.")] = (
        "theta-s-1280"
    ),
    image: Annotated[ImageKind, typer.Option("--image", help="jpeg (CompressedImage) or raw (Image bgr8).")] = "jpeg",
    workers: Annotated[int, typer.Option("--workers", min=1, help="Render processes.")] = 2,
    fps: Annotated[float, typer.Option("--fps", min=1.0, help="Camera rate (Hz); ingest samples 3 fps, so a 3 Hz "
                                       "camera renders a fifth of the frames for the same samples.")] = 15.0,
) -> None:
    """Simulate tele-operated robot logs in several buildings, with ground truth.

    \b
    Example:
        gonogo-data simulate demo-out/sim --format rosbag1 --buildings 4 --minutes 4 --seed 0
    """
    from simulator.simulate import SimConfig, simulate

    config = SimConfig(
        fmt=fmt,
        buildings=buildings,
        minutes=minutes,
        recordings_per_building=recordings_per_building,
        seed=seed,
        camera=camera,
        image=image,
        workers=workers,
        fps=fps,
    )
    report = simulate(out, config)
    typer.echo(report.summary())
