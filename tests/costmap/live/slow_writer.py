"""A recorder for the follow test: writes a small robot MCAP slowly, in small chunks, from its own process.

    python -m tests.costmap.live.slow_writer OUT.mcap N_FRAMES DELAY_S

Each camera frame waits ``DELAY_S`` before it is written (a 15 Hz camera in real time waits 1/15 s), so the file
grows while a reader follows it. When the file is complete, ``OUT.mcap.done`` holds the wall-clock time (s).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import numpy.typing as npt

from tests.logfixtures import fixture_frame, write_log


def main(out: Path, n_frames: int, delay_s: float) -> None:
    def slow_frame(i: int, width: int, height: int) -> npt.NDArray[np.uint8]:
        time.sleep(delay_s)
        return fixture_frame(i, width, height)

    write_log(out, "mcap", n_frames=n_frames, fps=15.0, frame_fn=slow_frame, yaw_rate_profile=lambda t: 0.2,
              mcap_chunk_size=96_000)
    Path(f"{out}.done").write_text(f"{time.time():.6f}\n")


if __name__ == "__main__":
    main(Path(sys.argv[1]), int(sys.argv[2]), float(sys.argv[3]))
