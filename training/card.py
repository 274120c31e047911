"""Hugging Face model cards (``RUN_DIR/<variant>/README.md``), rendered from ``model_card_template.md``.

The YAML front matter (``license``, ``library_name``, ``tags``, ``datasets``, ``metrics``, ``model-index``)
is written with ``yaml.safe_dump``, so it always parses; the ``model-index`` values are exactly those of the
variant's ``metrics.json``. The body states the data (fingerprints, counts per split and label, buildings,
Algorithm 1 parameters), the full config, the metrics, speed and memory, code version, use and limits.
"""

from __future__ import annotations

import json
import re
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
from pathlib import Path
from string import Template
from typing import TYPE_CHECKING, Any

import pyarrow.parquet as pq
import torch
import yaml

from schemas.io import atomic_write_text
from schemas.layout import DatasetLayout, RunLayout
from training.config import PROFILE_PROVENANCE, FeatureConfig, setting_choices
from training.loop import budget_cut
from training.run import read_run_info

if TYPE_CHECKING:
    from training.checkpoint import Backbone, Checkpoint

# next to this module (package data); not importlib.resources: an editable install can make `training` a
# namespace package when imported from outside the source tree
TEMPLATE = Path(__file__).with_name("model_card_template.md")
LICENSE = "apache-2.0"
# metrics.json key -> (model-index type, display name): every type a metric id the Hub knows (HUB_METRICS), every
# name distinct (recall of GO and recall of NO GO are both `recall`, told apart by name and by `args.pos_label`)
CARD_METRICS: dict[str, tuple[str, str]] = {
    "accuracy": ("accuracy", "Test accuracy"),
    "precision": ("precision", "Precision of GO"),
    "recall": ("recall", "Recall of GO"),
    "f1": ("f1", "F1 of GO"),
    "recall_no_go": ("recall", "Recall of NO GO"),
    "auroc": ("roc_auc", "AUROC"),
}
HUB_METRICS = ("accuracy", "precision", "recall", "f1", "roc_auc")  # metric ids of the Hub's `evaluate` library
POS_LABEL = {"precision": "go", "recall": "go", "f1": "go", "recall_no_go": "no_go"}  # the class a metric is of
# Hub dataset id: NAME or OWNER/NAME, letters, digits, '-', '_', '.' (no '--' or '..', no leading/trailing '-' '.')
HUB_ID = re.compile(r"^(?:[A-Za-z0-9](?:[\w.-]*[A-Za-z0-9])?/)?[A-Za-z0-9](?:[\w.-]*[A-Za-z0-9])?$")
FALLBACK_NOTE = ("a local folder name, not a Hub dataset id (none was given: pass `--hub-dataset-id OWNER/NAME` "
                 "to `gonogo-train all` or `evaluate`)")


def check_hub_dataset_id(value: str) -> str:
    """``value`` if it is a Hugging Face dataset id (``NAME`` or ``OWNER/NAME``).

    Raises:
        ValueError: it is not (the message says what one looks like).
    """
    if len(value) > 96 or not HUB_ID.match(value) or "--" in value or ".." in value:
        raise ValueError(f"{value!r} is not a Hugging Face dataset id; use OWNER/NAME (letters, digits, '-', '_', "
                         "'.'), e.g. my-lab/gonogo-office")
    return value
GONET_METHODS = ("near-unsupervised", "unsupervised")
GONET_INTRO = ("A GO / NO GO traversability classifier for a robot's front camera view, reproducing *GONet: A "
               "Semi-Supervised Deep Learning Approach For Traversability Estimation* (Hirose et al., IROS 2018) "
               "with `gonogo-data`.")
BASELINE_INTRO = ("A baseline of the paper's Table IV (*GONet*, Hirose et al., IROS 2018), trained and scored with "
                  "`gonogo-data` on the same sets as the GONet variants of its run, as a reference point for them.")


