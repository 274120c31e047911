"""`gonogo-map live` as one library call: a log path and a model in, a live map folder out.

:func:`live_to_folder` opens the source (:func:`~costmap.live.sources.open_live_source`), loads the model
(:func:`~costmap.live.model.load_live_model`), and runs :class:`~costmap.live.runner.LiveRunner` into the map folder
sink and (unless ``foxglove=False``) the Foxglove MCAP sink.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from datetime import UTC, datetime
from pathlib import Path

from costmap.errors import CostmapError, MapFormatError
from costmap.live.messages import LivePrediction, LiveSink, LiveSummary
from costmap.live.model import load_live_model
from costmap.live.runner import LiveOptions, LiveRunner
from costmap.live.sinks import Algorithm1, FoxgloveSink, MapFolderSink
from costmap.live.sources import open_live_source
from costmap.store import MapSource, read_meta
from pipeline import __version__
from schemas.layout import LiveLayout


@dataclass(frozen=True)
class LiveRequest:
    """Everything `gonogo-map live` was asked for."""

    source: Path
    model: Path
    out: Path
    ensemble: tuple[Path, ...] = ()  # more run folders: the seed ensemble of ``model`` and these
    variant: str = "fc-RDF"
    dataset: Path | None = None
    follow: bool = False
    idle_s: float = 5.0
    camera_topic: str | None = None
    odom_topic: str | None = None
    speed_source: str = "odometry"
    threads: int = 0
    calibration_frames: int = 30
    foxglove: bool = True
    force: bool = False
    options: LiveOptions = field(default_factory=LiveOptions)


def _check_out(out: Path, name: str, force: bool) -> None:
    layout = LiveLayout(out)
    if not layout.meta_json.exists() or force:
        return
    try:
        old = read_meta(out).get("source", {})
    except MapFormatError:
        return
    if isinstance(old, dict) and old.get("recording_name") not in (None, name):
        raise CostmapError(out, f"holds the costmap of another recording ({old.get('recording_name')})",
                           "pick another --out or pass --force")


def live_to_folder(req: LiveRequest, on_prediction: Callable[[LivePrediction], None] | None = None,
                   on_event: Callable[[str], None] | None = None) -> tuple[LiveSummary, LiveLayout]:
    """Run the live runner over ``req.source`` into ``req.out``.

    Raises:
        SourceError: the source cannot be read (a file cut short is not an error: the run keeps what it read).
        ContractError: the model's input contract does not match the source's frames.
        CostmapError: ``out`` holds another recording's costmap (without ``force``).
    """
    source = open_live_source(req.source, follow=req.follow, idle_s=req.idle_s, camera_topic=req.camera_topic,
                              odom_topic=req.odom_topic, speed_source=req.speed_source)
    _check_out(req.out, source.name, req.force)
    model = load_live_model(req.model, req.variant, dataset=req.dataset, threads=req.threads,
                            calibration_frames=req.calibration_frames, building=f"live:{source.name}",
                            ensemble=req.ensemble)
    layout = LiveLayout(Path(req.out))
    c = model.contract
    map_source = MapSource(recording_name=source.name, model_run=str(Path(req.model).resolve()),
                           variant=model.name, created_at=datetime.now(UTC).isoformat(timespec="seconds"),
                           tool_version=__version__,
                           ensemble_runs=tuple(str(Path(p).resolve()) for p in (req.model, *req.ensemble))
                           if req.ensemble else None)
    sinks: list[LiveSink] = [MapFolderSink(layout.root, map_source, Algorithm1(c.v_th, c.past, c.future),
                                           title=f"{source.name} live {model.name}")]
    if req.foxglove:
        sinks.append(FoxgloveSink(layout.live_mcap))
    runner = LiveRunner(source, model, sinks, req.options, on_prediction=on_prediction, on_event=on_event)
    return runner.run(), layout
