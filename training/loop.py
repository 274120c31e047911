"""What the step-based trainers share: a wall-clock budget, periodic checkpoints and a progress bar."""

from __future__ import annotations

import time
import uuid
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from schemas.progress import interactive, note, report_progress
from training.checkpoint import Checkpoint, save_checkpoint

Log = Callable[[str], None]


def default_log(message: str) -> None:
    """Print a status line on stderr (the command line's console, see :mod:`schemas.progress`)."""
    note(message)


@dataclass(frozen=True)
class StageResult:
    """What a training stage did."""

    stage: str
    checkpoint: Path
    step: int
    elapsed_s: float
    images_per_s: float  # over this invocation's steps (0 when nothing was trained)
    done: bool
    skipped: bool  # already complete, nothing trained
    last: dict[str, float]  # the last values of the logged series
    planned_steps: int = 0  # the configured step count (0: not known)
    budget_s: float = 0.0  # the configured wall-clock budget (0: none)

    @property
    def cut_by_budget(self) -> bool:
        """Whether the wall-clock budget ended the stage before its configured steps."""
        return budget_cut(self.step, self.planned_steps, self.elapsed_s, self.budget_s)

    def summary(self) -> str:
        if self.skipped:
            line = f"{self.stage}: already trained ({self.step} steps); --restart trains it again"
        else:
            losses = ", ".join(f"{k} {v:.4f}" for k, v in self.last.items())
            line = (f"{self.stage}: {self.step} steps, {self.elapsed_s:.0f} s in total, {self.images_per_s:.1f} "
                    f"images/s{'; ' + losses if losses else ''} -> {self.checkpoint}")
        if self.cut_by_budget:
            line += "\n" + budget_warning(self.stage, self.step, self.planned_steps, self.budget_s)
        return line


def budget_cut(step: int, planned_steps: int, elapsed_s: float, budget_s: float) -> bool:
    """Whether a stage at ``step`` after ``elapsed_s`` was stopped by its budget short of ``planned_steps``."""
    return budget_s > 0 and planned_steps > 0 and step < planned_steps and elapsed_s >= budget_s


def budget_warning(stage: str, step: int, planned_steps: int, budget_s: float) -> str:
    """The line that says a budget cut a stage's schedule (results then depend on the machine's speed)."""
    return (f"WARNING: {stage}: its {budget_s:g} s budget stopped it at {step:,} of {planned_steps:,} steps "
            f"({step / planned_steps:.0%} of the schedule; this machine trains slower than the profile's budget "
            f"assumes): the model is not the profile's; for the full schedule re-run with "
            f"`--set {stage}.budget_s=0` (no ceiling) or a larger budget (the stage resumes from its checkpoint)")


def stage_complete(ckpt: Checkpoint, steps: int, budget_s: float) -> bool:
    """Whether a stage has nothing left to do under the current config (steps reached or budget spent)."""
    return ckpt.step >= steps or (budget_s > 0 and ckpt.elapsed_s >= budget_s)


def run_steps(ckpt: Checkpoint, path: Path, *, stage: str, steps: int, budget_s: float, checkpoint_every_s: float,
              batch_size: int, step_fn: Callable[[int], dict[str, float]], sync_state: Callable[[], None],
              log: Log = default_log, log_every_s: float = 30.0) -> StageResult:
    """Run ``step_fn`` until ``steps`` or the total budget is reached, checkpointing as it goes.

    ``ckpt.elapsed_s`` accumulates over resumptions, so the budget bounds the stage's total training time.
    ``sync_state`` copies the live weights/optimisers into ``ckpt`` before each save.
    """
    start_step = ckpt.step
    t_start = time.perf_counter()
    base_elapsed = ckpt.elapsed_s
    last_save = last_line = t_start
    last: dict[str, float] = {}

    def over_budget() -> bool:
        return budget_s > 0 and ckpt.elapsed_s >= budget_s

    with report_progress() as progress:
        total = steps - start_step
        task = progress.add_task(stage, total=total, info="")
        while ckpt.step < steps and not over_budget():
            last = step_fn(ckpt.step)
            for k, v in last.items():
                ckpt.history.setdefault(k, []).append(float(v))
            ckpt.step += 1
            now = time.perf_counter()
            ckpt.elapsed_s = base_elapsed + (now - t_start)
            rate = (ckpt.step - start_step) * batch_size / max(now - t_start, 1e-9)
            info = " ".join(f"{k} {v:.3f}" for k, v in last.items()) + f" {rate:.0f} img/s"
            if budget_s > 0:
                info += f" {max(0.0, budget_s - ckpt.elapsed_s):.0f}s left"
            progress.update(task, advance=1, info=info)
            if not interactive() and now - last_line >= log_every_s:  # e.g. a log file: a line now and then
                log(f"{stage}: step {ckpt.step}/{steps} {info}")
                last_line = now
            if now - last_save >= checkpoint_every_s:
                sync_state()
                save_checkpoint(path, ckpt)
                last_save = now
    trained = ckpt.step - start_step
    dt = time.perf_counter() - t_start
    ckpt.done = ckpt.step >= steps or over_budget()
    if trained:
        ckpt.token = uuid.uuid4().hex[:16]  # new weights: stages built on the old ones must be redone
    sync_state()
    save_checkpoint(path, ckpt)
    result = StageResult(stage=stage, checkpoint=path, step=ckpt.step, elapsed_s=ckpt.elapsed_s,
                         images_per_s=trained * batch_size / dt if trained else 0.0, done=ckpt.done,
                         skipped=False, last=last, planned_steps=steps, budget_s=budget_s)
    log(result.summary())
    return result
