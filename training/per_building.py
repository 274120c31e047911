"""Figures per held-out building, and the label-free cut from a building's own auto-positives.

Every evaluation scores each validation and test building on its own (:func:`building_figures`): a pooled figure
can hide one building scored backwards, and a building-level cross-validation (``gonogo-train sweep --folds``)
reports the spread over buildings, never one. The ``per_building`` block of ``metrics.json`` holds them.

**The percentile cut** (:data:`CUT_PERCENTILES`, an FC variant without calibration): a new building's cut is set
at a low percentile of p(GO) over the auto-positives of that building's calibration part (Algorithm 1's GO
examples, which need no person; the split fixes the part, and no labelled or evaluated frame is in it). Its
figures are reported beside the FC layer's own cut of 0.5 for every building, so that the rule can be chosen on
validation buildings (docs/crossval.md) and never on a test building. A building without a calibration part (a
split made without validation buildings) gets no percentile cut, said so in the block.

**The lowering-only cut** (``pNN-down``): the percentile cut where it is below the FC layer's own cut, the own cut
where it is not. The auto-positives are GO views only: they can say that a new building's GO views score lower
than the train buildings' did (the cut is too high for it), but not where its NO GO views lie, so this rule never
raises the cut on their evidence. :func:`label_free_cuts` computes every rule from the scores alone, for one model
or for a seed ensemble's mean logits (:mod:`training.seed_ensemble`).

**An unsupervised variant** gets the same rules on its score -A (:func:`unsup_cuts`): its own cut is a_th, fixed
on the train buildings' positives (their 95th percentile of A, or the paper's 0.17); ``p05`` is the 95th
percentile of A over the new building's own calibration auto-positives, the same rule on that building's GO views,
so it follows the building's own scale of A. No label is read for either.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import numpy.typing as npt
import pyarrow as pa
import pyarrow.compute as pc
import torch

from pipeline.curation.sets import calibration_frames
from pipeline.dataset.encounters import FRAME_COLUMNS, encounters_by_group
from pipeline.dataset.manifest import read_frames
from pipeline.dataset.near_duplicates import distinct_views
from schemas.errors import GoNoGoError
from schemas.layout import DatasetLayout
from training.checkpoint import Backbone, Checkpoint, build_module
from training.data import load_images
from training.features import ExtractedFeatures, anomaly_score, extract_features
from training.metrics import auroc, binary_metrics
from training.model import FCHead
from training.runtime import Runtime

CUT_PERCENTILES = (1.0, 5.0, 10.0)  # the label-free cuts reported: these percentiles of p(GO) on auto-positives
TWO_MODE_RULE = "modes"  # the label-free cut between the two modes of the logits of every calibration-part frame
DOWN_SUFFIX = "-down"  # pNN-down: the percentile cut only where it lowers the own cut
MIN_CALIBRATION_FRAMES = 10


def rule_name(pct: float) -> str:
    """``p05`` for the 5th percentile."""
    return f"p{pct:02.0f}"


def label_free_cuts(positive_prob: npt.NDArray[np.float64], part_logit: npt.NDArray[np.float64],
                    own: float = 0.5, *, probability: bool = True) -> dict[str, float]:
    """Every label-free cut of one building, on the score's scale (higher means GO): ``pNN`` (the NN-th percentile
    of the score over its calibration auto-positives, :data:`CUT_PERCENTILES`), ``pNN-down`` (that cut where it is
    below ``own``, else ``own``) and ``modes`` (:func:`two_mode_cut` over the scores of every frame of the part).

    ``probability`` (an FC variant): the auto-positives' score is p(GO), the part's is the logit, and the cuts are
    probabilities. Without it (an unsupervised variant) both are -A and so are the cuts: ``p05`` is then the 95th
    percentile of A over the building's own auto-positives, the a_th rule of the train positives applied to the
    new building's GO views (:func:`unsup_cuts`)."""
    cuts: dict[str, float] = {}
    for p in CUT_PERCENTILES:
        c = float(np.percentile(np.asarray(positive_prob, np.float64), p))
        cuts[rule_name(p)] = c
        cuts[rule_name(p) + DOWN_SUFFIX] = min(own, c)
    cuts[TWO_MODE_RULE] = two_mode_cut(part_logit, probability=probability)
    return cuts


def _rates(go: npt.NDArray[np.bool_], pred: npt.NDArray[np.bool_]) -> dict[str, float]:
    m = binary_metrics(go, pred)
    return {"accuracy": m.accuracy, "recall_go": m.recall_go, "recall_no_go": m.recall_no_go}


