"""``--format hf``: a Hugging Face ``datasets`` folder (Parquet shards with the images embedded + dataset card).

Layout (``schemas.layout.ExportLayout``)::

    OUT/README.md                               dataset card: YAML (configs/data_files, features, ...) + text
    OUT/data/<split>-00000-of-00002.parquet     table ``hf_export``; at most ``rows_per_shard`` rows per shard
    OUT/gonogo_export.json                      what was exported

Split names are the Hub's: the dataset's ``val`` is the Hub's ``validation`` (:func:`hub_split`), in the shard
names, the card's ``configs``/``dataset_info`` and its tables; the column ``split`` keeps the dataset's own name
(``train|val|test|unsplit``), as every other export does.

Each shard's Arrow schema carries the ``huggingface`` metadata ``datasets`` reads features from (``image`` an
``Image``, ``label`` a ``ClassLabel`` with names ``no_go``, ``go``), and the card's ``dataset_info.features``
says the same, so ``load_dataset(OUT)`` and ``load_dataset("parquet", data_files=...)`` both give typed features.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq
import yaml

from pipeline.errors import ExportError
from pipeline.export.output import ExportReport, folder_size, marker_doc, staged_folder, write_bytes, write_json
from pipeline.export.select import BATCH_ROWS, CLASS_NAMES, ExportFrame, Selection
from schemas.layout import ExportLayout
from schemas.progress import report_progress
from schemas.safe_text import markdown_safe
from schemas.tables import HF_EXPORT

ROWS_PER_SHARD = 5000  # about 100-200 MB of 128x128 PNGs: under the Hub's advice of 500 MB per Parquet file
_HF_DTYPES = {pa.string(): "string", pa.int64(): "int64", pa.int32(): "int32", pa.float64(): "float64",
              pa.bool_(): "bool"}
SIZE_CATEGORIES = ((1_000, "n<1K"), (10_000, "1K<n<10K"), (100_000, "10K<n<100K"), (1_000_000, "100K<n<1M"),
                   (10_000_000, "1M<n<10M"))


HUB_SPLITS = {"val": "validation"}  # the dataset's split name -> the Hub's, where they differ


def hub_split(split: str) -> str:
    """The Hugging Face split name of the dataset's split ``split`` (``val`` -> ``validation``; others as they are)."""
    return HUB_SPLITS.get(split, split)


def hf_features() -> dict[str, object]:
    """The ``datasets`` features of table ``hf_export`` (as ``Features.to_dict()`` writes them)."""
    out: dict[str, object] = {}
    for c in HF_EXPORT.columns:
        if c.name == "image":
            out[c.name] = {"_type": "Image"}
        elif c.name == "label":
            out[c.name] = {"names": list(CLASS_NAMES), "_type": "ClassLabel"}
        else:
            out[c.name] = {"dtype": _HF_DTYPES[c.type], "_type": "Value"}
    return out


def card_features() -> list[dict[str, object]]:
    """The same features as the dataset card's YAML lists them."""
    out: list[dict[str, object]] = []
    for c in HF_EXPORT.columns:
        if c.name == "image":
            out.append({"name": c.name, "dtype": "image"})
        elif c.name == "label":
            out.append({"name": c.name, "dtype": {"class_label": {"names": {str(i): n for i, n in
                                                                            enumerate(CLASS_NAMES)}}}})
        else:
            out.append({"name": c.name, "dtype": _HF_DTYPES[c.type]})
    return out


def _schema() -> pa.Schema:
    """Table ``hf_export``'s schema as ``datasets`` writes it: every field nullable (``datasets`` takes a feature
    from the ``huggingface`` metadata only where the field matches its own, nullable, one), plus that metadata."""
    schema = HF_EXPORT.arrow_schema()
    meta = dict(schema.metadata or {})
    meta[b"huggingface"] = json.dumps({"info": {"features": hf_features()}}).encode()
    return pa.schema([f.with_nullable(True) for f in schema], metadata=meta)


def _rows_table(sel: Selection, frames: list[ExportFrame]) -> pa.Table:
    cols: dict[str, list[object]] = {n: [] for n in HF_EXPORT.names}
    for f in frames:
        cols["image"].append({"bytes": sel.image_bytes(f), "path": f"{f.name}.png"})
        cols["label"].append(f.class_index)
        for n in HF_EXPORT.names[2:]:
            cols[n].append(getattr(f, n))
    return HF_EXPORT.from_columns(cols, where="hf export")


def _size_category(n: int) -> str:
    for limit, name in SIZE_CATEGORIES:
        if n < limit:
            return name
    return "n>1T"


def _names(names: tuple[str, ...] | list[str]) -> str:
    """Building names for the card's Markdown: as written, never a link, HTML or a control character."""
    return ", ".join(markdown_safe(n) for n in names)


