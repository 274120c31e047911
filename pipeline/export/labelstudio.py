"""``--format labelstudio``: Label Studio tasks with Algorithm 1's label as a prediction, and the labelling config.

Layout (``schemas.layout.ExportLayout``)::

    OUT/tasks.json          a JSON list of tasks (Label Studio's "Basic Label Studio JSON format")
    OUT/label_config.xml    the labelling interface: the image and one Choices (GO / NO GO / unsure, keys g n u)
    OUT/images/<name>.png   the images (not with --embed, where each task holds its image as a data URL)
    OUT/gonogo_export.json  what was exported

Each task's ``data`` holds ``image`` (``--image-url-prefix`` + ``images/<name>.png``; the default suits Label
Studio's local file serving with its document root at ``OUT``), and the frame's ``frame_id``, ``recording_id``,
``stamp_ns``, building, split, speed and any current hand label (``hand_label``, ``hand_annotator``), shown for
reference. Label Studio keeps ``data`` in its exports, which is how ``gonogo-data labels import`` maps an annotation
back to its frame. An auto-positive frame carries one prediction: ``model_version`` names Algorithm 1 and its
parameters, ``score`` is 1.0 (Algorithm 1 is a rule, not a model with a confidence) and the result selects GO.
Hand labels are not written as annotations: Label Studio would attribute them to whoever imports the file.
"""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

from pipeline.export.output import ExportReport, folder_size, marker_doc, staged_folder, write_bytes, write_json
from pipeline.export.select import Algorithm1Params, ExportFrame, Selection
from schemas.layout import ExportLayout
from schemas.progress import report_progress

FROM_NAME = "label"  # the Choices tag
TO_NAME = "image"  # the Image tag
CHOICES = (("GO", "g", "go"), ("NO GO", "n", "no_go"), ("unsure", "u", "unsure"))  # value, hotkey, our label
CHOICE_OF = {ours: value for value, _key, ours in CHOICES}
DEFAULT_URL_PREFIX = "/data/local-files/?d="


def label_config() -> str:
    """The labelling config to create the Label Studio project with."""
    choices = "\n".join(f'    <Choice value="{value}" hotkey="{key}"/>' for value, key, _ in CHOICES)
    return ("<View>\n"
            f'  <Image name="{TO_NAME}" value="$image" zoom="true"/>\n'
            '  <Header value="$frame_id"/>\n'
            f'  <Choices name="{FROM_NAME}" toName="{TO_NAME}" choice="single-radio" showInLine="true" '
            'required="true">\n'
            f"{choices}\n"
            "  </Choices>\n"
            "</View>\n")


def model_version(params: tuple[Algorithm1Params, ...]) -> str:
    """``algorithm1 v_th=0.3 past=5 future=3`` (every parameter set of the export, ``;``-separated)."""
    sets = sorted({f"v_th={a.v_th:g} past={a.past} future={a.future}" for a in params})
    return "algorithm1 " + "; ".join(sets) if sets else "algorithm1"


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None


def task(sel: Selection, f: ExportFrame, *, image: str, version: str) -> dict[str, object]:
    """One Label Studio task for frame ``f``."""
    data: dict[str, object] = {
        "image": image, "frame_id": f.frame_id, "recording_id": f.recording_id, "recording": f.recording,
        "stamp_ns": f.stamp_ns, "building": f.building, "split": f.split, "speed_mps": _finite(f.speed_mps),
        "auto_label": f.auto_label, "hand_label": f.hand_label, "hand_annotator": f.annotator,
    }
    out: dict[str, object] = {"data": data}
    if f.auto_label == "positive":
        out["predictions"] = [{"model_version": version, "score": 1.0, "result": [{
            "id": f"a1-{f.name}"[:64], "from_name": FROM_NAME, "to_name": TO_NAME, "type": "choices",
            "value": {"choices": [CHOICE_OF["go"]]}}]}]
    return out


def write_labelstudio(sel: Selection, out: Path, *, embed: bool = False,
                      url_prefix: str = DEFAULT_URL_PREFIX) -> ExportReport:
    """Write the ``labelstudio`` export of ``sel`` to the folder ``out`` (see the module docstring).

    Raises:
        ExportError: ``out`` exists and is not an earlier export, or an image is missing.
    """
    version = model_version(sel.algorithm1)
    with staged_folder(out) as tmp, report_progress() as prog:
        bar = prog.add_task("export labelstudio", total=len(sel), info="")
        lay = ExportLayout(tmp)
        with lay.ls_tasks.open("w", encoding="utf-8") as fh:
            fh.write("[")
            for n, f in enumerate(sel.frames()):
                png = sel.image_bytes(f)
                rel = lay.ls_image_relpath(f.name)
                if embed:
                    image = "data:image/png;base64," + base64.b64encode(png).decode()
                else:
                    write_bytes(tmp / rel, png)
                    image = url_prefix + rel
                fh.write(("\n" if n == 0 else ",\n")
                         + json.dumps(task(sel, f, image=image, version=version), sort_keys=True, allow_nan=False))
                prog.advance(bar)
            fh.write("\n]\n")
        write_bytes(lay.ls_config, label_config().encode())
        write_json(lay.marker, marker_doc("labelstudio", sel, {"embed": embed, "url_prefix": url_prefix,
                                                               "model_version": version}))
        files, size = folder_size(tmp)
    return ExportReport("labelstudio", out, len(sel), sel.counts, sel.left_out, sel.algorithm1, files, size)
