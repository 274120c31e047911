"""What an exported GO / NO GO model expects of its input, and the manifest that travels with it.

An exported model (``gonogo-train export``: ONNX or ``torch.export`` pt2) takes uint8 RGB images N x 3 x S x S and
returns N probabilities of GO; its normalisation is inside the graph. The :class:`ExportManifest` travels with the
file (ONNX ``metadata_props`` key :data:`METADATA_KEY`, pt2 ``extra_files`` entry :data:`PT2_EXTRA_FILE`, and a JSON
file beside it, :func:`schemas.layout.export_manifest_path`), so a robot needs nothing else of the training run:

- ``contract`` (:class:`InputContract`): how frames must be made before the model sees them: the crop (the full key
  of each crop geometry the model was trained on, not only the profile's name, since geometry can change under a
  name), the side S, the colour order, the sample rate it was trained at and Algorithm 1's parameters (for a live
  runner that calibrates from the auto-positives it sees);
- ``threshold``: the probability at and above which a frame is GO;
- ``metrics``: the model card's test metrics;
- ``calibration``: a per-building calibration mode and which statistics the exported graph holds.

Readers refuse a manifest of a newer ``format_version`` (:class:`ContractError`).
"""

from __future__ import annotations

import json
from dataclasses import asdict, dataclass, field
from typing import Any

from schemas.errors import GoNoGoError

FORMAT_VERSION = 1
METADATA_KEY = "gonogo.manifest"  # ONNX metadata_props key holding the manifest JSON
PT2_EXTRA_FILE = "gonogo_manifest.json"  # torch.export.save extra_files entry holding the manifest JSON
INPUT_NAME = "images"
OUTPUT_NAME = "p_go"
FORMATS = ("onnx", "pt2")
COLOR_ORDER = "RGB"


class ContractError(GoNoGoError):
    """A model's input contract is missing, unreadable, or does not match the frames a source gives."""


@dataclass(frozen=True)
class CropContract:
    """One crop geometry the model was trained on (``pipeline.ingest.crop.CropSpec`` as data).

    ``key`` is the crop's digest (``CropSpec.key``: profile, lens, frame size, centre, half-size, mask, rotation and
    output size); ``geometry`` the resolved fields when they are known (THETA S profiles, whose frame size the
    profile fixes), else None. ``key_source`` says where the key came from: ``images`` (the dataset's image file
    names) or ``resolved`` (resolved from the profile, for datasets whose file names carry no key).
    """

    profile: str
    lens: str
    out_size: int
    key: str | None = None
    key_source: str = "images"
    lens_center: tuple[float, float] | None = None
    lens_radius: float | None = None
    rotate: int | None = None
    geometry: dict[str, Any] | None = None

    def describe(self) -> str:
        size = f" {self.geometry['width']}x{self.geometry['height']}" if self.geometry else ""
        return f"{self.profile}{size} {self.lens} lens -> {self.out_size} px (key {self.key or 'unknown'})"

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> CropContract:
        values = dict(data)
        if values.get("lens_center") is not None:
            values["lens_center"] = tuple(float(v) for v in values["lens_center"])
        return cls(**values)


@dataclass(frozen=True)
class InputContract:
    """How the frames a model sees must be made (see the module docstring)."""

    image_size: int  # the model's input side S
    crops: tuple[CropContract, ...]
    sample_rate_hz: float  # the rate frames were sampled at for training (ingest --fps)
    color_order: str = COLOR_ORDER
    sample_hz: tuple[float, ...] = ()  # the sampled sequences' measured rates in the training data
    v_th: float = 0.3  # Algorithm 1 (the live runner's online auto-positives)
    past: int = 5
    future: int = 3
    buildings: tuple[str, ...] = ()  # the train buildings

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> InputContract:
        try:
            values = dict(data)
            values["crops"] = tuple(CropContract.from_dict(c) for c in values["crops"])
            values["sample_hz"] = tuple(float(v) for v in values.get("sample_hz", ()))
            values["buildings"] = tuple(str(v) for v in values.get("buildings", ()))
            return cls(**values)
        except (KeyError, TypeError, ValueError) as err:
            raise ContractError("input contract", f"incomplete or unknown fields ({err})",
                                "re-export the model with this version of gonogo-data") from err


@dataclass(frozen=True)
class ExportManifest:
    """Everything an exported model file carries besides its graph."""

    variant: str
    format: str  # onnx | pt2
    threshold: float
    contract: InputContract
    metrics: dict[str, Any] = field(default_factory=dict)
    calibration: dict[str, Any] = field(default_factory=lambda: {"mode": "none"})
    source: dict[str, Any] = field(default_factory=dict)  # run, checkpoint token, code version, exported_at ...
    input: dict[str, Any] = field(default_factory=dict)  # name, dtype, layout, shape
    output: dict[str, Any] = field(default_factory=dict)
    format_version: int = FORMAT_VERSION

    def to_json(self) -> str:
        return json.dumps(asdict(self), indent=2, sort_keys=True, default=str)

    @classmethod
    def from_json(cls, text: str, where: object) -> ExportManifest:
        """Parse a manifest.

        Raises:
            ContractError: not JSON, incomplete, or of a newer format version.
        """
        try:
            data = json.loads(text)
        except json.JSONDecodeError as err:
            raise ContractError(where, f"the model's manifest is not JSON ({err})", "re-export the model") from err
        if not isinstance(data, dict):
            raise ContractError(where, "the model's manifest is not a JSON object", "re-export the model")
        if int(data.get("format_version", 0)) > FORMAT_VERSION:
            raise ContractError(where, f"manifest format version {data['format_version']} is newer than "
                                f"{FORMAT_VERSION}", "upgrade gonogo-data")
        try:
            data["contract"] = InputContract.from_dict(data["contract"])
            return cls(**data)
        except (KeyError, TypeError) as err:
            raise ContractError(where, f"the model's manifest is incomplete ({err})", "re-export the model") from err
