"""The THETA S-like renderer: lens geometry, frame layout, and what the front crop shows.

The frame layout tests follow the shared profile (``schemas.camera``): lens centres (310, 321) and (970, 321) at
1280x720 instead of the former (320, 320) and (960, 320); the tie tests at the end render with the simulator
and crop with the pipeline, using the one set of profile objects both import.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

import pipeline.ingest.crop
import schemas.camera
from pipeline.ingest.crop import looks_dual_fisheye, resolve_crop
from schemas.camera import LENSES, ThetaSProfile
from simulator.camera import CAMERAS, FOV_DEG, Renderer, camera_profile, front_crop, lens_directions
from simulator.errors import SimulatorError
from simulator.floorplan import generate_building
from simulator.world import BOX, DROP
from tests.simulator.worlds import flat_room, with_block

P1280 = CAMERAS["theta-s-1280"]


def _upright(a: np.ndarray) -> np.ndarray:
    return cv2.rotate(a, cv2.ROTATE_90_CLOCKWISE)


def test_lens_directions_front_is_stored_rotated_ccw() -> None:
    az, el, inside, _ = lens_directions(101, "front")
    c = 50
    assert abs(az[c, c]) < 1e-9 and abs(el[c, c]) < 1e-9  # optical axis: forward, horizontal
    up_el, up_az = _upright(el), _upright(az)
    assert up_el[5, c] > 1.2 and up_el[-6, c] < -1.2  # upright: sky at the top, floor at the bottom
    assert up_az[c, 10] > 1.0 and up_az[c, -11] < -1.0  # left of the image is the robot's left (+y)
    # stored (rotated 90 ccw): the upright top is on the left
    assert el[c, 5] > 1.2
    assert inside[c, c] and not inside[0, 0]


def test_lens_directions_back_looks_backwards_rotated_cw() -> None:
    az, el, _, _ = lens_directions(101, "back")
    assert abs(abs(az[50, 50]) - math.pi) < 1e-9
    upright = cv2.rotate(el, cv2.ROTATE_90_COUNTERCLOCKWISE)
    assert upright[5, 50] > 1.2 and upright[-6, 50] < -1.2


def test_lens_directions_cover_about_190_degrees() -> None:
    _, _, inside, theta = lens_directions(201, "front")
    assert math.degrees(theta[inside].max()) == pytest.approx(95.0, abs=1.5)


def test_render_frame_layout_matches_the_contract() -> None:
    r = Renderer(flat_room(), P1280, lens_px=96)
    frame = r.render(5.0, 3.0, 0.0)
    assert frame.shape == (720, 1280, 3) and frame.dtype == np.uint8
    assert frame[642:].max() == 0  # black below the circles (radius 320 around y = 321)
    assert frame[5, 5].max() < 10 and frame[5, 1275].max() < 10  # corners outside the circles
    assert frame[:, 631:649].max() == 0  # the 20 px gap between the circles (front ends at 630, back starts at 650)
    for cx in (310, 970):
        assert frame[321 - 100:321 + 100, cx - 100:cx + 100].mean() > 40


def test_render_1920_profile() -> None:
    r = Renderer(flat_room(), camera_profile("theta-s-1920"), lens_px=64)
    frame = r.render(5.0, 3.0, 0.0)
    assert frame.shape == (1080, 1920, 3) and frame[962:].max() == 0  # circles end at y = 481.5 + 480


def test_camera_profile_unknown_is_an_error() -> None:
    with pytest.raises(SimulatorError, match="unknown camera"):
        camera_profile("gopro")


def _share(crop: np.ndarray, bgr: tuple[int, int, int]) -> float:
    """Fraction of crop pixels whose dominant channel is ``bgr``'s."""
    ch = int(np.argmax(bgr))
    dominant = (crop.argmax(axis=2) == ch) & (crop.max(axis=2) > 40)
    return float(dominant.mean())


def test_front_crop_shows_floor_below_ceiling_above() -> None:
    r = Renderer(flat_room(), P1280, lens_px=128)
    crop = front_crop(r.render(5.0, 3.0, 0.0), P1280)
    assert crop.shape == (128, 128, 3)
    assert _share(crop[100:110, 54:74], (0, 0, 200)) > 0.8  # floor (red) below the horizon, ahead
    assert _share(crop[12:24, 54:74], (200, 0, 0)) > 0.8  # ceiling (blue) above


