"""A fisheye crop that does not fit the frame is said so, with what was measured; a size mismatch suggests only
the profiles that fit. Frames: a synthetic flat one, a synthetic THETA S one, and (when ../shared is there) the
real 848x480 GoPro clip and the real Gear 360 dual-fisheye still."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from pipeline.errors import IngestError
from pipeline.ingest.crop import fisheye_fit_problem, resolve_crop
from tests.logfixtures import write_log
from tests.pipeline.ingest.conftest import REAL, run_ingest
from tests.pipeline.ingest.test_crop import GEAR360, theta_frame, upright_pattern

GOPRO = REAL / "gopro_max_walk_gpmf" / "max-heromode.mp4"


def flat_frame(width: int = 848, height: int = 480, seed: int = 0) -> np.ndarray:
    """An ordinary camera's view: a textured scene to every edge (sky, wall, floor), no black anywhere."""
    rng = np.random.default_rng(seed)
    img = np.empty((height, width, 3), np.uint8)
    img[: height // 3] = (150, 180, 220)
    img[height // 3 : 2 * height // 3] = (170, 150, 120)
    img[2 * height // 3 :] = (90, 100, 80)
    noise = rng.integers(-25, 25, img.shape)
    return np.clip(img.astype(int) + noise, 0, 255).astype(np.uint8)


def test_dual_fisheye_on_a_flat_frame_warns_with_the_measured_reason() -> None:
    frame = flat_frame()
    spec = resolve_crop("dual-fisheye", 848, 480)
    why = fisheye_fit_problem(spec, frame)
    assert why is not None
    assert why.startswith("--camera dual-fisheye does not seem to fit these frames: no dark border around the front "
                          "lens circle (centre (212, 240), radius 212): 0% of the pixels just outside it are dark")
    assert "the frame is 848x480 (aspect 1.77; two lens circles side by side are 2:1)" in why
    assert "--camera plain" in why
    assert fisheye_fit_problem(resolve_crop("plain", 848, 480), frame) is None


def test_a_real_fisheye_layout_passes() -> None:
    theta = theta_frame(1280, {"front": upright_pattern(400), "back": upright_pattern(400)})
    for lens in ("front", "back"):
        assert fisheye_fit_problem(resolve_crop("theta-s-1280", 1280, 720, lens=lens), theta) is None
    dual = np.zeros((480, 960, 3), np.uint8)  # two lit circles side by side on black
    for cx in (240, 720):
        cv2.circle(dual, (cx, 240), 236, (120, 140, 90), -1)
    assert fisheye_fit_problem(resolve_crop("dual-fisheye", 960, 480), dual) is None
    flat = flat_frame(1280, 720)
    assert "no dark border" in str(fisheye_fit_problem(resolve_crop("theta-s-1280", 1280, 720), flat))


@pytest.mark.skipif(not GOPRO.exists() or not GEAR360.exists(), reason="shared real fixtures absent")
def test_the_real_gopro_clip_is_flagged_and_the_real_gear360_still_is_not() -> None:
    cap = cv2.VideoCapture(str(GOPRO))
    ok, bgr = cap.read()
    cap.release()
    assert ok
    frame = cv2.cvtColor(bgr, cv2.COLOR_BGR2RGB)
    assert frame.shape[:2] == (480, 848)
    assert "no dark border" in str(fisheye_fit_problem(resolve_crop("dual-fisheye", 848, 480), frame))
    gear = cv2.cvtColor(cv2.imread(str(GEAR360)), cv2.COLOR_BGR2RGB)
    for lens in ("front", "back"):
        assert fisheye_fit_problem(resolve_crop("dual-fisheye", 2560, 1280, lens=lens), gear) is None


def test_ingest_with_a_dual_fisheye_profile_on_flat_frames_says_so(tmp_path: Path) -> None:
    log = write_log(tmp_path / "logs" / "hall" / "flat.mcap", "mcap", n_frames=30, width=848, height=480,
                    frame_fn=lambda i, w, h: flat_frame(w, h, i)).path
    res = run_ingest(log, "--dataset", tmp_path / "ds", "--camera", "dual-fisheye")
    assert res.exit_code == 0, res.output
    assert "warning: " in res.stderr and "--camera dual-fisheye does not seem to fit these frames" in res.stderr


def test_a_size_mismatch_suggests_only_profiles_that_fit() -> None:
    with pytest.raises(IngestError) as err:
        resolve_crop("theta-s-1280", 848, 480)
    msg = str(err.value)
    assert msg.startswith("--camera: frames are 848x480 but theta-s-1280 expects 1280x720; pick dual-fisheye")
    assert "theta-s-1920" not in msg and "plain" in msg
    with pytest.raises(IngestError, match=r"expects 1280x720; pick theta-s-1920 \(this frame size\), or dual-fish"):
        resolve_crop("theta-s-1280", 1920, 1080)
