"""Every on-disk table of GoNoGo Data, defined once.

``data/README.md`` documents these tables; ``tests/schemas/test_docs.py`` keeps the two in step.
Add a column by appending a nullable :class:`Column` and bumping ``version``.
"""

from __future__ import annotations

import pyarrow as pa

from schemas.table import Column, TableSchema

AUTO_LABELS = ("positive", "unlabeled")
LENSES = ("front", "back", "plain")
SPEED_SOURCES = ("odometry_twist", "odometry_pose", "cmd_vel", "csv")
HAND_LABELS = ("go", "no_go", "unsure", "retract")
SET_LABELS = ("go", "no_go")
ROLES = ("positive", "negative")
SPLITS = ("train", "val", "test")  # val only in a split with validation buildings
LABEL_SOURCES = ("app", "import", "reattach")
TIME_BASES = ("header", "log", "video")
#: Where a recording's map-frame poses came from (``odometry``: none, the map columns are NaN).
POSE_SOURCES = ("odometry", "tf", "amcl", "trajectory")

FRAMES = TableSchema(
    name="frames",
    # 1: the odometry pose; 2: + map_x_m, map_y_m, map_yaw_rad (the localisation's pose; null in version 1 parts);
    # 3: + view_group (near-duplicate groups; null in older parts); 4: + map_std_m (how sure the localisation was)
    version=4,
    path="frames/<recording_id>.parquet",
    description="One row per sampled frame and lens, plus its horizontally flipped twin.",
    columns=(
        Column("frame_id", pa.string(), "`<recording_id>:<stamp_ns>:<lens>`, `:flip` appended for the twin"),
        Column("recording_id", pa.string(), "content-derived id of the source recording"),
        Column("building", pa.string(), "building the recording was made in"),
        Column("sample_index", pa.int32(), "position in the recording's sampled (3 fps) sequence"),
        Column("stamp_ns", pa.int64(), "the sampled source frame's time on the chosen time base", unit="ns"),
        Column("log_time_ns", pa.int64(), "the source frame's log (receive) time", unit="ns"),
        Column("source_index", pa.int64(), "index of the source frame among the camera messages / video frames"),
        Column("lens", pa.string(), "which lens the crop shows", allowed=LENSES),
        Column("flipped", pa.bool_(), "true for the mirrored twin (same image file, mirrored left-right)"),
        Column("image_path", pa.string(), "128x128 RGB PNG, relative to the dataset directory"),
        Column("speed_mps", pa.float64(), "signed forward speed, +forward/-reversing; NaN when unknown",
               unit="m/s"),
        Column("speed_source", pa.string(), "where the speed came from; null when unknown", nullable=True,
               allowed=SPEED_SOURCES),
        Column("x_m", pa.float64(), "odometry x at the frame time; NaN when unknown", unit="m"),
        Column("y_m", pa.float64(), "odometry y at the frame time; NaN when unknown", unit="m"),
        Column("yaw_rad", pa.float64(), "odometry heading at the frame time; NaN when unknown", unit="rad"),
        Column("auto_label", pa.string(), "Algorithm 1 result", allowed=AUTO_LABELS),
        # version 2: map-frame poses (recordings.pose_source says from what)
        Column("map_x_m", pa.float64(), "map-frame x at the frame time from the recording's pose source "
               "(recordings.pose_source); NaN when unknown or the source is odometry; null before version 2",
               unit="m", nullable=True),
        Column("map_y_m", pa.float64(), "map-frame y, as map_x_m", unit="m", nullable=True),
        Column("map_yaw_rad", pa.float64(), "map-frame heading, as map_x_m", unit="rad", nullable=True),
        # version 3: near-duplicate groups
        Column("view_group", pa.int32(), "near-duplicate group: the `sample_index` of the frame that represents "
               "this run of near-identical views (robot still, image unchanged within the tolerance of "
               "`pipeline.dataset.near_duplicates`); equal to `sample_index` for a representative; null before "
               "version 3",
               nullable=True),
        # version 4: the localisation's uncertainty
        Column("map_std_m", pa.float64(), "the localiser's position standard deviation at the frame (from the "
               "covariance of the log's PoseWithCovarianceStamped topic, e.g. /amcl_pose: sqrt of the larger of its "
               "x and y variances; the larger of the two updates around the frame); NaN when the log reports none; "
               "null before version 4", unit="m", nullable=True),
    ),
)

