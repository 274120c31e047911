"""The paper's Table IV, exactly as printed (Hirose et al., GONet), and the variant of ours each row reproduces.

Accuracy, recall, precision and F1 of GO, frame rate and memory for each of its 15 rows, on the paper's own test
set (800 real images, 400 GO and 400 NO GO; Hz and MB on a GeForce GTX TITAN X). ``trivial`` and the ``recon-*``
rows have no counterpart there, and every Table IV row has one of ours.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

from training.variants import CANONICAL_VARIANTS


@dataclass(frozen=True)
class PaperRow:
    """One row of the paper's Table IV, exactly as printed there (the four rates in percent)."""

    group: str  # the row group: "AnoGAN", "GONet unsupervised", "ResNet (ImageNet features)", ...
    model: str  # the row within its group: "R", "R+D+F", "ResNet 50", ...
    accuracy_pct: float
    recall_pct: float  # of GO
    precision_pct: float  # of GO
    f1_pct: float  # of GO, printed x 100 as the others
    hz: float  # frames per second on a GeForce GTX TITAN X
    mb: float  # memory, as the paper reports it, on the same GPU

    @property
    def label(self) -> str:
        """``GONet near-unsupervised: R+D+F``."""
        return f"{self.group}: {self.model}"

    @property
    def accuracy(self) -> float:
        return _fraction(self.accuracy_pct)

    @property
    def recall(self) -> float:
        return _fraction(self.recall_pct)

    @property
    def precision(self) -> float:
        return _fraction(self.precision_pct)

    @property
    def f1(self) -> float:
        return _fraction(self.f1_pct)

    def value(self, metric: str) -> float | None:
        """The paper's figure for one of our metric names (fractions for rates); None where it reports none.

        ``recall`` and ``recall_go`` are the same (GO is the positive class); the paper reports no recall of
        NO GO, no AUROC and no batched rate, and its Hz is per image (our ``hz_batch1``).
        """
        return {"accuracy": self.accuracy, "recall": self.recall, "recall_go": self.recall,
                "precision": self.precision, "f1": self.f1, "hz_batch1": self.hz, "peak_mem_mb": self.mb}.get(metric)


def _fraction(pct: float) -> float:
    return round(pct / 100.0, 6)


_ANOGAN = "AnoGAN"
_UNSUP = "GONet unsupervised"
_RESNET = "ResNet (ImageNet features + trained FC)"
_NEAR = "GONet near-unsupervised"

#: The paper's Table IV in full, in its order (Hirose et al., GONet). Test set: 800 images of the paper's own
#: data, 400 GO and 400 NO GO; GO is the positive class; Hz and MB measured on a GeForce GTX TITAN X.
PAPER_TABLE4: tuple[PaperRow, ...] = (
    PaperRow(_ANOGAN, "R", 57.25, 66.75, 56.09, 60.95, 0.127, 323),
    PaperRow(_ANOGAN, "D", 59.75, 58.50, 60.00, 59.24, 0.127, 323),
    PaperRow(_ANOGAN, "R+D", 60.00, 72.25, 58.03, 64.36, 0.125, 323),
    PaperRow(_UNSUP, "R", 67.88, 66.75, 68.29, 67.51, 175.18, 339),
    PaperRow(_UNSUP, "D", 72.00, 77.50, 69.81, 73.46, 102.381, 352),
    PaperRow(_UNSUP, "R+D", 72.50, 68.50, 74.46, 71.35, 93.07, 354),
    PaperRow(_RESNET, "ResNet 50", 91.63, 95.75, 87.64, 91.52, 34.46, 705),
    PaperRow(_RESNET, "ResNet 152", 92.25, 94.75, 90.23, 92.44, 12.21, 1357),
    PaperRow(_NEAR, "R", 85.38, 83.50, 86.75, 85.10, 175.17, 338),
    PaperRow(_NEAR, "D", 91.63, 94.50, 89.36, 91.86, 103.17, 356),
    PaperRow(_NEAR, "F", 92.25, 95.50, 89.67, 92.49, 329.37, 326),
    PaperRow(_NEAR, "R+D", 91.63, 94.00, 89.74, 91.81, 94.11, 358),
    PaperRow(_NEAR, "D+F", 93.00, 96.50, 90.19, 93.24, 96.41, 357),
    PaperRow(_NEAR, "R+F", 93.13, 95.00, 91.56, 93.25, 119.99, 348),
    PaperRow(_NEAR, "R+D+F", 94.25, 95.75, 92.96, 94.33, 89.69, 359),
)

#: Our variant for each Table IV row (same order); ``trivial`` has none: it is our own colour-shortcut floor.
PAPER_ROW_OF: Mapping[str, PaperRow] = dict(zip(
    ("anogan-R", "anogan-D", "anogan-RD", "unsup-R", "unsup-D", "unsup-RD", "resnet50", "resnet152",
     "fc-R", "fc-D", "fc-F", "fc-RD", "fc-DF", "fc-RF", "fc-RDF"),
    PAPER_TABLE4, strict=True,
))
NO_PAPER_ROW: tuple[str, ...] = tuple(v for v in CANONICAL_VARIANTS if v not in PAPER_ROW_OF)
PAPER_ACCURACY: Mapping[str, float] = {v: r.accuracy for v, r in PAPER_ROW_OF.items()}
PAPER_SOURCE = (
    "the paper's Table IV (Hirose et al., GONet), on its own data: a test set of 800 real images, 400 GO and "
    "400 NO GO; accuracy, recall, precision and F1 of GO; Hz and MB measured on a GeForce GTX TITAN X"
)
PAPER_NOTE = (
    "The paper's figures are on its own data and hardware; ours are on the dataset and hardware stated here, so "
    "the columns compare methods, not datasets or machines. `trivial` and the `recon-*` rows have no Table IV "
    "row; every Table IV row has a variant of ours. (The 92.55 % in the authors' repository README is a later "
    "monocular figure on other data, not Table IV.)"
)
