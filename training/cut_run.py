"""Whether a run's figures come from a cut schedule, and the words that say so.

A stage runs its configured steps; a wall-clock budget (``gan.budget_s``, ``invgen.budget_s``, ``fc.budget_s``)
is an opt-in guard, off in the cpu profile. When a budget does stop a stage short of its steps, the run is a
*cut run*: its model depends on how busy the machine was. Every evaluation records the cut stages in each
variant's ``metrics.json`` (``cut_run``); the card's first line, Table IV's title and the command's last line
say so (:func:`cut_alert`, :func:`cut_title`, :func:`cut_last_line`). The smoke profile's figures mean nothing
at all, and say that the same way (:func:`smoke_alert`).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from typing import TYPE_CHECKING, Any

from training.loop import budget_cut

if TYPE_CHECKING:
    from training.checkpoint import Backbone, Checkpoint

SMOKE = "smoke"


def stage_cut(stage: str, ckpt: Checkpoint, steps: int, budget_s: float) -> str | None:
    """``gan: 321 of 1,200 steps (its 480 s budget)`` when the budget cut the stage, else None."""
    if not budget_cut(ckpt.step, steps, ckpt.elapsed_s, budget_s):
        return None
    return f"{stage}: {ckpt.step:,} of {steps:,} steps (its {budget_s:g} s budget)"


def backbone_cuts(backbone: Backbone) -> list[str]:
    """The GAN and Gen^-1 stages a budget cut (empty for a run on its full schedule)."""
    g, i = backbone.gan, backbone.invgen
    gc, ic = g.train_config.gan, i.train_config.invgen
    return [c for c in (stage_cut("gan", g, gc.steps, gc.budget_s), stage_cut("invgen", i, ic.steps, ic.budget_s))
            if c is not None]


def fc_cut(ckpt: Checkpoint) -> str | None:
    """``fc-RDF: stopped by the fc budget at epoch 30`` when the FC budget ended the variant's fit, else None."""
    if ckpt.extra.get("budget_cut"):
        return f"{ckpt.extra.get('subset', '?')} FC layer: stopped by the fc budget at epoch {ckpt.step}"
    return None


def cuts_of(metrics: Iterable[Mapping[str, Any]]) -> list[str]:
    """Every cut recorded in some variants' ``metrics.json`` contents, once each, in order."""
    out: list[str] = []
    for m in metrics:
        for c in m.get("cut_run") or []:
            if str(c) not in out:
                out.append(str(c))
    return out


def cut_alert(cuts: Sequence[str]) -> str:
    """The card's first line for a cut run ('' otherwise)."""
    if not cuts:
        return ""
    return (f"**FIGURES FROM A CUT RUN: a wall-clock budget stopped {'; '.join(cuts)}. The model depends on how "
            "busy the machine was; re-run without the budget (`--set gan.budget_s=0 --set invgen.budget_s=0 --set "
            "fc.budget_s=0`) for the profile's model.**")


def cut_title(cuts: Sequence[str]) -> str:
    """The suffix of Table IV's title for a cut run ('' otherwise)."""
    return f" (FIGURES FROM A CUT RUN: {'; '.join(cuts)})" if cuts else ""


def cut_last_line(cuts: Sequence[str]) -> str | None:
    """The last line a command prints after a cut run (None otherwise)."""
    if not cuts:
        return None
    return (f"WARNING: these figures come from a cut run ({'; '.join(cuts)}): a budget stopped the schedule, so "
            "they depend on the machine's load; re-run with the budgets off (`--set gan.budget_s=0 --set "
            "invgen.budget_s=0 --set fc.budget_s=0`)")


def smoke_alert(profile: str) -> str:
    """The card's (and Table IV's) line for the smoke profile ('' for any other profile)."""
    if profile != SMOKE:
        return ""
    return ("**SMOKE PROFILE: a set-up check of a few steps per stage. Its figures mean nothing about the model or "
            "the data; train with `--profile cpu` (or `paper`) for figures.**")