RECORDINGS = TableSchema(
    name="recordings",
    # 4: + pose_source, pose_topic, pose_frames_missing, pose_jumps (map-frame poses)
    version=4,
    path="recordings.parquet",
    description="One row per ingested source recording, with the parameters used to ingest it.",
    columns=(
        Column("recording_id", pa.string(), "content-derived id (see data/README.md)"),
        Column("path", pa.string(), "source path as given at ingest time"),
        Column("name", pa.string(), "source file or folder name (a key for `labels import`)"),
        Column("size_bytes", pa.int64(), "total size of the source files", unit="B"),
        Column("fingerprint", pa.string(), "hash of the source content used for the id"),
        Column("format", pa.string(), "rosbag1, rosbag2-sqlite3, rosbag2-mcap, mcap-ros1, mcap-ros2, video"),
        Column("camera_topic", pa.string(), "camera topic (or the video file name)"),
        Column("camera_type", pa.string(), "camera message type"),
        Column("motion_topic", pa.string(), "motion topic (or the odometry file)"),
        Column("motion_type", pa.string(), "motion message type"),
        Column("camera_messages", pa.int64(), "number of camera messages / video frames"),
        Column("motion_messages", pa.int64(), "number of motion messages"),
        Column("duration_s", pa.float64(), "camera duration", unit="s"),
        Column("time_base", pa.string(), "time base of stamp_ns", allowed=TIME_BASES),
        Column("header_log_offset_s", pa.float64(), "median(log time - header stamp) of camera messages; NaN if n/a",
               unit="s"),
        Column("camera_profile", pa.string(), "crop profile (theta-s-1280, theta-s-1920, dual-fisheye, plain)"),
        Column("lens", pa.string(), "lens cropped", allowed=LENSES),
        Column("image_size", pa.int32(), "side of the square output images", unit="px"),
        Column("fps", pa.float64(), "target sampling rate (--fps)", unit="Hz"),
        Column("camera_hz", pa.float64(), "the camera's own rate, fitted to its stamps; null before version 3",
               unit="Hz", nullable=True),
        Column("sample_hz", pa.float64(), "rate of the sampled sequence (the camera's own when it is slower than "
               "1.5 x fps); null before version 3", unit="Hz", nullable=True),
        Column("sampling_mode", pa.string(), "native (every camera frame a sample) or grid (down to fps); null "
               "before version 3", nullable=True),
        Column("v_th", pa.float64(), "Algorithm 1 speed threshold", unit="m/s"),
        Column("past", pa.int32(), "Algorithm 1 frames before"),
        Column("future", pa.int32(), "Algorithm 1 frames after"),
        Column("building", pa.string(), "building name"),
        Column("frames", pa.int64(), "sampled frames (unflipped)"),
        Column("auto_positive", pa.int64(), "sampled frames labelled positive (unflipped)"),
        Column("ingested_at", pa.string(), "UTC ISO 8601 time of ingest"),
        Column("tool_version", pa.string(), "gonogo-data version that ingested it"),
        Column("params", pa.string(), "JSON of every ingest parameter (topics, crop, sampling, Algorithm 1, "
               "odometry options); a re-ingest with equal params and content is a no-op", nullable=True),
        Column("pose_source", pa.string(), "where the frames' map-frame poses came from (`odometry`: none, map "
               "columns NaN); null before version 4", nullable=True, allowed=POSE_SOURCES),
        Column("pose_topic", pa.string(), "the localisation's topic or file (`/tf map->odom`, `/amcl_pose`, a TUM "
               "file name); null for odometry and before version 4", nullable=True),
        Column("pose_frames_missing", pa.int64(), "sampled frames (unflipped) without a map-frame pose (a "
               "localisation gap, or outside its time span); null before version 4", nullable=True),
        Column("pose_jumps", pa.int64(), "jumps of the map -> odom correction between two updates (not "
               "interpolated across); null before version 4", nullable=True),
    ),
)

