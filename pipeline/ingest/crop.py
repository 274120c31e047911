"""Camera profiles: where the lens is in a frame, how to crop, mask, rotate and resize it.

``theta-s-1280`` / ``theta-s-1920`` crop with the THETA S profile objects of :mod:`schemas.camera`, the very
objects the simulator renders with (its docstring has the rules and why): the front lens at GONet's own constants,
centre (310, 321) and a 550x550 crop (±275 px) at 1280x720, scaled by ``W / 1280`` for other sizes ((465, 481.5),
±412.5 px at 1920x1080); the back lens is the front one mirrored about the frame's vertical centre line
((970, 321) at 1280x720). The crop is masked outside its inscribed circle (black) and rotated upright: the front
lens is stored rotated 90° counter-clockwise, so its crop is rotated 90° clockwise (GONet's ``transpose`` +
``flip``); the back lens the other way. The crop window is rounded to whole pixels (half a pixel at most, at 1920).

``dual-fisheye`` is the same for any dual-lens camera: ``--lens-center x,y`` and ``--lens-radius r`` of the
chosen lens (default: two circles side by side, centred vertically, radius ``min(W/4, H/2)``); the crop is the
circle's bounding square, masked outside the circle, not rotated (``--rotate`` to change). ``plain`` takes the
centre square of an ordinary camera. Every crop is resized to ``--image-size`` with area interpolation.

JPEG frames are decoded at 1/2, 1/4 or 1/8 size (libjpeg's DCT scaling) when the crop still holds at least
``image_size`` pixels across: at 1280 wide the 550 px crop is 137 px at 1/4 size. On textured frames the 128 px
result is within 38 dB PSNR (1280 wide) and 43 dB (1920 wide) of the same crop from a full-size decode.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from functools import lru_cache

import cv2
import numpy as np
import numpy.typing as npt

from pipeline.errors import IngestError
from schemas.camera import THETA_S_PROFILES, theta_s_for_width

RGB = npt.NDArray[np.uint8]

PROFILES = ("auto", *THETA_S_PROFILES, "dual-fisheye", "plain")
THETA_SIZES = {name: (p.width, p.height) for name, p in THETA_S_PROFILES.items()}
REDUCE_FACTORS = (8, 4, 2, 1)
ROTATIONS = {0: None, 90: cv2.ROTATE_90_CLOCKWISE, 180: cv2.ROTATE_180, 270: cv2.ROTATE_90_COUNTERCLOCKWISE}


@dataclass(frozen=True)
class CropSpec:
    """A resolved crop in full-frame pixel coordinates."""

    profile: str
    lens: str
    width: int
    height: int
    cx: float
    cy: float
    half: float
    mask_radius: float | None
    rotate_cw: int
    out_size: int

    @property
    def key(self) -> str:
        """Short stable digest of the geometry and output size (part of the image file names).

        The profile and lens go in as plain strings: a command line's enumeration member (a ``StrEnum``, equal to
        its value but with another ``repr``) gives the key its value gives, the one a model's contract holds."""
        text = repr((str(self.profile), str(self.lens), self.width, self.height, self.cx, self.cy, self.half,
                     self.mask_radius, self.rotate_cw, self.out_size))
        return hashlib.sha256(text.encode()).hexdigest()[:8]

    def reduce_for(self, encoding: str) -> int:
        """Largest libjpeg reduction that keeps at least ``out_size`` pixels across the crop (1 if not JPEG)."""
        if encoding not in ("jpeg", "jpg"):
            return 1
        for r in REDUCE_FACTORS:
            if 2 * self.half / r >= self.out_size:
                return r
        return 1

    def apply(self, image: RGB) -> RGB:
        """Crop, mask, resize and rotate a decoded frame (full size or reduced by an integer factor)."""
        w_img = image.shape[1]
        scale = w_img / self.width
        side = max(1, round(2 * self.half * scale))
        x0 = round((self.cx - self.half) * scale)
        y0 = round((self.cy - self.half) * scale)
        crop = _window(image, x0, y0, side)
        if self.mask_radius is not None:
            crop = crop * _mask(side, self.mask_radius / self.half)[..., None]
        interp = cv2.INTER_AREA if side >= self.out_size else cv2.INTER_LINEAR
        out = cv2.resize(crop, (self.out_size, self.out_size), interpolation=interp)
        rot = ROTATIONS[self.rotate_cw]
        if rot is not None:
            out = cv2.rotate(out, rot)
        return np.ascontiguousarray(out, dtype=np.uint8)