def architecture_notes(model: Mapping[str, Any]) -> list[str]:
    """Where the networks follow the authors' code (``NHirose/GONET``, ``GONet.py``) rather than Tables I-III,
    and where the config departs from both: one markdown bullet each.

    Args:
        model: the ``model`` section of the resolved config.
    """
    notes = []
    if model.get("gen_output", "linear") == "linear":
        notes.append("Generator output: linear, as in the authors' code (its last deconvolution has no "
                     "activation); Table I gives the output layer a ReLU, which could not reach the negative half "
                     "of the [-1, 1] input range.")
    else:
        notes.append(f"Generator output: {model.get('gen_output')}, neither Table I's ReLU nor the authors' "
                     "linear output (`model.gen_output`).")
    if model.get("invgen_activation", "relu") == "relu":
        notes.append("Gen^-1 activations: ReLU, as in the authors' code (`invG`); Table III gives Gen^-1 the "
                     "discriminator's ELU.")
    else:
        notes.append(f"Gen^-1 activations: {str(model.get('invgen_activation')).upper()}, as Table III; the "
                     "authors' code uses ReLU (`model.invgen_activation`).")
    notes.append("Batch norm after the generator's first FC layer (z to the 8 x 8 map), as in the authors' code; "
                 "Table I lists none there.")
    notes.append("No batch norm on the first convolution of Dis and Gen^-1 (the authors' code defines `bn0` and "
                 "never applies it) and none on the generator's last deconvolution, as in the code; Tables I-III "
                 "list batch norm on those layers.")
    return [f"- {n}" for n in notes]

ALGORITHM_PARAMS = ("fps", "v_th", "past", "future", "camera_profile", "lens", "image_size", "time_base")


def _fmt(value: Any, digits: int = 4) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def algorithm_parameters(dataset: DatasetLayout) -> dict[str, list[str]]:
    """The distinct Algorithm 1 / sampling parameters over the dataset's recordings (empty when unreadable)."""
    path = dataset.recordings
    if not path.exists():
        return {}
    try:
        names = pq.read_schema(path).names
        cols = [c for c in ALGORITHM_PARAMS if c in names]
        d = pq.read_table(path, columns=cols).to_pydict()
    except OSError:
        return {}
    return {c: sorted({_fmt(v, 3) for v in d[c]}) for c in cols}


def _card_metrics(metrics: Mapping[str, Any], prefix: str = "") -> list[dict[str, Any]]:
    out = []
    for key, (mtype, name) in CARD_METRICS.items():
        value = metrics.get(key)
        if value is not None:
            shown = name.replace("Test ", "") if prefix else name
            entry: dict[str, Any] = {"type": mtype, "value": float(value), "name": f"{prefix}{shown}"}
            if key in POS_LABEL:
                entry["args"] = {"pos_label": POS_LABEL[key]}
            out.append(entry)
    return out


def front_matter(variant: str, metrics: Mapping[str, Any], dataset_name: str, test_buildings: list[str],
                 extra_tags: list[str] | None = None, *, hub_id: bool = True) -> dict[str, Any]:
    """The card's YAML header as a dict (Hugging Face model card metadata): the test results, then the validation
    results when the variant was evaluated on a val split.

    Args:
        dataset_name: the Hub dataset id, or (``hub_id`` false) the dataset's folder name, which the dataset
            entries' names then say is a fallback.
    """
    where = "" if hub_id else f"; `{dataset_name}` is {FALLBACK_NOTE.split(' (')[0]}"
    results = _card_metrics(metrics)
    family = "gonet" if str(metrics.get("method", "")) in GONET_METHODS else "baseline"
    tags = ["robotics", "traversability", "go-no-go", family, str(metrics.get("method", "")), variant,
            *(extra_tags or [])]
    entries: list[dict[str, Any]] = [{
        "task": {"type": "image-classification", "name": "GO / NO GO traversability"},
        "dataset": {"type": dataset_name, "name": f"{dataset_name} held-out buildings "
                    f"({', '.join(test_buildings) or 'test split'}){where}", "split": "test"},
        "metrics": results,
    }]
    val = metrics.get("val")
    if isinstance(val, Mapping):
        entries.append({
            "task": {"type": "image-classification", "name": "GO / NO GO traversability"},
            "dataset": {"type": dataset_name, "name": f"{dataset_name} validation buildings "
                        f"({', '.join(val.get('buildings', [])) or 'val split'}){where}", "split": "validation"},
            "metrics": _card_metrics(val, "Validation "),
        })
    return {
        "license": LICENSE,
        "library_name": "pytorch",
        "pipeline_tag": "image-classification",
        "tags": list(dict.fromkeys(t for t in tags if t)),
        "datasets": [dataset_name],
        "metrics": sorted({m[0] for k, m in CARD_METRICS.items() if metrics.get(k) is not None}),
        "model-index": [{"name": f"gonogo-{variant}", "results": entries}],
    }