POSITIVES = TableSchema(
    name="positives",
    version=1,
    path="sets/<split>/positives.parquet",
    description="The seeded order of auto-positive frames of a split (`train`, `val` or `test`; unflipped ids; "
    "never a frame of a calibration part); the first N not rejected are the set.",
    columns=(
        Column("rank", pa.int32(), "position in the seeded order"),
        Column("frame_id", pa.string(), "unflipped frame id"),
        Column("building", pa.string(), "building of the frame"),
    ),
)

CANDIDATES = TableSchema(
    name="candidates",
    version=2,
    path="sets/<split>/candidates.parquet",
    description="The queue of negative candidates (unlabelled frames, unflipped ids; never a frame of a "
    "calibration part), in labelling order: a prefix of the seeded order, or (train only, `gonogo-train rank "
    "--order anomaly|model`) every unlabelled frame ranked by a model's score, highest first.",
    columns=(
        Column("rank", pa.int32(), "position in the queue (the labelling order)"),
        *POSITIVES.columns[1:],
        Column("score", pa.float64(), "the ranking model's score (anomaly score A, or P(NO GO)); null in the "
               "seeded order (version 1 files have no such column and read as null)", nullable=True),
    ),
)

LABELED = TableSchema(
    name="labeled",
    version=1,
    path="sets/<split>/labeled.parquet",
    description="The materialised training/validation/evaluation set of a split: positives and hand NO GO frames.",
    columns=(
        Column("frame_id", pa.string(), "unflipped frame id"),
        Column("recording_id", pa.string(), "recording of the frame"),
        Column("building", pa.string(), "building of the frame"),
        Column("stamp_ns", pa.int64(), "frame time", unit="ns"),
        Column("image_path", pa.string(), "PNG relative to the dataset directory"),
        Column("label", pa.string(), "class: go (positive class) or no_go", allowed=SET_LABELS),
        Column("role", pa.string(), "positive (auto-positive) or negative (hand NO GO)", allowed=ROLES),
        Column("annotator", pa.string(), "primary annotator whose labels were used; null for unreviewed positives",
               nullable=True),
        Column("split_fingerprint", pa.string(), "fingerprint of split.json"),
        Column("labels_fingerprint", pa.string(), "fingerprint of the label snapshot"),
    ),
)

GAN_POOL = TableSchema(
    name="gan_pool",
    version=1,
    path="sets/train/gan_pool.parquet",
    description="Every auto-positive frame of the train split, flipped twins included: the GAN's training data.",
    columns=(
        Column("frame_id", pa.string(), "frame id (flipped twins end in :flip)"),
        Column("recording_id", pa.string(), "recording of the frame"),
        Column("building", pa.string(), "building of the frame"),
        Column("image_path", pa.string(), "PNG relative to the dataset directory"),
        Column("flipped", pa.bool_(), "mirror the image left-right when loading"),
        Column("split_fingerprint", pa.string(), "fingerprint of split.json"),
    ),
)

LABEL_EXPORT = TableSchema(
    name="label_export",
    version=2,
    path="(any path given to `labels export`, .csv or .parquet)",
    description="Current labels (or with --events, every event) exported from labels.sqlite.",
    columns=(
        Column("event_id", pa.int64(), "event id in labels.sqlite"),
        Column("frame_id", pa.string(), "unflipped frame id"),
        Column("label", pa.string(), "hand label", allowed=HAND_LABELS),
        Column("annotator", pa.string(), "who labelled"),
        Column("labeled_at", pa.string(), "UTC ISO 8601"),
        Column("source", pa.string(), "app, import, or reattach (moved by a re-ingest to the nearest new frame)",
               allowed=LABEL_SOURCES),
        Column("queue", pa.string(), "queue the label was given in (e.g. train/candidates); null if none",
               nullable=True),
    ),
)