def _window(image: RGB, x0: int, y0: int, side: int) -> RGB:
    """``image[y0:y0+side, x0:x0+side]``, zero-padded where it leaves the frame."""
    h, w = image.shape[:2]
    if x0 >= 0 and y0 >= 0 and x0 + side <= w and y0 + side <= h:
        return image[y0:y0 + side, x0:x0 + side]
    out = np.zeros((side, side, image.shape[2]), np.uint8)
    sx0, sy0 = max(x0, 0), max(y0, 0)
    sx1, sy1 = min(x0 + side, w), min(y0 + side, h)
    if sx1 > sx0 and sy1 > sy0:
        out[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = image[sy0:sy1, sx0:sx1]
    return out


@lru_cache(maxsize=16)
def _mask(side: int, rel_radius: float) -> npt.NDArray[np.uint8]:
    c = (side - 1) / 2
    yy, xx = np.mgrid[0:side, 0:side]
    r = rel_radius * side / 2
    mask: npt.NDArray[np.uint8] = ((xx - c) ** 2 + (yy - c) ** 2 <= r * r).astype(np.uint8)
    return mask


def theta_geometry(width: int, lens: str) -> tuple[float, float, float, float]:
    """THETA S lens centre ``(cx, cy)``, image-circle radius and crop half-size for a frame ``width`` wide."""
    g = theta_s_for_width(width).lens(lens)
    return g.cx, g.cy, g.circle_radius, g.crop_half


def looks_dual_fisheye(image: RGB) -> bool:
    """True if the frame shows the two THETA S lens circles of its width lit, with black around them."""
    h, w = image.shape[:2]
    if h < w / 2:
        return False
    gray = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float32)
    yy, xx = np.mgrid[0:h, 0:w] + 0.5  # pixel centres
    profile = theta_s_for_width(w)
    r = profile.lens_radius
    d = [np.hypot(xx - g.cx, yy - g.cy) for g in (profile.lens("front"), profile.lens("back"))]
    outside = (d[0] > 1.06 * r) & (d[1] > 1.06 * r)
    inside = (d[0] < 0.9 * r) | (d[1] < 0.9 * r)
    return bool(gray[outside].mean() < 24 and gray[inside].mean() > gray[outside].mean() + 8)


DARK_LEVEL = 40  # of 255: a pixel this dark or darker counts as the black around a lens circle
DARK_SHARE_MIN = 0.6  # of the pixels outside the lens circle, near it: a fisheye frame has most of them dark
DUAL_ASPECT = 2.0  # two lens circles side by side fill a 2:1 frame


def fisheye_fit_problem(spec: CropSpec, image: RGB) -> str | None:
    """Why a fisheye crop (a THETA S profile or ``dual-fisheye``) does not seem to fit ``image`` (full size), else
    None: a lens circle has black around it, so most pixels of the crop square outside the circle (beyond 1.06
    radius) must be dark; for ``dual-fisheye`` with its default geometry the frame should also be about 2:1 (two
    circles side by side). The reason gives what was measured. ``plain`` always fits.
    """
    if spec.profile == "plain":
        return None
    h, w = image.shape[:2]
    radius = spec.mask_radius if spec.profile == "dual-fisheye" else theta_s_for_width(w).lens_radius
    x0, x1 = max(0, int(spec.cx - spec.half)), min(w, int(spec.cx + spec.half))
    y0, y1 = max(0, int(spec.cy - spec.half)), min(h, int(spec.cy + spec.half))
    gray = cv2.cvtColor(np.ascontiguousarray(image[y0:y1, x0:x1]), cv2.COLOR_RGB2GRAY)
    yy, xx = np.mgrid[y0:y1, x0:x1] + 0.5
    outside = np.hypot(xx - spec.cx, yy - spec.cy) > 1.06 * float(radius or spec.half)
    reasons = []
    if outside.sum() >= 16:
        dark = float((gray[outside] <= DARK_LEVEL).mean())
        if dark < DARK_SHARE_MIN:
            reasons.append(f"no dark border around the {spec.lens} lens circle (centre ({spec.cx:g}, {spec.cy:g}), "
                           f"radius {float(radius or spec.half):g}): {100 * dark:.0f}% of the pixels just outside "
                           f"it are dark, a fisheye frame has over {100 * DARK_SHARE_MIN:.0f}%")
    aspect = w / h
    if spec.profile == "dual-fisheye" and abs(aspect - DUAL_ASPECT) > 0.15 and reasons:
        reasons.append(f"the frame is {w}x{h} (aspect {aspect:.2f}; two lens circles side by side are 2:1)")
    if not reasons:
        return None
    return (f"--camera {spec.profile} does not seem to fit these frames: " + "; and ".join(reasons)
            + ". A flat camera is cropped with --camera plain; a dual-fisheye one with --lens-center/--lens-radius")