def test_front_crop_facing_a_wall_differs_from_an_open_view() -> None:
    r = Renderer(flat_room(20.0, 6.0), P1280, lens_px=128)
    open_view = front_crop(r.render(3.0, 3.0, 0.0), P1280)  # 17 m of room ahead
    wall_view = front_crop(r.render(19.4, 3.0, 0.0), P1280)  # the wall 0.55 m ahead
    green = (0, 200, 0)
    centre = slice(40, 88)
    assert _share(wall_view[centre, centre], green) > 0.9
    assert _share(open_view[centre, centre], green) < 0.5
    assert np.abs(wall_view.astype(int) - open_view.astype(int)).mean() > 20


def test_front_crop_left_wall_appears_on_the_left() -> None:
    r = Renderer(flat_room(10.0, 6.0), P1280, lens_px=128)
    crop = front_crop(r.render(5.0, 5.6, 0.0), P1280)  # the +y wall is 0.35 m to the robot's left
    green, red = (0, 200, 0), (0, 0, 200)
    low_left, low_right = crop[80:105, 12:36], crop[80:105, 92:116]
    assert _share(low_left, green) > 0.8 and _share(low_right, red) > 0.8


def test_box_and_drop_are_visible_ahead() -> None:
    room = flat_room(12.0, 6.0)
    r_box = Renderer(with_block(room, 6.3, 2.6, 7.1, 3.4, BOX, 0.6), P1280, lens_px=128)
    box = front_crop(r_box.render(5.6, 3.0, 0.0), P1280)
    assert _share(box[60:100, 50:78], (220, 220, 220)) > 0.3 or (box[60:100, 50:78].min(axis=2) > 150).mean() > 0.3
    r_drop = Renderer(with_block(room, 6.2, 0.05, 11.95, 5.95, DROP, -1.5), P1280, lens_px=128)
    plain = front_crop(Renderer(room, P1280, lens_px=128).render(5.6, 3.0, 0.0), P1280)
    drop = front_crop(r_drop.render(5.6, 3.0, 0.0), P1280)
    assert np.abs(drop.astype(int) - plain.astype(int)).mean() > 5  # the floor ends: the view changes


def test_render_generated_building_is_not_blank_and_deterministic() -> None:
    b = generate_building("b", 5)
    x, y, yaw = b.start_poses[0]
    r1, r2 = Renderer(b, P1280, lens_px=96, noise_seed=1), Renderer(b, P1280, lens_px=96, noise_seed=1)
    f1, f2 = r1.render(x, y, yaw), r2.render(x, y, yaw)
    assert np.array_equal(f1, f2)
    crop = front_crop(f1, P1280)
    assert crop.std() > 5


# ------------------------------------------------------------------------- one geometry: simulator and pipeline


def test_simulator_renders_with_the_pipelines_profile_objects_not_copies() -> None:
    assert CAMERAS is schemas.camera.THETA_S_PROFILES is pipeline.ingest.crop.THETA_S_PROFILES
    for name, profile in pipeline.ingest.crop.THETA_S_PROFILES.items():
        assert camera_profile(name) is profile
        assert Renderer(flat_room(), profile, lens_px=32).profile is profile


def _marker_centroid(img: np.ndarray, channel: int) -> tuple[float, float]:
    """``(x, y)`` pixel-centre centroid of the pixels where ``channel`` dominates (continuous pixel coordinates)."""
    others = [c for c in range(3) if c != channel]
    hit = (img[..., channel].astype(int) > 120) & (img[..., others].max(axis=2).astype(int) < 60)
    ys, xs = np.nonzero(hit)
    assert xs.size > 10, "marker not found"
    return float(xs.mean() + 0.5), float(ys.mean() + 0.5)


def _marked_lenses(lens_px: int) -> np.ndarray:
    """A :meth:`Renderer.render_small`-shaped BGR image: grey inside both circles, a red dot on each optical axis,
    a green dot 25 degrees above it and a blue dot 25 degrees to its left (the robot's left for the front lens,
    its right for the back lens, which looks backwards)."""
    halves = []
    for lens in LENSES:
        az, el, inside, _ = lens_directions(lens_px, lens)
        ahead = 0.0 if lens == "front" else math.pi
        left = math.radians(25)  # counter-clockwise from the view direction: the viewer's left
        img = np.zeros((lens_px, lens_px, 3), np.uint8)
        img[inside] = 90

        def near(az0: float, el0: float, az: np.ndarray = az, el: np.ndarray = el) -> np.ndarray:
            cos_d = np.cos(el) * math.cos(el0) * np.cos(az - az0) + np.sin(el) * math.sin(el0)
            return np.asarray(cos_d > math.cos(math.radians(3.0)))

        img[near(ahead, 0.0)] = (0, 0, 255)
        img[near(ahead, math.radians(25))] = (0, 255, 0)
        img[near(ahead + left, 0.0)] = (255, 0, 0)
        halves.append(img)
    return np.concatenate(halves, axis=1)