TRUTH = TableSchema(
    name="truth",
    version=1,
    path="<building>/<recording>.truth.parquet (simulator output)",
    description="Simulator ground truth, one row per camera frame written to the log.",
    columns=(
        Column("frame_index", pa.int64(), "index among the camera messages written"),
        Column("stamp_ns", pa.int64(), "camera header stamp (video: time on the odometry clock)", unit="ns"),
        Column("log_time_ns", pa.int64(), "log time of the camera message", unit="ns"),
        Column("traversable", pa.bool_(), "true GO / NO GO of the front view"),
        Column("reason", pa.string(), "why NO GO (wall, door, box, furniture, person, bin, fence, cart, drop) or "
               "'clear'"),
        Column("x_m", pa.float64(), "true x in the building map frame", unit="m"),
        Column("y_m", pa.float64(), "true y in the building map frame", unit="m"),
        Column("yaw_rad", pa.float64(), "true heading in the map frame", unit="rad"),
        Column("speed_mps", pa.float64(), "true signed forward speed", unit="m/s"),
    ),
)

TABLE4 = TableSchema(
    name="table4",
    version=3,
    path="RUN_DIR/table4.parquet",
    description="The paper's Table IV on this dataset: one row per method/variant, with the paper's own figures "
    "(on its own data) for the Table IV row the variant reproduces.",
    columns=(
        Column("variant", pa.string(), "variant folder name (fc-RDF, unsup-RD, anogan-R, resnet50, ...)"),
        Column("method", pa.string(), "method family (near-unsupervised, unsupervised, AnoGAN, ResNet, trivial)"),
        Column("features", pa.string(), "features used (R, D, F, R+D, ...)"),
        Column("accuracy", pa.float64(), "test accuracy"),
        Column("precision", pa.float64(), "precision of GO"),
        Column("recall", pa.float64(), "recall of GO"),
        Column("f1", pa.float64(), "F1 of GO"),
        Column("recall_go", pa.float64(), "recall of the GO class"),
        Column("recall_no_go", pa.float64(), "recall of the NO GO class"),
        Column("auroc", pa.float64(), "AUROC of the score; null when not applicable", nullable=True),
        Column("hz_batch1", pa.float64(), "frames per second at batch 1", unit="Hz", nullable=True),
        Column("hz_batched", pa.float64(), "frames per second batched", unit="Hz", nullable=True),
        Column("peak_mem_mb", pa.float64(), "peak memory of the pipeline", unit="MB", nullable=True),
        Column("n_test", pa.int64(), "number of test images scored"),
        Column("paper_accuracy", pa.float64(), "the paper's Table IV accuracy (fraction; on the paper's own data); "
               "null when the variant has no Table IV row", nullable=True),
        Column("notes", pa.string(), "caveats: subset sizes, steps, random init, ...", nullable=True),
        Column("paper_recall", pa.float64(), "the paper's Table IV recall of GO (fraction); null as above; "
               "since version 2", nullable=True),
        Column("paper_precision", pa.float64(), "the paper's Table IV precision of GO (fraction); null as above; "
               "since version 2", nullable=True),
        Column("paper_f1", pa.float64(), "the paper's Table IV F1 of GO (fraction); null as above; since version 2",
               nullable=True),
        Column("paper_hz", pa.float64(), "the paper's Table IV frame rate (a GeForce GTX TITAN X); null as above; "
               "since version 2", unit="Hz", nullable=True),
        Column("paper_mb", pa.float64(), "the paper's Table IV memory (a GeForce GTX TITAN X); null as above; "
               "since version 2", unit="MB", nullable=True),
        Column("paper_row", pa.string(), "the Table IV row the variant reproduces (e.g. `GONet near-unsupervised: "
               "R+D+F`); null when it has none (`trivial`); since version 2", nullable=True),
        Column("chance_flag", pa.string(), "the held-out buildings on which the variant is no better than chance "
               "(AUROC < 0.5, one class for >= 95 % of the frames, or a ranking inverted against the hold-out "
               "recording), e.g. `CHANCE: val building_d AUROC 0.016`; null when none; since version 3",
               nullable=True),
    ),
)