def resolve_crop(
    profile: str, width: int, height: int, *, lens: str = "front", out_size: int = 128,
    lens_center: tuple[float, float] | None = None, lens_radius: float | None = None, rotate: int | None = None,
    first_frame: RGB | None = None,
) -> CropSpec:
    """Resolve a camera profile for frames of ``width`` x ``height`` pixels.

    ``auto`` picks ``theta-s-1280``/``theta-s-1920`` for a frame of that size that looks dual-fisheye
    (:func:`looks_dual_fisheye` on ``first_frame``), else ``plain``.

    Raises:
        IngestError: unknown profile or lens, a frame size the profile does not fit, a bad geometry.
    """
    if profile not in PROFILES:
        raise IngestError("--camera", f"unknown profile {profile!r}", f"use one of {', '.join(PROFILES)}")
    if rotate is not None and rotate not in ROTATIONS:
        raise IngestError("--rotate", f"{rotate} is not 0, 90, 180 or 270", "pass a multiple of 90")
    if out_size < 8:
        raise IngestError("--image-size", f"{out_size} is too small", "use at least 8 (default 128)")
    if profile == "auto":
        profile = "plain"
        for name, size in THETA_SIZES.items():
            if (width, height) == size and (first_frame is None or looks_dual_fisheye(first_frame)):
                profile = name
    if profile == "plain":
        side = min(width, height)
        return CropSpec("plain", "plain", width, height, width / 2, height / 2, side / 2, None,
                        rotate or 0, out_size)
    if lens not in ("front", "back"):
        raise IngestError("--lens", f"{lens!r} is not front or back", "pass --lens front or --lens back")
    if profile in THETA_SIZES:
        ew, eh = THETA_SIZES[profile]
        if width != ew or height < ew // 2:
            fits = [n for n, (w, _h) in THETA_SIZES.items() if w == width and height >= w // 2]
            raise IngestError(
                "--camera", f"frames are {width}x{height} but {profile} expects {ew}x{eh}",
                (f"pick {' or '.join(fits)} (this frame size), or " if fits else "pick ")
                + "dual-fisheye (with --lens-center and --lens-radius) or plain (an ordinary camera)",
            )
        g = THETA_S_PROFILES[profile].lens(lens)
        return CropSpec(profile, lens, width, height, g.cx, g.cy, g.crop_half, g.mask_radius,
                        g.upright_cw if rotate is None else rotate, out_size)
    # parametric dual-fisheye
    r_default = min(width / 4, height / 2)
    if lens_center is None:
        cx, cy = (width / 4 if lens == "front" else 3 * width / 4), height / 2
    else:
        cx, cy = lens_center
    r = r_default if lens_radius is None else float(lens_radius)
    if not r > 0 or not (0 <= cx < width and 0 <= cy < height):
        raise IngestError(
            "--lens-center/--lens-radius",
            f"centre ({cx:g}, {cy:g}) radius {r:g} does not fit a {width}x{height} frame",
            "give the lens centre inside the frame and a positive radius in pixels",
        )
    return CropSpec("dual-fisheye", lens, width, height, cx, cy, r, r, rotate or 0, out_size)
