"""Camera profiles: THETA S geometry (both sizes), parametric dual-fisheye, plain; reduced JPEG decoding.

The THETA S constants changed from the nominal (W/4, W/4) centre with a ``round(W/4 * 275/320)`` half-size to the
authors' own (310, 321) and 275 px at 1280x720, scaled by W/1280 (``schemas.camera``); the tests below that once
encoded (320, 320) now check those constants, the mirrored back lens, and that the crop is GONet's own slice.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

import schemas.camera
from pipeline.errors import IngestError
from pipeline.ingest import crop as crop_module
from pipeline.ingest.crop import resolve_crop, theta_geometry
from pipeline.readers.base import RawFrame
from pipeline.readers.decode import decode_frame

REAL = Path(__file__).resolve().parents[4] / "shared" / "fixtures" / "real"
GEAR360 = REAL / "dual_fisheye_gear360_still" / "extract.png"


def upright_pattern(side: int) -> np.ndarray:
    """RGB: red top third, blue bottom third, a green block on the left of the middle band."""
    img = np.full((side, side, 3), 128, np.uint8)
    img[: side // 3] = (220, 30, 30)
    img[2 * side // 3 :] = (30, 30, 220)
    img[side * 2 // 5 : side * 3 // 5, side // 8 : side * 3 // 8] = (30, 220, 30)
    return img


def theta_frame(width: int, lens_pattern: dict[str, np.ndarray]) -> np.ndarray:
    """A THETA S frame per the geometry contract: each lens stored rotated (front 90 CCW, back 90 CW), its image
    circle (radius W/4) centred on the profile's lens centre to the nearest pixel, clipped at the frame edges."""
    height = width * 9 // 16
    frame = np.zeros((height, width, 3), np.uint8)
    for lens, pat in lens_pattern.items():
        cx, cy, r, _ = theta_geometry(width, lens)
        side = round(2 * r)
        stored = cv2.rotate(cv2.resize(pat, (side, side)),
                            cv2.ROTATE_90_COUNTERCLOCKWISE if lens == "front" else cv2.ROTATE_90_CLOCKWISE)
        yy, xx = np.mgrid[0:side, 0:side]
        inside = (xx + 0.5 - side / 2) ** 2 + (yy + 0.5 - side / 2) ** 2 <= r * r
        x0, y0 = round(cx - r), round(cy - r)
        sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + side, width), min(y0 + side, height)
        region = frame[sy0:sy1, sx0:sx1]
        keep = inside[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0]
        region[keep] = stored[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0][keep]
    return frame


