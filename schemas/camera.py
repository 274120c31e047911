"""Camera geometry, defined once: where the lenses of a THETA S frame are and what ingest crops around them.

The simulator renders its frames with these very objects and ingest crops with them (``simulator.camera.CAMERAS``
and ``pipeline.ingest.crop.THETA_S_PROFILES`` *are* :data:`THETA_S_PROFILES`; neither keeps a copy), so the two
cannot drift apart. It lives in :mod:`schemas` (the contracts every stage shares) because ``gonogo-data`` mounts
the simulator's command: a profile inside ``pipeline`` would make the simulator import the pipeline and the
pipeline the simulator. It imports nothing but the standard library and :mod:`schemas.errors`.

Coordinates are continuous frame pixels: pixel ``(i, j)`` covers ``[i, i + 1) x [j, j + 1)``, so the crop square
of half-size ``h`` around ``(cx, cy)`` is the pixels ``cx - h`` to ``cx + h - 1`` (GONet's
``img[yc-275:yc+275, xc-275:xc+275]``).

**Front lens: the authors' constants.** ``GONet.py`` and ``GONet_S.py`` (NHirose/GONET) crop the THETA S front
lens of a 1280x720 frame around ``xc, yc = 310, 321`` with ``xyoffset = 275``: the 550x550 square, black outside
its inscribed circle (their ``ellipse`` mask, radius 275), turned upright (``transpose`` then ``flip(·, 1)``: 90°
clockwise) and resized to 128x128. Every other frame size scales all three constants by ``W / 1280``: 1920x1080
gives the centre (465, 481.5) and half-size 412.5. The THETA S sizes are 16:9, so one factor serves both axes;
the height beyond the lenses plays no part.

**Back lens: the front lens mirrored about the frame's vertical centre line**, centre ``(W - cx, cy)`` = (970, 321)
at 1280x720, the same half-size, turned upright the other way (90° counter-clockwise). The authors crop only the
front lens (``GONet_S.py`` takes the front lens of two cameras), so this rule is ours: the frame holds the two
identical lens modules side by side in a layout symmetric about its centre line (nominal centres ``W/4`` and
``3W/4``, the two images stored rotated in opposite directions), and the mirror carries the front lens's measured
offset from its nominal centre (10 px towards the frame's outer edge, 1 px down) over to the back lens, which keeps
both crops the same distance from their frame edge. A camera whose back lens sits elsewhere is cropped with
``--camera dual-fisheye --lens back --lens-center x,y --lens-radius r``.

**Image circle** (what the simulator renders around each centre): radius ``W / 4`` (320 px at 1280) holding the
full 190° field of view, so the 275 px crop circle reaches 82° off the optical axis. Around (310, 321) the image
circle passes 10 px beyond the frame's left edge (the back one beyond the right edge): only the outermost rim of the
field is cut off, never any of the crop.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

from schemas.errors import GoNoGoError

LENSES = ("front", "back")
GONET_FRAME_SIZE = (1280, 720)  # the frame size GONet's constants are given for
GONET_FRONT_CENTER = (310.0, 321.0)  # GONet.py / GONet_S.py: xc, yc
GONET_CROP_HALF = 275.0  # GONet.py / GONet_S.py: xyoffset (crop half-size and mask radius)
UPRIGHT_CW = {"front": 90, "back": 270}  # degrees clockwise that turn a stored lens image upright


class CameraProfileError(GoNoGoError):
    """A camera profile or lens name is unknown, or a frame size cannot hold the profile's lenses."""


@dataclass(frozen=True)
class LensGeometry:
    """One lens of a frame, in continuous frame pixels.

    Attributes:
        lens: ``front`` or ``back``.
        cx: Optical centre, horizontal.
        cy: Optical centre, vertical.
        circle_radius: Radius of the image circle (the full field of view).
        crop_half: Half-size of the square ingest crops around the centre; also the radius of the circle kept
            inside it (black outside, as GONet's mask).
        upright_cw: Degrees clockwise that turn the stored lens image upright (90 front, 270 back).
    """

    lens: str
    cx: float
    cy: float
    circle_radius: float
    crop_half: float
    upright_cw: int

    @property
    def center(self) -> tuple[float, float]:
        return self.cx, self.cy

    @property
    def mask_radius(self) -> float:
        """Radius of the circle the crop keeps (the crop square's inscribed circle)."""
        return self.crop_half


@dataclass(frozen=True)
class ThetaSProfile:
    """A Ricoh THETA S dual-fisheye frame size and its lens geometry (the rules in the module docstring).

    Raises:
        CameraProfileError: The frame cannot hold two lens circles side by side (width not positive, or the
            height under half the width).
    """

    name: str
    width: int
    height: int

    def __post_init__(self) -> None:
        if self.width <= 0 or 2 * self.height < self.width:
            raise CameraProfileError(
                self.name, f"a {self.width}x{self.height} frame cannot hold two lens circles side by side",
                "use a THETA S frame size (16:9, e.g. 1280x720 or 1920x1080)",
            )

    @property
    def scale(self) -> float:
        """Factor from GONet's 1280-wide constants to this frame."""
        return self.width / GONET_FRAME_SIZE[0]

    @property
    def lens_radius(self) -> float:
        """Image-circle radius (``W / 4``)."""
        return self.width / 4

    @property
    def crop_half(self) -> float:
        """Half-size of the square ingest crops around a lens centre (GONet's 275 px, scaled)."""
        return GONET_CROP_HALF * self.scale

    def lens(self, lens: str) -> LensGeometry:
        """The geometry of the ``front`` or ``back`` lens.

        Raises:
            CameraProfileError: ``lens`` is neither.
        """
        if lens not in LENSES:
            raise CameraProfileError(f"lens {lens!r}", "is not front or back", "pass front or back")
        fx, fy = GONET_FRONT_CENTER
        cx = fx * self.scale if lens == "front" else self.width - fx * self.scale
        return LensGeometry(lens, cx, fy * self.scale, self.lens_radius, self.crop_half, UPRIGHT_CW[lens])

    def lens_center(self, lens: str) -> tuple[float, float]:
        """``(cx, cy)`` of the ``front`` or ``back`` lens, in frame pixels."""
        return self.lens(lens).center


THETA_S_PROFILES: Mapping[str, ThetaSProfile] = MappingProxyType({
    "theta-s-1280": ThetaSProfile("theta-s-1280", 1280, 720),
    "theta-s-1920": ThetaSProfile("theta-s-1920", 1920, 1080),
})


def theta_s_profile(name: str) -> ThetaSProfile:
    """The THETA S profile called ``name``.

    Raises:
        CameraProfileError: No such profile.
    """
    try:
        return THETA_S_PROFILES[name]
    except KeyError:
        raise CameraProfileError(name, "unknown camera", f"use one of {', '.join(THETA_S_PROFILES)}") from None


def theta_s_for_width(width: int) -> ThetaSProfile:
    """The THETA S profile of frames ``width`` wide: the named one of that width, else the same rules at that width.

    Raises:
        CameraProfileError: ``width`` is not positive.
    """
    for p in THETA_S_PROFILES.values():
        if p.width == width:
            return p
    return ThetaSProfile(f"theta-s-{width}", width, width * 9 // 16)