def building_figures(split: str, buildings: Sequence[str], go: npt.NDArray[np.bool_], pred: npt.NDArray[np.bool_],
                     score: npt.NDArray[np.float64], cuts: dict[str, dict[str, float]] | None = None,
                     encounters: Mapping[str, int] | None = None) -> dict[str, dict[str, Any]]:
    """Per building of one split: n, both class counts, accuracy, both recalls and AUROC at the variant's own cut;
    where ``cuts`` gives a building's percentile cuts (on the score, p(GO)), the same rates at each; and where
    ``encounters`` gives it (:func:`building_encounters`), how many NO GO encounters its NO GO frames come from."""
    names = np.asarray(buildings, dtype=object)
    out: dict[str, dict[str, Any]] = {}
    for b in sorted(set(buildings)):
        m = names == b
        g, p, s = go[m], pred[m], score[m]
        entry: dict[str, Any] = {"split": split, "n": int(m.sum()), "n_go": int(g.sum()), "n_no_go": int((~g).sum()),
                                 **_rates(g, p), "auroc": auroc(g, s)}
        if encounters is not None and b in encounters:
            entry["no_go_encounters"] = int(encounters[b])
        if cuts is not None and b in cuts:
            entry["cut_rules"] = {rule: {"cut": cut, **_rates(g, s >= cut)} for rule, cut in cuts[b].items()}
        out[b] = entry
    return out


@dataclass(frozen=True, eq=False)
class CalibrationFeatures:
    """One building's calibration part, as features: its auto-positives (the percentile cuts) and every frame of
    the part (the two-mode cut), with the part's frame ids and which of them are auto-positives; no label is read
    for either."""

    part: ExtractedFeatures
    frame_ids: tuple[str, ...]
    positive: npt.NDArray[np.bool_]
    images: torch.Tensor | None = None  # the part's uint8 images (the trivial reconstructors' per-building rows)


def calibration_features(layout: DatasetLayout, backbone: Backbone, rt: Runtime, buildings: Sequence[str],
                         image_size: int) -> tuple[dict[str, CalibrationFeatures], list[str]]:
    """The features of each building's calibration part (its auto-positives and all its frames; no label read),
    once for every variant, the part read and run through the backbone once; and a note for each building that
    has none (no calibration part, or too few auto-positives)."""
    out: dict[str, CalibrationFeatures] = {}
    notes: list[str] = []
    for b in buildings:
        try:
            every = calibration_frames(layout, b, auto_positives_only=False)
        except GoNoGoError as err:
            notes.append(f"{b}: no percentile cut ({err.problem})")
            continue
        positive = np.asarray(pc.equal(every.column("auto_label"), "positive").to_numpy(zero_copy_only=False), bool)
        if int(positive.sum()) < MIN_CALIBRATION_FRAMES:
            notes.append(f"{b}: no percentile cut (only {int(positive.sum())} calibration auto-positives; it needs "
                         f"{MIN_CALIBRATION_FRAMES})")
            continue
        images = load_images(layout, [str(p) for p in every.column("image_path").to_pylist()],
                             [False] * every.num_rows, image_size, f"label-free cuts of {b}")
        part = extract_features(backbone.module, images, rt, batch_size=100)
        out[b] = CalibrationFeatures(part, tuple(str(f) for f in every.column("frame_id").to_pylist()), positive,
                                     images)
    return out, notes


def two_mode_cut(logit: npt.NDArray[np.float64], *, probability: bool = True) -> float:
    """The cut between the two modes of a building's logits (Otsu's rule: the threshold that maximises the
    between-class variance of the two sides), as a probability (``probability=False``: on the scores' own scale,
    for -A).

    A building's frames are GO and NO GO views, so an FC layer whose ranking transfers gives its logits two
    modes wherever the building's own offset puts them; the cut follows the valley, not the train buildings' 0.5.
    Ties take the lowest such threshold; fewer than two distinct values give 0.5.
    """
    x = np.sort(np.asarray(logit, np.float64))
    if x.size < 2 or x[0] == x[-1]:
        if probability:
            return 0.5
        return float(x[0]) if x.size else 0.0
    n = x.size
    csum = np.cumsum(x)
    k = np.arange(1, n)  # the first k values on the low side
    w0, w1 = k / n, (n - k) / n
    m0 = csum[:-1] / k
    m1 = (csum[-1] - csum[:-1]) / (n - k)
    between = w0 * w1 * (m0 - m1) ** 2
    between[x[1:] == x[:-1]] = -1.0  # a cut must fall between two distinct values
    i = int(np.argmax(between))
    cut_logit = 0.5 * (x[i] + x[i + 1])
    return float(1.0 / (1.0 + np.exp(-cut_logit))) if probability else float(cut_logit)