def backbone_stages(backbone: Backbone) -> str:
    """Card lines on how the run's DCGAN and Gen^-1 were trained."""
    g, i = backbone.gan, backbone.invgen
    note = f"; {g.extra['pool_note']}" if g.extra.get("pool_note") else ""
    gc, ic = g.train_config.gan, i.train_config.invgen
    return (f"- DCGAN: {g.step} steps of batch {g.extra.get('batch_size')} on {g.extra.get('pool_size')} pool "
            f"images{note}, {g.elapsed_s:.0f} s ({g.extra.get('runtime', '')}){_cut(g, gc.steps, gc.budget_s)}\n"
            f"- Gen^-1: {i.step} steps, {i.elapsed_s:.0f} s, lambda {ic.lam}{_cut(i, ic.steps, ic.budget_s)}"
            f"{_search(backbone.module.feature_cfg)}")


def _search(features: FeatureConfig) -> str:
    """The card's line on a search of z after Gen^-1 ('' when off, the paper's X' = Gen(Gen^-1(X)))."""
    if features.refine_steps <= 0:
        return ""
    return (f"\n- X': Gen(z*) after a search of z from Gen^-1(X), {features.refine_steps} Adam steps (lr "
            f"{features.refine_lr:g}) a frame on its weighted R_s (ours; the paper uses Gen^-1 alone)")


def _cut(ckpt: Checkpoint, steps: int, budget_s: float) -> str:
    """A card's note that a stage's budget ended it short of its configured steps ('' when it did not)."""
    if not budget_cut(ckpt.step, steps, ckpt.elapsed_s, budget_s):
        return ""
    return (f"; **stopped by its {budget_s:g} s budget at {ckpt.step:,} of {steps:,} steps** (a slower machine "
            "than the profile's budget assumes: not the profile's full schedule)")


def gonet_summary(ckpt: Checkpoint) -> str:
    """The card's opening paragraph for an ``fc-*`` or ``unsup-*`` variant."""
    subset = str(ckpt.extra.get("subset"))
    if ckpt.kind == "fc":
        return (f"Near-unsupervised GONet (Fig. 5): linear maps of {', '.join(subset)} to scalars, a linear map of "
                "those to a logit, sigmoid. The GAN and Gen^-1 saw positives only; the FC layer was trained on the "
                "train split's labeled set (positives and hand NO GO frames)"
                + (", each building's features standardised on its own auto-positives (see Calibration per "
                   "building)." if ckpt.extra.get("calibration", "none") != "none" else "."))
    return (f"Unsupervised GONet: anomaly score A from {'+'.join(subset)} (eq. 5), GO when A < a_th (eq. 6); "
            f"a_th chosen without negatives as the {float(ckpt.extra.get('percentile', 0)):g}th percentile of A on "
            "training positives that the GAN and Gen^-1 never trained on (our rule, not the paper's, which fixes "
            "a_th = 0.17; the evaluation's a_th rule, ours, the paper's or chosen on the validation buildings, is "
            "stated under the metrics). `predict_go` returns sigmoid((a_th - A) / scale).")


