"""The live chance check: over its first frames, does the model call the road ahead NO GO while the robot drives it?

A robot that moves steadily forward (Algorithm 1's auto-positives: speed above ``v_th`` over the frames
``[i - past, i + future]``) is driving through space it could enter; a model that calls most of those frames NO GO,
or calls every frame NO GO while the robot drove forward on some, is no better than chance on this building. Where
every frame is NO GO and the robot never drove steadily forward, or every frame is GO, the robot's motion does not
contradict the model (Algorithm 1 can confirm GO, never NO GO): the line says that, and asks for a check where the
robot meets an obstacle, rather than calling the model chance (the demo's test recording starts with 30 frames of
open floor, every one of them truly GO).
:class:`ChanceWatch` looks at the first
``n`` classified frames once and gives one ``WARNING`` line when either holds (:data:`MOSTLY`: more than half of
the positives NO GO). A stream shorter than ``n`` frames is judged at its end on what it had (at least
:data:`MIN_FRAMES`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from pipeline.ingest.algorithm1 import auto_labels

MOSTLY = 0.5  # more than this share of the moving-forward frames called NO GO
MIN_FRAMES = 10  # fewer frames than this say nothing
MIN_POSITIVES = 5  # the positive rule needs at least this many moving-forward frames


@dataclass
class ChanceWatch:
    """Collects (slot, speed, GO call) of the first ``n`` frames and judges them once."""

    n: int
    v_th: float
    past: int
    future: int
    slots: list[int] = field(default_factory=list)
    speeds: list[float] = field(default_factory=list)
    calls: list[bool] = field(default_factory=list)
    judged: bool = False

    def add(self, slot: int, speed: float, go: bool) -> str | None:
        """Record one classified frame; the warning (without ``WARNING:``) once the ``n``-th frame is in, else None."""
        if self.judged or self.n <= 0:
            return None
        self.slots.append(slot)
        self.speeds.append(speed)
        self.calls.append(bool(go))
        return self.judge() if len(self.slots) >= self.n else None

    def finish(self) -> str | None:
        """At the end of a stream shorter than ``n`` frames: judge what there was (None when already judged)."""
        if self.judged or len(self.slots) < MIN_FRAMES:
            return None
        return self.judge()

    def judge(self) -> str | None:
        """The warning for the frames collected so far, or None; judges only once."""
        self.judged = True
        n = len(self.slots)
        calls = np.asarray(self.calls, bool)
        speeds = np.nan_to_num(np.asarray(self.speeds, np.float64), nan=-np.inf)
        positive = auto_labels(np.asarray(self.slots, np.int64), speeds, v_th=self.v_th, past=self.past,
                               future=self.future)
        n_pos = int(positive.sum())
        no_go_pos = int((positive & ~calls).sum())
        if n_pos >= MIN_POSITIVES and no_go_pos > MOSTLY * n_pos:
            return (f"over its first {n} frames the robot moved steadily forward (Algorithm 1 positives, v > "
                    f"{self.v_th:g} m/s) on {n_pos} frames and the model called {no_go_pos} of them NO GO "
                    f"({no_go_pos / n_pos:.0%}): it is no better than chance on this building; do not drive on "
                    "its costmap without checking it (a calibrated variant, or a model trained on more buildings)")
        if calls.all() or not calls.any():
            cls = "GO" if calls.all() else "NO GO"
            if cls == "NO GO" and n_pos == 0:  # the robot's own motion does not contradict it: say so, not "chance"
                return (f"the model called every one of its first {n} frames NO GO, and the robot never drove "
                        "steadily forward over them (a start at an obstacle, or a model that calls everything NO "
                        "GO): check it on a stretch the robot drives before trusting its costmap")
            if cls == "GO":  # motion can confirm GO but never contradict it: a right call and a broken model agree
                return (f"the model called every one of its first {n} frames GO ({n_pos} of them driving steadily "
                        "forward): the robot's motion can confirm a GO call but never contradict one, so this is "
                        "open space ahead or a model that calls everything GO (no better than chance); check its "
                        "calls where the robot meets an obstacle before trusting its costmap")
            return (f"the model called every one of its first {n} frames NO GO, while the robot drove steadily "
                    f"forward over {n_pos} of them: it is no better than chance on this building; do not drive on "
                    "its costmap without checking it")
        return None