SWEEP_METRICS = ("accuracy", "recall_go", "recall_no_go", "precision", "f1", "auroc", "hz_batch1", "hz_batched",
                 "peak_mem_mb")

TABLE4_SWEEP = TableSchema(
    name="table4_sweep",
    version=1,
    path="RUN_DIR/table4.parquet of a sweep (gonogo-train sweep; the seeds' own runs are RUN_DIR/seed-K/)",
    description="Table IV over seeds: one row per variant and metric, aggregated over the seeds' "
    "`seed-K/<variant>/metrics.json`, with the paper's figure for that metric beside ours. No best seed.",
    columns=(
        Column("variant", pa.string(), "variant folder name (fc-RDF, unsup-RD, ...)"),
        Column("method", pa.string(), "method family (near-unsupervised, unsupervised, AnoGAN, ResNet, trivial)"),
        Column("features", pa.string(), "features used (R, D, F, R+D, ...)"),
        Column("metric", pa.string(), "which metric of the `table4` columns this row aggregates",
               allowed=SWEEP_METRICS),
        Column("n", pa.int64(), "number of seeds with a value for this variant and metric"),
        Column("seeds", pa.string(), "those seeds, comma-separated in sweep order"),
        Column("mean", pa.float64(), "mean over the n seeds"),
        Column("std", pa.float64(), "sample standard deviation over the n seeds (ddof = 1); null when n < 2",
               nullable=True),
        Column("min", pa.float64(), "smallest value over the n seeds"),
        Column("max", pa.float64(), "largest value over the n seeds"),
        Column("paper_value", pa.float64(), "the paper's Table IV figure for this metric (fraction, Hz or MB; on "
               "the paper's own data); null when the paper has none (recall of NO GO, AUROC, batched Hz) or the "
               "variant has no Table IV row", nullable=True),
        Column("paper_row", pa.string(), "the Table IV row the variant reproduces; null when it has none",
               nullable=True),
    ),
)

PLAN_PATH = TableSchema(
    name="plan_path",
    version=1,
    path="MAP_DIR/path.csv",
    description="A planned path on a costmap, one row per waypoint.",
    columns=(
        Column("index", pa.int32(), "waypoint index from start"),
        Column("x_m", pa.float64(), "x in the map frame", unit="m"),
        Column("y_m", pa.float64(), "y in the map frame", unit="m"),
        Column("cost", pa.int32(), "costmap cost of the cell (0-254)"),
    ),
)

MAP_PREDICTIONS = TableSchema(
    name="map_predictions",
    version=1,
    path="MAP_DIR/predictions.parquet",
    description="The classifier's output per frame a costmap was built from, in time order.",
    columns=(
        Column("frame_id", pa.string(), "unflipped frame id"),
        Column("stamp_ns", pa.int64(), "frame time", unit="ns"),
        Column("x_m", pa.float64(), "odometry x of the robot", unit="m"),
        Column("y_m", pa.float64(), "odometry y of the robot", unit="m"),
        Column("yaw_rad", pa.float64(), "heading of the view in the odometry frame (robot yaw + lens offset)",
               unit="rad"),
        Column("p_go", pa.float64(), "predicted probability of GO"),
        Column("go", pa.bool_(), "p_go >= the costmap's decision threshold"),
    ),
)