@pytest.mark.parametrize("name", ["theta-s-1280", "theta-s-1920"])
@pytest.mark.parametrize("lens", ["front", "back"])
def test_simulated_optical_axis_lands_on_the_lens_centre_and_the_pipeline_crop_centre(name: str, lens: str) -> None:
    profile: ThetaSProfile = CAMERAS[name]
    g = profile.lens(lens)
    frame_bgr = Renderer(flat_room(), profile, lens_px=256).compose(_marked_lenses(256))
    half = slice(0, profile.width // 2) if lens == "front" else slice(profile.width // 2, profile.width)
    x, y = _marker_centroid(frame_bgr[:, half], 2)
    x += half.start
    assert abs(x - g.cx) < 1.0 and abs(y - g.cy) < 1.0, ((x, y), g.center)  # the axis is at the lens centre
    crop = resolve_crop(name, profile.width, profile.height, lens=lens).apply(
        np.ascontiguousarray(frame_bgr[..., ::-1]))  # the pipeline crops RGB: red is channel 0
    ax, ay = _marker_centroid(crop, 0)
    assert abs(ax - 64) < 0.5 and abs(ay - 64) < 0.5, (ax, ay)  # (320, 320) would be 2.3 px off at 1280
    # equidistant lens: 25 degrees off axis is 25/95 of the image-circle radius, 64 px per crop half-size
    off = 25 / (FOV_DEG / 2) * g.circle_radius / g.crop_half * 64
    ux, uy = _marker_centroid(crop, 1)
    lx, ly = _marker_centroid(crop, 2)
    assert abs(ux - 64) < 0.7 and abs(uy - (64 - off)) < 0.7, (ux, uy, off)  # up is up in the upright crop
    assert abs(lx - (64 - off)) < 0.7 and abs(ly - 64) < 0.7, (lx, ly, off)  # left is left


@pytest.mark.parametrize("name", ["theta-s-1280", "theta-s-1920"])
def test_rendered_lens_circles_sit_on_the_profile_circles(name: str) -> None:
    profile = CAMERAS[name]
    lens_px = 128
    frame = Renderer(flat_room(), profile, lens_px=lens_px).render(5.0, 3.0, 0.0)
    yy, xx = np.mgrid[0:profile.height, 0:profile.width] + 0.5
    lit = frame.max(axis=2) > 0
    far = np.ones(lit.shape, bool)
    for lens in LENSES:
        g = profile.lens(lens)
        d = np.hypot(xx - g.cx, yy - g.cy)
        px = 2 * g.circle_radius / lens_px  # one render pixel in the frame: the upscaled rim is that soft
        assert lit[d < g.circle_radius - px].all()  # the whole circle is drawn, up to the frame edge
        far &= d > g.circle_radius + 2 * px  # rim pixels reach half a render pixel out, interpolation one more
    assert not lit[far].any()  # nothing outside the circles


@pytest.mark.parametrize("name", ["theta-s-1280", "theta-s-1920"])
def test_simulator_front_crop_equals_the_pipeline_crop(name: str) -> None:
    profile = CAMERAS[name]
    frame_bgr = Renderer(flat_room(), profile, lens_px=64).render(4.0, 2.5, 0.4)
    spec = resolve_crop(name, profile.width, profile.height, lens="front",
                        first_frame=np.ascontiguousarray(frame_bgr[..., ::-1]))
    ingest = spec.apply(np.ascontiguousarray(frame_bgr[..., ::-1]))[..., ::-1]
    assert np.array_equal(front_crop(frame_bgr, profile), ingest)
    assert looks_dual_fisheye(np.ascontiguousarray(frame_bgr[..., ::-1]))  # --camera auto recognises it
    auto = resolve_crop("auto", profile.width, profile.height, first_frame=np.ascontiguousarray(frame_bgr[..., ::-1]))
    assert auto.profile == name