def _regions(out: np.ndarray) -> dict[str, np.ndarray]:
    s = out.shape[0]
    return {
        "top": out[s // 6 : s // 4, s // 3 : 2 * s // 3].reshape(-1, 3).mean(0),
        "bottom": out[3 * s // 4 : 5 * s // 6, s // 3 : 2 * s // 3].reshape(-1, 3).mean(0),
        "left": out[s * 9 // 20 : s * 11 // 20, s * 3 // 16 : s * 5 // 16].reshape(-1, 3).mean(0),
        "right": out[s * 9 // 20 : s * 11 // 20, s * 11 // 16 : s * 13 // 16].reshape(-1, 3).mean(0),
    }


def _assert_upright(out: np.ndarray) -> None:
    r = _regions(out)
    assert r["top"][0] > 150 and r["top"][2] < 80, r
    assert r["bottom"][2] > 150 and r["bottom"][0] < 80, r
    assert r["left"][1] > 150 and r["right"][1] < 150, r
    assert out[0, 0].max() == 0 and out[-1, -1].max() == 0  # masked outside the circle


@pytest.mark.parametrize(("width", "reduce"), [(1280, 4), (1920, 4)])
@pytest.mark.parametrize("lens", ["front", "back"])
def test_crop_theta_s_pattern_lands_upright_through_reduced_jpeg(width: int, reduce: int, lens: str) -> None:
    frame = theta_frame(width, {"front": upright_pattern(400), "back": upright_pattern(400)})
    ok, buf = cv2.imencode(".jpg", cv2.cvtColor(frame, cv2.COLOR_RGB2BGR), [cv2.IMWRITE_JPEG_QUALITY, 95])
    assert ok
    raw = RawFrame(0, 0, None, "jpeg", buf.tobytes())
    spec = resolve_crop(f"theta-s-{width}", width, width * 9 // 16, lens=lens, out_size=128)
    assert spec.reduce_for("jpeg") == reduce
    assert spec.reduce_for("bgr8") == 1
    out = spec.apply(decode_frame(raw, spec.reduce_for("jpeg")))
    assert out.shape == (128, 128, 3) and out.dtype == np.uint8
    _assert_upright(out)
    full = spec.apply(decode_frame(raw, 1))
    assert np.abs(full.astype(int) - out.astype(int)).mean() < 12


def test_theta_s_front_lens_is_gonets_centre_310_321_and_half_275_scaled_by_width() -> None:
    # GONet.py / GONet_S.py (NHirose/GONET): xc, yc = 310, 321 and xyoffset = 275 at 1280x720; 1920x1080 is x1.5
    assert theta_geometry(1280, "front") == (310.0, 321.0, 320.0, 275.0)
    assert theta_geometry(1920, "front") == (465.0, 481.5, 480.0, 412.5)
    for name, (w, h), (cx, cy, half) in (("theta-s-1280", (1280, 720), (310.0, 321.0, 275.0)),
                                         ("theta-s-1920", (1920, 1080), (465.0, 481.5, 412.5))):
        spec = resolve_crop(name, w, h, lens="front")
        assert (spec.cx, spec.cy, spec.half, spec.mask_radius, spec.rotate_cw) == (cx, cy, half, half, 90)


def test_theta_s_back_lens_mirrors_the_front_about_the_frame_centre_line() -> None:
    assert theta_geometry(1280, "back") == (970.0, 321.0, 320.0, 275.0)
    assert theta_geometry(1920, "back") == (1455.0, 481.5, 480.0, 412.5)
    for name, (w, h) in crop_module.THETA_SIZES.items():
        front, back = (resolve_crop(name, w, h, lens=lens) for lens in ("front", "back"))
        assert back.cx == w - front.cx and back.cy == front.cy
        assert back.half == front.half and back.mask_radius == front.mask_radius
        assert (front.rotate_cw, back.rotate_cw) == (90, 270)  # stored rotated in opposite directions


def test_theta_s_front_crop_is_gonets_own_slice_mask_and_rotation() -> None:
    """At 1280x720 the crop is GONet's preprocessing: ``img[321-275:321+275, 310-275:310+275]``, black outside the
    inscribed circle, ``transpose`` + ``flip(1)``, then resized (here with area interpolation, as ingest does)."""
    rng = np.random.default_rng(3)
    frame = cv2.GaussianBlur(rng.integers(0, 256, (720, 1280, 3), dtype=np.uint8), (0, 0), 2)
    xc, yc, r = 310, 321, 275
    yy, xx = np.mgrid[0:720, 0:1280]
    outside = (xx + 0.5 - xc) ** 2 + (yy + 0.5 - yc) ** 2 > r * r
    masked = frame.copy()
    masked[outside] = 0
    cut = cv2.flip(cv2.transpose(masked[yc - r:yc + r, xc - r:xc + r]), 1)
    gonet = cv2.resize(cut, (128, 128), interpolation=cv2.INTER_AREA)
    ours = resolve_crop("theta-s-1280", 1280, 720, lens="front").apply(frame)
    assert np.abs(ours.astype(int) - gonet.astype(int)).max() <= 1


def test_theta_s_profiles_are_the_shared_geometry_objects() -> None:
    assert crop_module.THETA_S_PROFILES is schemas.camera.THETA_S_PROFILES
    assert crop_module.THETA_SIZES == {"theta-s-1280": (1280, 720), "theta-s-1920": (1920, 1080)}


def test_crop_auto_detects_theta_and_plain() -> None:
    theta = theta_frame(1280, {"front": upright_pattern(300), "back": upright_pattern(300)})
    assert resolve_crop("auto", 1280, 720, first_frame=theta).profile == "theta-s-1280"
    ordinary = np.full((720, 1280, 3), 120, np.uint8)
    auto = resolve_crop("auto", 1280, 720, first_frame=ordinary)
    assert auto.profile == "plain" and auto.lens == "plain"
    assert resolve_crop("auto", 640, 480).profile == "plain"


def test_crop_plain_takes_the_centre_square() -> None:
    img = np.zeros((480, 640, 3), np.uint8)
    img[:, 80:560] = 200  # exactly the centre square
    out = resolve_crop("plain", 640, 480, out_size=64).apply(img)
    assert out.shape == (64, 64, 3) and out.min() == 200


def test_crop_profile_size_mismatch_is_a_clear_error() -> None:
    with pytest.raises(IngestError, match="1920x1080 but theta-s-1280 expects 1280x720"):
        resolve_crop("theta-s-1280", 1920, 1080)
    with pytest.raises(IngestError, match="unknown profile"):
        resolve_crop("fisheye", 640, 480)
    with pytest.raises(IngestError, match="does not fit"):
        resolve_crop("dual-fisheye", 640, 480, lens_center=(900, 10), lens_radius=100)


def test_crop_parametric_dual_fisheye_pads_outside_the_frame() -> None:
    img = np.full((400, 800, 3), 90, np.uint8)
    spec = resolve_crop("dual-fisheye", 800, 400, lens="back", lens_center=(700, 200), lens_radius=150,
                        out_size=100)
    out = spec.apply(img)
    assert out.shape == (100, 100, 3)
    assert out[50, 50].tolist() == [90, 90, 90]
    assert out[0, 0].max() == 0


@pytest.mark.skipif(not GEAR360.exists(), reason="shared real fixtures absent")
def test_crop_parametric_dual_fisheye_on_the_real_gear360_still() -> None:
    rgb = cv2.cvtColor(cv2.imread(str(GEAR360)), cv2.COLOR_BGR2RGB)
    h, w = rgb.shape[:2]
    assert (w, h) == (2560, 1280)
    _, buf = cv2.imencode(".jpg", cv2.cvtColor(rgb, cv2.COLOR_RGB2BGR))
    raw = RawFrame(0, 0, None, "jpeg", buf.tobytes())
    for lens in ("front", "back"):
        spec = resolve_crop("dual-fisheye", w, h, lens=lens, out_size=128)  # default: two circles side by side
        assert spec.reduce_for("jpeg") == 8
        out = spec.apply(decode_frame(raw, 8))
        assert out.shape == (128, 128, 3)
        # the lens shows a lit scene inside the circle and black outside it
        assert out[64 - 20 : 64 + 20, 64 - 20 : 64 + 20].mean() > 40
        assert out[:4, :4].max() == 0 and out[-4:, -4:].max() == 0
        ref = spec.apply(rgb)
        assert np.abs(ref.astype(int) - out.astype(int)).mean() < 20


def test_crop_key_is_the_same_for_a_command_line_enumeration_member() -> None:
    """`--lens front` and `--camera theta-s-1280` reach resolve_crop as StrEnum members (clikit.choices): the image
    file names' key must be the plain strings' one, which `gonogo-map live` resolves against a model's contract."""
    from clikit import choices

    lens, camera = choices("Lens", ("front", "back")), choices("Camera", ("auto", "theta-s-1280"))
    plain = resolve_crop("theta-s-1280", 1280, 720, lens="front")
    for spec in (resolve_crop(camera("theta-s-1280"), 1280, 720, lens=lens("front")),
                 resolve_crop(camera("auto"), 1280, 720, lens=lens("front"))):
        assert spec.key == plain.key == "e910df14"