EVAL_PREDICTIONS = TableSchema(
    name="eval_predictions",
    version=1,
    path="RUN_DIR/<variant>/predictions.parquet (written by `gonogo-train evaluate` for every FC and unsupervised "
    "variant)",
    description="A variant's score for every frame it was evaluated on (the test and val labeled sets) and, for an "
    "uncalibrated FC or unsupervised variant, for every frame of each evaluated building's calibration part (no "
    "label read there): what seed "
    "ensembles and new label-free cut rules are computed from without running the models again.",
    columns=(
        Column("frame_id", pa.string(), "frame id (`:flip` for a flipped twin)"),
        Column("split", pa.string(), "`test` or `val` (a labeled set), or `calibration` (the building's calibration "
               "part, unlabelled)", allowed=("test", "val", "calibration")),
        Column("building", pa.string(), "the frame's building"),
        Column("go", pa.bool_(), "the label (GO true); null in the calibration part", nullable=True),
        Column("auto_positive", pa.bool_(), "Algorithm 1 called the frame positive"),
        Column("score", pa.float64(), "higher means GO: the FC layer's logit, or -A for an unsupervised variant "
               "((a_th - A) / scale with its building's own a_th where it is calibrated; -A_own, against the "
               "building's own GO views, for an `unsup-*-own` twin)"),
        Column("pred", pa.bool_(), "the variant's call at its own cut (GO true); null in the calibration part",
               nullable=True),
    ),
)

EXPORT_LABEL_SOURCES = ("algorithm1", "hand")
FRAME_PARTS = ("evaluation", "calibration", "guard")
EXPORT_SPLITS = (*SPLITS, "unsplit")
_EXPORT_FRAME_COLUMNS = (
    Column("frame_id", pa.string(), "frame id (`:flip` for a flipped twin, exported with --flipped only)"),
    Column("recording_id", pa.string(), "content-derived id of the source recording"),
    Column("recording", pa.string(), "the source's file or folder name (recordings `name`)"),
    Column("building", pa.string(), "building the recording was made in"),
    Column("split", pa.string(), "split of the frame's building; `unsplit` without a split or for a building "
           "added since", allowed=EXPORT_SPLITS),
)

HF_EXPORT = TableSchema(
    name="hf_export",
    version=1,
    path="OUT/data/<split>-<i>-of-<n>.parquet (`gonogo-data export --format hf`)",
    description="One row per exported frame: a Hugging Face `datasets` Parquet shard with the image embedded; the "
    "file's `huggingface` metadata declares `image` an `Image` and `label` a `ClassLabel`.",
    columns=(
        Column("image", pa.struct([("bytes", pa.binary()), ("path", pa.string())]),
               "the frame's RGB PNG: `bytes` and the file name `path` (Hugging Face `Image` feature)"),
        Column("label", pa.int64(), "class: 0 no_go, 1 go (Hugging Face `ClassLabel`); -1 without a class "
               "(--include all)"),
        Column("label_source", pa.string(), "where the label came from: algorithm1 (auto-positive) or hand (a "
               "person; overrides Algorithm 1); null without a label", nullable=True, allowed=EXPORT_LABEL_SOURCES),
        Column("annotator", pa.string(), "who gave the hand label; null otherwise", nullable=True),
        Column("hand_label", pa.string(), "the annotator's current label, unsure included; null without one",
               nullable=True, allowed=("go", "no_go", "unsure")),
        *_EXPORT_FRAME_COLUMNS,
        Column("part", pa.string(), "evaluation, or the calibration part (or its guard) of a validation or test "
               "building", allowed=FRAME_PARTS),
        Column("sample_index", pa.int32(), "position in the recording's sampled sequence"),
        Column("stamp_ns", pa.int64(), "the sampled source frame's time", unit="ns"),
        Column("lens", pa.string(), "which lens the crop shows", allowed=LENSES),
        Column("flipped", pa.bool_(), "true for a mirrored twin (--flipped)"),
        Column("speed_mps", pa.float64(), "signed forward speed; NaN when unknown", unit="m/s"),
        Column("speed_source", pa.string(), "where the speed came from; null when unknown", nullable=True,
               allowed=SPEED_SOURCES),
        Column("x_m", pa.float64(), "odometry x at the frame time; NaN when unknown", unit="m"),
        Column("y_m", pa.float64(), "odometry y at the frame time; NaN when unknown", unit="m"),
        Column("yaw_rad", pa.float64(), "odometry heading at the frame time; NaN when unknown", unit="rad"),
        Column("auto_label", pa.string(), "Algorithm 1 result", allowed=AUTO_LABELS),
    ),
)

