"""The ingest engine behind `gonogo-data ingest`: robot logs -> sampled, cropped, auto-labelled frames.

Public API:

- :func:`pipeline.ingest.engine.ingest_paths` / :func:`~pipeline.ingest.engine.ingest_source` with
  :class:`~pipeline.ingest.params.IngestParams`, returning :class:`~pipeline.ingest.params.SourceResult` (both
  also importable from :mod:`pipeline.ingest.engine`);
- :func:`pipeline.ingest.sampling.sample_stream` / :class:`~pipeline.ingest.sampling.RateSampler` (sampling at any
  camera rate);
- :func:`pipeline.ingest.algorithm1.auto_labels` (GONet's Algorithm 1);
- :func:`pipeline.ingest.crop.resolve_crop` / :class:`~pipeline.ingest.crop.CropSpec` (camera profiles);
- :func:`pipeline.ingest.speed.build_track` / :func:`~pipeline.ingest.speed.motion_at` (speed and pose at frame times);
- :func:`pipeline.ingest.timebase.decide_time_base` (header vs log clock);
- :func:`pipeline.ingest.topics.choose_topics` (topics by type);
- :func:`pipeline.ingest.preview.write_preview` (contact sheet + speed trace).

Behind :mod:`~pipeline.ingest.engine`, one module per job: :mod:`~pipeline.ingest.recording` (one recording's
steps, in order), :mod:`~pipeline.ingest.stream` (the camera stream: decode threads, one PNG per sampled frame),
:mod:`~pipeline.ingest.frames` (the frames table), :mod:`~pipeline.ingest.store` (the recording's state in the
dataset: up to date, relabel, re-attach, commit) and :mod:`~pipeline.ingest.reattach` (placing hand labels).

The rules each module follows are in its docstring and, for users, in ``data/README.md`` ("Ingest").
"""