def gonet_variant_stage(ckpt: Checkpoint) -> str:
    """The card line on the variant's own stage (the FC layer, or the threshold a_th)."""
    e = ckpt.extra
    if ckpt.kind == "fc":
        return (f"\n- FC layer: best epoch {e.get('best_epoch')} of {ckpt.step}, hold-out loss "
                f"{float(e.get('val_loss', float('nan'))):.4f}, hold-out accuracy "
                f"{float(e.get('val_accuracy', float('nan'))):.3f} ({e.get('n_fit')} fit rows with twins and copies, "
                f"{e.get('n_val')} hold-out frames; {e.get('holdout', 'hold-out drawn frame by frame')})")
    source = e.get("threshold_positives", f"{e.get('n_positives')} training positives")
    return (f"\n- a_th = {float(e['threshold']):.4f}, the {float(e.get('percentile', 0)):g}th percentile of A on "
            f"{source} (our rule); lambda {e.get('lam')} (AnoGAN's value: the paper states none)")


CALIBRATION_KINDS = {  # metrics.json calibration kind -> what it does (the card's words)
    "features": ("a feature calibration: the FC layer was trained on, and is applied to, each building's R, D and F "
                 "standardised per unit, so the ranking of a building's frames (the AUROC) changes, not only the "
                 "cut"),
    "map scale": ("a feature calibration across maps: each unit less its median on the building, each map divided "
                  "by one spread; for a given FC layer the shift moves only the cut and the scale only re-weights "
                  "the maps against each other, so the AUROC can change where the variant uses two or more maps; "
                  "the FC layer was fitted on calibrated train features"),
    "shift": ("a shift: each unit less its median on the building; for a given FC layer that moves only the cut (the "
              "AUROC on one building stays), but the FC layer was fitted on shifted train features, so it is "
              "another layer than the uncalibrated one"),
    "cut": ("a cut calibration: A is compared with each building's own a_th (the same percentile of A on its "
            "auto-positives), which cannot change the AUROC on one building"),
}
METRIC_KEYS = ("accuracy", "precision", "recall", "f1", "recall_go", "recall_no_go", "auroc")


def val_section(metrics: Mapping[str, Any]) -> str:
    """The card's validation results (the ``val`` block of metrics.json), beside the test figures; empty without."""
    val = metrics.get("val")
    if not isinstance(val, Mapping):
        return ""
    rows = [f"| {k} | {_fmt(val.get(k))} | {_fmt(metrics.get(k))} |" for k in METRIC_KEYS]
    rows.append(f"| n | {val.get('n')} ({val.get('n_go')} GO, {val.get('n_no_go')} NO GO) | {metrics.get('n_test')} |")
    return (f"\n## Validation results (validation buildings: {', '.join(val.get('buildings', []))})\n\n"
            "Settings are chosen on these figures, never on the test ones (beside them for reference).\n\n"
            "| metric | validation | test |\n|---|---|---|\n" + "\n".join(rows) + "\n")


def calibration_section(metrics: Mapping[str, Any]) -> str:
    """The card's account of a calibrated variant (the ``calibration`` block of metrics.json); a line when
    uncalibrated."""
    cal = metrics.get("calibration")
    if not isinstance(cal, Mapping):
        return ""
    mode = cal.get("mode", "none")
    if mode == "none":
        note = f" ({cal['note']})" if cal.get("note") else ""
        return f"\nCalibration: none{note}: the features are used as the backbone gives them.\n"
    kind = CALIBRATION_KINDS.get(str(cal.get("kind")), str(cal.get("kind")))
    rows = [f"| {b} | {s.get('split')} | {s.get('n_frames')} | {s.get('n_images')} | {_fmt(s.get('median_R_s'))} | "
            f"{s.get('source')} | `{str(s.get('fingerprint', ''))[:12]}` |"
            for b, s in cal.get("buildings", {}).items()]
    what = (f"Each unit x of R, D and F becomes {cal.get('statistic')}" if cal.get("kind") != "cut" else
            "Thresholds: the unsupervised percentile of A")
    return (f"\n## Calibration per building (`calibration = {mode}`)\n\n"
            f"This is {kind}. {what}, on each building's auto-positives only (Algorithm 1's GO examples, which "
            "need no person); a validation or test building's come from its calibration part, fixed at split "
            "time, in no queue or set, and read without any label.\n\n"
            "| building | split | frames | images (with twins) | median R_s | source | frames fingerprint |\n"
            "|---|---|---|---|---|---|---|\n" + "\n".join(rows) + "\n")