def dataset_card(sel: Selection, shards: dict[str, int], license_id: str, num_bytes: dict[str, int]) -> str:
    """``README.md``: the YAML header the Hub reads, then what the data is, how it was labelled and split."""
    meta: dict[str, object] = {
        "license": license_id,
        "pretty_name": "GoNoGo traversability (GO / NO GO)",
        "annotations_creators": ["machine-generated", "expert-generated"],
        "source_datasets": ["original"],
        "task_categories": ["image-classification"],
        "size_categories": [_size_category(len(sel))],
        "tags": ["robotics", "traversability", "gonet", "go-no-go"],
        "configs": [{"config_name": "default", "data_files": [
            {"split": hub_split(s), "path": ExportLayout.hf_shard_glob(hub_split(s))} for s in sel.splits]}],
        "dataset_info": {"features": card_features(),
                         "splits": [{"name": hub_split(c.split), "num_bytes": num_bytes.get(c.split, 0),
                                     "num_examples": c.frames} for c in sel.counts if c.frames]},
    }
    header = yaml.safe_dump(meta, sort_keys=False, allow_unicode=True, default_flow_style=False)
    lines = ["---", header.rstrip("\n"), "---", "", "# GoNoGo traversability dataset", "",
             "Front-camera views of a mobile robot, 128x128 RGB, each labelled GO (`go`, 1: the robot can drive "
             "on) or NO GO (`no_go`, 0), exported by `gonogo-data export --format hf` "
             f"(gonogo-data {marker_doc('hf', sel)['tool_version']}).", "",
             "## Labels", "",
             "- **Algorithm 1** (`label_source` `algorithm1`, machine-generated): a frame is GO when the robot drove "
             "forward faster than `v_th` through the `past` sampled frames before it and the `future` after it "
             "(GONet, Hirose et al.). It never says NO GO: frames it does not mark stay unlabelled.",
             "- **A person** (`label_source` `hand`, expert-generated; `annotator` names who) labels NO GO frames "
             "and may confirm or reject Algorithm 1's. A hand label overrides Algorithm 1; `unsure` gives no "
             "class.", "", "Algorithm 1 parameters of the exported recordings:", "",
             "| v_th (m/s) | past | future | sample rate (Hz) | recordings |", "|---|---|---|---|---|"]
    lines += [f"| {a.v_th:g} | {a.past} | {a.future} | {a.fps:g} | {a.recordings} |" for a in sel.algorithm1]
    lines += ["", "## Splits", ""]
    info = sel.split_info
    if info is None:
        lines.append("The dataset had no split when exported: every frame is in split `unsplit`.")
    else:
        lines.append(f"By building (a building's frames are all in one split): test {_names(info.test_buildings)}"
                     + (f"; validation {_names(info.val_buildings)}" if info.val_buildings else "")
                     + f"; train {_names(info.train_buildings)}. Seed {info.seed}, split fingerprint "
                     f"`{info.fingerprint[:16]}`. A validation or test building's calibration part (column `part`) "
                     "is in its split, marked `calibration` (or `guard`).")
        if info.val_buildings:
            lines.append("")
            lines.append("The Hub split `validation` is the dataset's split `val` (the column `split` says `val`).")
    opts = sel.options
    lines += ["", f"Exported with `--split {opts.split} --include {opts.include}`"
              + (" --flipped" if opts.flipped else "")
              + (f" --annotator {markdown_safe(opts.annotator)}" if opts.annotator else "")
              + ".", "", "| split | frames | go | no_go | no class | from Algorithm 1 | from a person | annotator | "
              "shards |", "|---|---|---|---|---|---|---|---|---|"]
    lines += [f"| {hub_split(c.split)} | {c.frames} | {c.go} | {c.no_go} | {c.no_class} | {c.algorithm1} | {c.hand} | "
              f"{markdown_safe(c.annotator or '-')} | {shards.get(c.split, 0)} |" for c in sel.counts]
    left = sel.left_out.lines()
    lines += ["", "Left out: " + ("; ".join(markdown_safe(x) for x in left) if left else "nothing") + ".", "",
              "## Loading", "", "```python", "from datasets import load_dataset",
              'ds = load_dataset("path/to/this/folder")  # or the Hub repository id', "```", ""]
    return "\n".join(lines)


def write_hf(sel: Selection, out: Path, *, license_id: str = "unknown", rows_per_shard: int = ROWS_PER_SHARD
             ) -> ExportReport:
    """Write the ``hf`` export of ``sel`` to the folder ``out`` (see the module docstring).

    Raises:
        ExportError: ``out`` exists and is not an earlier export, an image is missing, or no frame is selected.
    """
    if not len(sel):  # `load_dataset` cannot read a card without data files: refuse, nothing written
        why = "; ".join(sel.left_out.lines()) or "nothing left out"
        raise ExportError(out, f"no frame to export with --split {sel.options.split} --include "
                          f"{sel.options.include} ({why})", "label frames first (gonogo-data label), or choose "
                          "another --include / --split")
    schema = _schema()
    shards = {c.split: max(1, math.ceil(c.frames / rows_per_shard)) for c in sel.counts if c.frames}
    with staged_folder(out) as tmp, report_progress() as prog:
        task = prog.add_task("export hf", total=len(sel), info="")
        lay = ExportLayout(tmp)
        num_bytes = dict.fromkeys(shards, 0)
        for split, n_shards in shards.items():
            frames = sel.frames(split)
            for index in range(n_shards):
                path = lay.hf_shard(hub_split(split), index, n_shards)
                path.parent.mkdir(parents=True, exist_ok=True)
                with pq.ParquetWriter(path, schema, compression="zstd") as writer:
                    left = rows_per_shard
                    while left:
                        batch = [f for _, f in zip(range(min(BATCH_ROWS, left)), frames, strict=False)]
                        if not batch:
                            break
                        table = _rows_table(sel, batch).cast(schema)
                        writer.write_table(table, row_group_size=BATCH_ROWS)
                        num_bytes[split] += table.nbytes
                        left -= len(batch)
                        prog.advance(task, len(batch))
        write_bytes(lay.hf_card, dataset_card(sel, shards, license_id, num_bytes).encode())
        hub_shards = {hub_split(s): n for s, n in shards.items()}
        write_json(lay.marker, marker_doc("hf", sel, {"license": license_id, "shards": hub_shards}))
        files, size = folder_size(tmp)
    return ExportReport("hf", out, len(sel), sel.counts, sel.left_out, sel.algorithm1, files, size)