IMAGEFOLDER_METADATA = TableSchema(
    name="imagefolder_metadata",
    version=1,
    path="OUT/<split>/metadata.csv (`gonogo-data export --format imagefolder`)",
    description="One row per image of a split folder; keys a label back to its frame (by `frame_id`, or by "
    "`recording_id` + `stamp_ns` after a re-ingest) for `gonogo-data labels import`.",
    columns=(
        Column("file_name", pa.string(), "the image, relative to the split folder: `<label>/<name>.png`"),
        *_EXPORT_FRAME_COLUMNS,
        Column("stamp_ns", pa.int64(), "the sampled source frame's time", unit="ns"),
        Column("label", pa.string(), "class (the image's folder)", allowed=SET_LABELS),
        Column("label_source", pa.string(), "algorithm1 or hand; `labels import` skips a row still as exported (an "
               "algorithm1 row still go, a hand row still its annotator's current label)",
               allowed=EXPORT_LABEL_SOURCES),
        Column("annotator", pa.string(), "who gave the hand label; `algorithm1` for Algorithm 1's (never taken as a "
               "person: an edited algorithm1 row is imported with --annotator)"),
    ),
)

LIVE_FRAMES = TableSchema(
    name="live_frames",
    version=1,
    path="MAP_DIR/live.parquet",
    description="Every frame `gonogo-map live` classified, in the order it did, with the latency of each step.",
    columns=(
        Column("frame_id", pa.string(), "`<source name>:<stamp_ns>:<lens>`"),
        Column("sample_index", pa.int32(), "position in the sampled sequence (the model's sample rate)"),
        Column("stamp_ns", pa.int64(), "the sampled frame's time on the source's time base", unit="ns"),
        Column("log_time_ns", pa.int64(), "the frame's log (receive) time", unit="ns"),
        Column("x_m", pa.float64(), "odometry x at the frame time; NaN when unknown", unit="m"),
        Column("y_m", pa.float64(), "odometry y at the frame time; NaN when unknown", unit="m"),
        Column("yaw_rad", pa.float64(), "heading of the view (robot yaw + lens offset); NaN when unknown",
               unit="rad"),
        Column("speed_mps", pa.float64(), "signed forward speed at the frame time; NaN when unknown", unit="m/s"),
        Column("p_go", pa.float64(), "predicted probability of GO"),
        Column("go", pa.bool_(), "p_go >= the decision threshold"),
        Column("auto_positive", pa.bool_(), "Algorithm 1 over the sampled sequence (the model's v_th, past, "
               "future)"),
        Column("calibrated", pa.bool_(), "scored with the building's own calibration (a calibrated variant, once "
               "enough auto-positives were seen)"),
        Column("read_ms", pa.float64(), "parsing the camera message and decoding its image", unit="ms"),
        Column("crop_ms", pa.float64(), "crop, mask, resize to the model's input", unit="ms"),
        Column("classify_ms", pa.float64(), "the model at batch 1", unit="ms"),
        Column("map_ms", pa.float64(), "pose at the frame time and the costmap update", unit="ms"),
        Column("latency_ms", pa.float64(), "read + crop + classify + map", unit="ms"),
    ),
)

