"""The chance check: does a variant do better than a coin on each held-out building?

Every evaluation runs it on each validation building and each test building, one building at a time (a pooled
figure can hide one building scored backwards). A building is flagged when:

* ``auroc``: the AUROC of the variant's score is below 0.5 (it ranks the building's GO frames below its NO GO
  frames more often than not);
* ``one_class``: one class is predicted for :data:`ONE_CLASS_SHARE` (95 %) or more of the building's frames (a
  model that calls every frame NO GO scores 0.5 on a balanced set and is of no use to a robot);
* ``inverted``: the ranking inverts between the hold-out recording inside the train buildings (the FC layer's
  early-stopping hold-out, AUROC above 0.5) and the held-out building (AUROC below 0.5): the hold-out did not
  predict the new building.

Each flag is one :class:`ChanceFlag`; :func:`flag_line` is the ``WARNING:`` line that names the variant and the
figure, :func:`card_alert` the bold line at the top of the card, :func:`table_flag` the short flag of its Table
IV row. A building with one class only has no AUROC; it is checked for ``one_class`` alone.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import asdict, dataclass
from typing import Any

import numpy as np
import numpy.typing as npt

from training.metrics import auroc

ONE_CLASS_SHARE = 0.95  # one class predicted for at least this share of a building's frames
CHANCE_AUROC = 0.5
RULES = ("auroc", "one_class", "inverted")
SPLIT_WORDS = {"val": "validation", "test": "test"}


@dataclass(frozen=True)
class ChanceFlag:
    """One building on which a variant is no better than chance, and the figure that says so."""

    variant: str
    split: str  # "val" or "test"
    building: str
    rule: str  # one of RULES
    figure: str  # e.g. "AUROC 0.016", "NO GO for 100% of 200 frames", "hold-out AUROC 1.000 -> AUROC 0.002"

    def line(self) -> str:
        """``WARNING: fc-RDF is no better than chance on validation building building_d: AUROC 0.016 < 0.5``."""
        return flag_line(self)

    def to_dict(self) -> dict[str, str]:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> ChanceFlag:
        return cls(**{k: str(d[k]) for k in ("variant", "split", "building", "rule", "figure")})


def flag_line(flag: ChanceFlag) -> str:
    """The log's ``WARNING:`` line for one flag."""
    what = {"auroc": f"{flag.figure} < {CHANCE_AUROC}",
            "one_class": f"{flag.figure} (>= {ONE_CLASS_SHARE:.0%}: one class for almost every frame)",
            "inverted": f"the ranking inverts: {flag.figure}"}[flag.rule]
    return (f"WARNING: {flag.variant} is no better than chance on {SPLIT_WORDS.get(flag.split, flag.split)} "
            f"building {flag.building}: {what}")


def check_building(variant: str, split: str, building: str, go: npt.NDArray[np.bool_], pred: npt.NDArray[np.bool_],
                   score: npt.NDArray[np.float64], holdout_auroc: float | None = None) -> list[ChanceFlag]:
    """The flags of one building's frames (``go`` the labels, ``pred`` the calls, ``score`` higher = GO)."""
    n = int(go.size)
    if n == 0:
        return []
    out: list[ChanceFlag] = []
    a = auroc(go, score)
    if a is not None and a < CHANCE_AUROC:
        if holdout_auroc is not None and holdout_auroc > CHANCE_AUROC:
            out.append(ChanceFlag(variant, split, building, "inverted",
                                  f"hold-out recording AUROC {holdout_auroc:.3f} -> {building} AUROC {a:.3f}"))
        out.append(ChanceFlag(variant, split, building, "auroc", f"AUROC {a:.3f}"))
    n_go = int(pred.sum())
    share = max(n_go, n - n_go) / n
    if share >= ONE_CLASS_SHARE:
        cls = "GO" if n_go >= n - n_go else "NO GO"
        out.append(ChanceFlag(variant, split, building, "one_class", f"{cls} for {share:.0%} of {n} frames"))
    return out


def check_split(variant: str, split: str, buildings: Sequence[str], go: npt.NDArray[np.bool_],
                pred: npt.NDArray[np.bool_], score: npt.NDArray[np.float64],
                holdout_auroc: float | None = None) -> list[ChanceFlag]:
    """:func:`check_building` for each building of a split (``buildings`` gives each frame's building)."""
    names = np.asarray(buildings, dtype=object)
    out: list[ChanceFlag] = []
    for b in sorted(set(buildings)):
        m = names == b
        out += check_building(variant, split, str(b), go[m], pred[m], score[m], holdout_auroc)
    return out


def card_alert(flags: Iterable[ChanceFlag]) -> str:
    """The bold line at the top of a card ('' when nothing is flagged)."""
    fl = list(flags)
    if not fl:
        return ""
    where = "; ".join(f"{SPLIT_WORDS.get(f.split, f.split)} building {f.building}: {f.figure}" for f in fl)
    return (f"**WARNING: this model is no better than chance on a held-out building ({where}). Do not use it on a "
            "new building; see the chance check under the results.**")


def table_flag(flags: Iterable[ChanceFlag]) -> str | None:
    """The short flag of a Table IV row, e.g. ``CHANCE: val building_d AUROC 0.016; test building_e one class``;
    None when nothing is flagged."""
    fl = list(flags)
    if not fl:
        return None
    return "CHANCE: " + "; ".join(f"{f.split} {f.building} {f.figure}" for f in fl)


def flags_of(metrics: Mapping[str, Any]) -> list[ChanceFlag]:
    """The flags recorded in a variant's ``metrics.json`` (its ``chance`` block; none when absent)."""
    block = metrics.get("chance")
    if not isinstance(block, Mapping):
        return []
    return [ChanceFlag.from_dict(d) for d in block.get("flags", []) if isinstance(d, Mapping)]


def chance_block(flags: Sequence[ChanceFlag], checked: Mapping[str, Sequence[str]]) -> dict[str, Any]:
    """The ``chance`` block of ``metrics.json``: the buildings checked per split, the rules and the flags."""
    return {"checked": {k: list(v) for k, v in checked.items()}, "one_class_share": ONE_CLASS_SHARE,
            "flags": [f.to_dict() for f in flags], "ok": not flags}


def chance_section(block: Mapping[str, Any]) -> str:
    """The card's chance check paragraph: which buildings were checked and what was flagged."""
    checked = "; ".join(f"{k}: {', '.join(v)}" for k, v in block["checked"].items())
    if block["ok"]:
        return (f"\n\nChance check ({checked}): on every held-out building the AUROC is at least 0.5, neither class "
                f"takes {block['one_class_share']:.0%} of the calls, and the ranking does not invert against the "
                "hold-out recording.")
    lines = [ChanceFlag.from_dict(f).line() for f in block["flags"]]
    return f"\n\n**Chance check ({checked}):**\n\n" + "\n".join(f"- {ln}" for ln in lines)