def calibration_logits(ckpt: Checkpoint,
                       feats: Mapping[str, CalibrationFeatures]) -> dict[str, npt.NDArray[np.float64]]:
    """An FC variant's logits over every frame of each building's calibration part (once per variant: the cuts and
    the predictions file both use them)."""
    head = build_module(ckpt, "head")
    assert isinstance(head, FCHead)
    out = {}
    with torch.no_grad():
        for b, f in feats.items():
            out[b] = np.asarray(head({k: f.part.feats[k] for k in head.subset}).double().numpy(), np.float64)
    return out


def percentile_cuts(ckpt: Checkpoint, feats: Mapping[str, CalibrationFeatures],
                    logits: Mapping[str, npt.NDArray[np.float64]]) -> dict[str, dict[str, float]]:
    """Each building's label-free cuts (:func:`label_free_cuts`) for an FC variant, from its ``logits`` over the
    building's calibration part (:func:`calibration_logits`): p(GO) over the part's auto-positives and the logits
    of every frame."""
    own = float(ckpt.extra.get("threshold", 0.5))
    return {b: label_free_cuts(1.0 / (1.0 + np.exp(-logits[b][f.positive])), logits[b], own)
            for b, f in feats.items()}


def unsup_part_scores(ckpt: Checkpoint,
                      feats: Mapping[str, CalibrationFeatures]) -> dict[str, npt.NDArray[np.float64]]:
    """An unsupervised variant's score, -A (eq. 5, its own lambda and subset), over every frame of each building's
    calibration part (the cuts and the predictions file both use them)."""
    e = ckpt.extra
    return {b: -anomaly_score(f.part.r_s, f.part.d_s, float(e["lam"]), str(e["subset"])) for b, f in feats.items()}


def unsup_cuts(a_th: float, feats: Mapping[str, CalibrationFeatures],
               scores: Mapping[str, npt.NDArray[np.float64]]) -> dict[str, dict[str, float]]:
    """Each building's label-free cuts for an unsupervised variant, on -A, from its ``scores`` over the building's
    calibration part (:func:`unsup_part_scores`); ``a_th`` is the variant's own cut (``pNN-down`` never goes
    above -a_th, i.e. never calls more frames NO GO than a_th does)."""
    return {b: label_free_cuts(scores[b][f.positive], scores[b], -a_th, probability=False)
            for b, f in feats.items()}


def building_encounters(frames: pa.Table, frame_ids: Sequence[str], buildings: Sequence[str],
                        go: npt.NDArray[np.bool_]) -> dict[str, int]:
    """Per building of one evaluated split: the NO GO encounters its NO GO frames come from
    (:func:`pipeline.dataset.encounters.no_go_encounters`; ``frames``: the dataset's frames, with its
    ``FRAME_COLUMNS``, read once for all the buildings)."""
    names = np.asarray(buildings, dtype=object)
    ids = np.asarray(frame_ids, dtype=object)
    return encounters_by_group(frames, {str(b): [str(f) for f in ids[(names == b) & ~go]]
                                        for b in sorted(set(buildings))})


def evaluated_frames(layout: DatasetLayout) -> pa.Table:
    """The frames columns :func:`building_encounters` and :func:`views_block` read, read once."""
    return read_frames(layout, columns=sorted({*FRAME_COLUMNS, *VIEW_COLUMNS}))


def encounters_line(encounters: Mapping[str, Mapping[str, int]]) -> str:
    """``NO GO encounters a building (...): test median 2 [1-6] of 9 buildings; ...``: how few meetings with an
    obstacle a building's figure can rest on."""
    parts = [f"{k} median {float(np.median(list(v.values()))):g} [{min(v.values())}-{max(v.values())}] of "
             f"{len(v)} buildings" for k, v in encounters.items() if v]
    return ("NO GO encounters a building (runs of NO GO frames with no auto-positive between them; a building's "
            "figure from few encounters turns on each of them): " + ("; ".join(parts) or "none"))


VIEW_COLUMNS = ("frame_id", "recording_id", "sample_index", "view_group")  # what views_block reads of ``frames``


def views_block(frames: pa.Table, frame_ids: Mapping[str, Sequence[str]]) -> dict[str, dict[str, int]]:
    """Per evaluated split (its frame ids): its frames and the distinct views among them
    (:mod:`pipeline.dataset.near_duplicates`; ``frames``: the dataset's frames with :data:`VIEW_COLUMNS`)."""
    out = {}
    for split, ids in frame_ids.items():
        rows = frames.filter(pc.is_in(frames.column("frame_id"), pa.array(list(ids), pa.string())))
        out[split] = {"frames": len(ids), "distinct_views": distinct_views(rows)}
    return out


def views_line(views: Mapping[str, Mapping[str, int]]) -> str:
    """``distinct views (...): test 200 of 200 frames; val 198 of 200 frames``."""
    return "distinct views (near-duplicate frames are collapsed at split time): " + "; ".join(
        f"{k} {v['distinct_views']} of {v['frames']} frames" for k, v in views.items())