TABLE4_BUILDINGS = TableSchema(
    name="table4_buildings",
    version=3,
    path="RUN_DIR/table4.parquet of a building-level cross-validation (gonogo-train sweep --folds K; the folds' own "
    "runs are RUN_DIR/fold-I/seed-K/)",
    description="Every held-out building's figures for each variant, cut rule, fold and seed: the rows the fold "
    "sweep's mean, sample sd, min and max over buildings are computed from. No best building or seed.",
    columns=(
        Column("variant", pa.string(), "variant folder name (fc-RDF, unsup-RD, ...)"),
        Column("method", pa.string(), "method family (near-unsupervised, unsupervised, ...)"),
        Column("rule", pa.string(), "the cut: `own` (the variant's own), `pNN` (the NN-th percentile of p(GO) over "
               "the building's calibration auto-positives), `pNN-down` (that cut only where it is below the own cut) "
               "or `modes` (between the two modes of the logits of every frame of the building's calibration part)"),
        Column("fold", pa.int64(), "the fold whose models scored the building (it never saw it)"),
        Column("seed", pa.int64(), "the training seed; -1 for a seed ensemble (`ens-<variant>`: the mean logit of the "
               "fold's models of every seed)"),
        Column("building", pa.string(), "the held-out building"),
        Column("split", pa.string(), "`test` (reported) or `val` (settings are chosen on it)", allowed=("test", "val")),
        Column("n", pa.int64(), "frames of the building's labeled set"),
        Column("n_go", pa.int64(), "GO frames among them"),
        Column("n_no_go", pa.int64(), "NO GO frames among them"),
        Column("accuracy", pa.float64(), "accuracy on the building (its GO and NO GO frames in their own numbers)"),
        Column("balanced_accuracy", pa.float64(), "the mean of the two recalls (what the accuracy would be with as "
               "many NO GO as GO frames); null with one class", nullable=True),
        Column("recall_go", pa.float64(), "recall of GO on the building"),
        Column("recall_no_go", pa.float64(), "recall of NO GO on the building"),
        Column("auroc", pa.float64(), "AUROC on the building; null with one class", nullable=True),
        Column("chance_flagged", pa.bool_(), "the chance check flagged the building for the variant at its own cut"),
        Column("no_go_encounters", pa.int64(), "how many NO GO encounters the building's NO GO frames come from (runs "
               "of one recording with no auto-positive between them, pipeline.dataset.encounters); null where not "
               "counted (a version-2 table, the trivial baseline)", nullable=True),
    ),
)

ALL_TABLES: tuple[TableSchema, ...] = (
    FRAMES, RECORDINGS, POSITIVES, CANDIDATES, LABELED, GAN_POOL, LABEL_EXPORT, TRUTH, TABLE4, TABLE4_SWEEP,
    TABLE4_BUILDINGS, EVAL_PREDICTIONS, PLAN_PATH,
    MAP_PREDICTIONS, HF_EXPORT, IMAGEFOLDER_METADATA, LIVE_FRAMES,
)

LABEL_EVENTS = TableSchema(
    name="label_events",
    version=2,
    path="labels.sqlite (table label_events)",
    description="Append-only log of label events; the current label is an annotator's latest event.",
    columns=LABEL_EXPORT.columns,
)
ALL_TABLES = (*ALL_TABLES, LABEL_EVENTS)


def sqlite_ddl(table: TableSchema) -> str:
    """``CREATE TABLE`` for a table kept in SQLite, derived from its definition."""
    types = {pa.int64(): "INTEGER", pa.int32(): "INTEGER", pa.string(): "TEXT", pa.float64(): "REAL",
             pa.bool_(): "INTEGER"}
    cols = []
    for c in table.columns:
        decl = f"{c.name} {types[c.type]}"
        if c.name == "event_id":
            decl += " PRIMARY KEY AUTOINCREMENT"
        elif not c.nullable:
            decl += " NOT NULL"
        if c.allowed:
            decl += " CHECK ({} IN ({}))".format(c.name, ", ".join(f"'{v}'" for v in c.allowed))
        cols.append(decl)
    return f"CREATE TABLE IF NOT EXISTS {table.name} (\n  " + ",\n  ".join(cols) + "\n)"