def write_model_card(run: RunLayout, variant: str, metrics: Mapping[str, Any], *, summary: str = "",
                     stages: str = "", extra_metrics: str = "", extra_tags: list[str] | None = None,
                     alerts: Sequence[str] = ()) -> Path:
    """Render ``RUN_DIR/<variant>/README.md`` for a variant from its metrics and the run's ``config.json``.

    Args:
        run: the run directory.
        variant: the variant folder name (``fc-RDF``, ``unsup-RD``, ``resnet50``, ...).
        metrics: the variant's metrics (the ``metrics.json`` content: the TABLE4 columns and extras).
        summary: one paragraph on what this variant is.
        stages: markdown lines on how each stage was trained (steps, time, thresholds).
        extra_metrics: markdown appended under the metrics table (e.g. the paper's fixed threshold).
        extra_tags: more tags for the front matter.
        alerts: bold lines put first in the card's body, above its title (a cut run, the smoke profile, a model
            no better than chance on a held-out building).

    Returns:
        The card's path.
    """
    info = read_run_info(run)
    data: dict[str, Any] = info.get("data", {})
    config: dict[str, Any] = info.get("config", {})
    dataset_path = Path(data.get("path", ""))
    hub_dataset = str(info.get("hub_dataset_id") or "")
    dataset_name = hub_dataset or dataset_path.name or "gonogo-dataset"
    splits: dict[str, Any] = data.get("splits", {})
    test_buildings = list(splits.get("test", {}).get("buildings", []))
    header = front_matter(variant, metrics, dataset_name, test_buildings, extra_tags, hub_id=bool(hub_dataset))

    rows = []
    for key in ("accuracy", "precision", "recall", "f1", "recall_go", "recall_no_go", "auroc", "n_test",
                "threshold"):
        if key in metrics:
            rows.append(f"| {key} | {_fmt(metrics[key])} |")
    split_rows = [
        f"| {s} | {v.get('n')} | {v.get('n_go')} | {v.get('n_no_go')} | {', '.join(v.get('buildings', []))} | "
        f"`{v.get('split_fingerprint')}` | `{v.get('labels_fingerprint')}` |" for s, v in splits.items()
    ]
    params = algorithm_parameters(DatasetLayout(dataset_path)) if dataset_path.name else {}
    algorithm_rows = [f"| {k} | {', '.join(v)} |" for k, v in params.items()] or ["| (recordings.parquet "
                                                                                 "unavailable) | |"]
    model = config.get("model", {})
    profile = str(config.get("profile", "?"))
    gonet = str(metrics.get("method", "")) in GONET_METHODS
    pool = data.get("gan_pool", {})
    train = splits.get("train", {})
    if gonet:
        title = f"GONet variant `{variant}` (gonogo-data)"
        training_sets = ("`sets/train/labeled.parquet` (FC layer, a_th), `sets/train/gan_pool.parquet` (GAN and "
                         "Gen^-1)")
        pool_line = (f"GAN pool: {pool.get('n', 'n/a')} images (train-split auto-positives with their mirrored "
                     f"twins), buildings {', '.join(pool.get('buildings', [])) or 'n/a'}.")
        size = model.get("image_size", "?")
        configuration = (f"Profile `{profile}`; model input {size}x{size}, base width {model.get('width', '?')} "
                         "(the paper: 128x128, 64).\n\nArchitecture: the layers of Tables I-III, except where the "
                         "authors' code differs from them; each such place, and which one this model follows:\n\n"
                         + "\n".join(architecture_notes(model)) + f"\n\nStages:\n\n{stages}")
        profile_limitation = (
            "The cpu profile trains the paper's layer structure at 64x64 with halved widths under a fixed, short "
            "schedule, a tanh generator output and one-sided label smoothing: a far shorter schedule than the "
            "paper's, so the GAN is weaker than the paper's (compare the test residuals of GO and NO GO)."
            if profile == "cpu" else
            "The architecture is that of Tables I-III except where the authors' code differs, listed under "
            "Training configuration; the number of steps is this run's choice (the paper does not state it).")
    else:
        title = f"Baseline `{variant}` of Table IV (gonogo-data)"
        training_sets = "`sets/train/labeled.parquet`"
        pool_line = ""
        configuration = f"The run's profile `{profile}` (seed, precision, hold-out); this baseline's own stages:\n\n" \
            f"{stages}"
        profile_limitation = ("A baseline: its settings are the ones listed under Training configuration, not "
                              "tuned for this data.")
    evaluation_sets = "`sets/test/labeled.parquet`"
    if isinstance(metrics.get("val"), Mapping):
        evaluation_sets += " and `sets/val/labeled.parquet`"
    if isinstance(metrics.get("calibration"), Mapping) and metrics["calibration"].get("mode", "none") != "none":
        evaluation_sets += ("; calibration frames: the auto-positives of each validation and test building's "
                            "calibration part, and the train buildings' GAN pool frames outside the labeled set")
    choices = setting_choices(config) if gonet else [
        "- A baseline: its own settings are listed above, not tuned on this data; the run's profile: "
        f"{PROFILE_PROVENANCE.get(profile, 'no record of how its settings were chosen')}."]
    body = Template(TEMPLATE.read_text()).substitute(
        title=title, intro=GONET_INTRO if gonet else BASELINE_INTRO,
        summary=summary or str(metrics.get("notes") or ""),
        method=metrics.get("method", ""), features=metrics.get("features", ""), variant=variant,
        test_buildings=", ".join(test_buildings) or "n/a",
        metrics_rows="\n".join(rows), extra_metrics=extra_metrics,
        hz_batch1=_fmt(metrics.get("hz_batch1"), 1), hz_batched=_fmt(metrics.get("hz_batched"), 1),
        peak_mem=f"{_fmt(metrics.get('peak_mem_mb'), 1)} MB",
        peak_mem_batched=f"{_fmt(metrics.get('peak_mem_mb_batched'), 1)} MB",
        param_mem=f"{_fmt(metrics.get('param_mb'), 2)} MB", hardware=metrics.get("hardware", "n/a"),
        timing_method=metrics.get("timing_method", "n/a"),
        dataset_line=(f"`{dataset_name}` on the Hub, made from `{dataset_path}`" if hub_dataset else
                      f"`{dataset_name}` (`{dataset_path}`): {FALLBACK_NOTE}"), training_sets=training_sets,
        split_rows="\n".join(split_rows), pool_line=pool_line,
        algorithm_rows="\n".join(algorithm_rows), configuration=configuration,
        config_json=json.dumps(config, indent=2, sort_keys=True),
        code_version=info.get("code_version", "unknown"), torch_version=torch.__version__,
        written_at=datetime.now(UTC).isoformat(timespec="seconds"),
        train_frames=train.get("n", "?"), n_train_buildings=len(train.get("buildings", [])),
        profile_limitation=profile_limitation, val_section=val_section(metrics),
        calibration_section=calibration_section(metrics), evaluation_sets=evaluation_sets,
        choices="\n".join(choices),
    )
    top = "".join(f"{a}\n\n" for a in alerts)
    text = "---\n" + yaml.safe_dump(header, sort_keys=False, allow_unicode=True) + "---\n\n" + top + body
    path = run.model_card(variant)
    atomic_write_text(path, text)
    return path


def read_front_matter(path: Path) -> dict[str, Any]:
    """Parse a card's YAML front matter (for tests and tools)."""
    text = path.read_text()
    if not text.startswith("---\n"):
        raise ValueError(f"{path}: no YAML front matter")
    end = text.index("\n---\n", 4)
    data: dict[str, Any] = yaml.safe_load(text[4:end])
    return data
