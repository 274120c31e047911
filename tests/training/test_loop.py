"""The step loop's budget: when it counts as having cut a stage short, and what the user is told."""

from __future__ import annotations

from training.loop import budget_cut, budget_warning


def test_budget_cut_only_when_the_budget_ended_the_stage_before_its_steps() -> None:
    assert budget_cut(608, 1200, 480.2, 480.0)
    assert not budget_cut(1200, 1200, 480.2, 480.0)  # all steps: the budget did not matter
    assert not budget_cut(608, 1200, 100.0, 480.0)  # interrupted, not cut: it resumes
    assert not budget_cut(608, 1200, 900.0, 0.0)  # no budget
    assert not budget_cut(5, 0, 900.0, 480.0)  # steps not known


def test_budget_warning_names_stage_counts_and_the_way_to_the_full_schedule() -> None:
    line = budget_warning("invgen", 451, 1100, 240.0)
    assert line.startswith("WARNING: invgen: its 240 s budget stopped it at 451 of 1,100 steps (41% of the schedule")
    assert "--set invgen.budget_s=0" in line
