"""Agreement between annotators: Cohen's kappa on the frames two annotators both labelled."""

from __future__ import annotations

from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass


def cohen_kappa(a: Sequence[str], b: Sequence[str]) -> float | None:
    """Cohen's kappa of two annotators' labels of the same items (``a[i]`` and ``b[i]`` label item ``i``).

    ``kappa = (p_o - p_e) / (1 - p_e)`` with ``p_o`` the observed agreement and ``p_e`` the agreement expected
    from each annotator's label frequencies. Every distinct label (``go``, ``no_go``, ``unsure``) is a category.
    When both annotators used one and the same label throughout (``p_e == 1``), agreement is perfect and 1.0 is
    returned.

    Returns:
        kappa in [-1, 1], or None when there are no items.

    Raises:
        ValueError: ``a`` and ``b`` differ in length.
    """
    if len(a) != len(b):
        raise ValueError(f"cohen_kappa: {len(a)} labels against {len(b)}")
    n = len(a)
    if n == 0:
        return None
    p_o = sum(x == y for x, y in zip(a, b, strict=True)) / n
    ca, cb = Counter(a), Counter(b)
    p_e = sum(ca[k] * cb[k] for k in ca.keys() | cb.keys()) / (n * n)
    if p_e >= 1.0:
        return 1.0
    return (p_o - p_e) / (1.0 - p_e)


@dataclass(frozen=True)
class Agreement:
    """Agreement of two annotators on the frames both labelled."""

    annotator_a: str
    annotator_b: str
    overlap: int  # frames labelled by both
    agreed: int
    kappa: float | None  # None when overlap == 0
    disagreements: tuple[tuple[str, str, str], ...]  # (frame_id, label by a, label by b), sorted by frame

    @property
    def observed(self) -> float | None:
        """Fraction of overlapping frames with the same label (None without overlap)."""
        return self.agreed / self.overlap if self.overlap else None


def agreement(annotator_a: str, labels_a: Mapping[str, str], annotator_b: str,
              labels_b: Mapping[str, str]) -> Agreement:
    """Compare two annotators' current labels (``frame_id -> label``) on the frames both labelled."""
    common = sorted(labels_a.keys() & labels_b.keys())
    la, lb = [labels_a[f] for f in common], [labels_b[f] for f in common]
    dis = tuple((f, x, y) for f, x, y in zip(common, la, lb, strict=True) if x != y)
    return Agreement(annotator_a, annotator_b, len(common), len(common) - len(dis), cohen_kappa(la, lb), dis)
