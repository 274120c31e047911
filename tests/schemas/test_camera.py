"""The shared THETA S geometry: GONet's constants scaled by width, the mirrored back lens, typed errors."""

from __future__ import annotations

import dataclasses

import pytest

from schemas.camera import (
    GONET_CROP_HALF,
    GONET_FRONT_CENTER,
    THETA_S_PROFILES,
    CameraProfileError,
    ThetaSProfile,
    theta_s_for_width,
    theta_s_profile,
)


def test_every_profile_scales_gonets_1280_constants_by_its_width() -> None:
    for profile in THETA_S_PROFILES.values():
        s = profile.width / 1280
        front = profile.lens("front")
        assert front.center == (GONET_FRONT_CENTER[0] * s, GONET_FRONT_CENTER[1] * s)
        assert front.crop_half == front.mask_radius == GONET_CROP_HALF * s
        assert front.circle_radius == profile.width / 4
        assert profile.height * 16 == profile.width * 9  # 16:9, so one factor serves both axes


def test_back_lens_is_the_front_lens_mirrored_about_the_vertical_centre_line() -> None:
    for profile in THETA_S_PROFILES.values():
        front, back = profile.lens("front"), profile.lens("back")
        assert back.cx == profile.width - front.cx and back.cy == front.cy
        assert dataclasses.replace(back, lens="front", cx=front.cx, upright_cw=90) == front
        assert (front.upright_cw, back.upright_cw) == (90, 270)


def test_crop_stays_inside_the_frame_and_inside_the_image_circle() -> None:
    for profile in THETA_S_PROFILES.values():
        for lens in ("front", "back"):
            g = profile.lens(lens)
            assert g.cx - g.crop_half >= 0 and g.cx + g.crop_half <= profile.width
            assert g.cy - g.crop_half >= 0 and g.cy + g.crop_half <= profile.height
            assert g.crop_half < g.circle_radius


def test_other_widths_follow_the_same_rule_and_named_widths_give_the_named_objects() -> None:
    assert theta_s_for_width(1280) is THETA_S_PROFILES["theta-s-1280"]
    assert theta_s_for_width(1920) is THETA_S_PROFILES["theta-s-1920"]
    p = theta_s_for_width(2560)
    assert (p.width, p.height) == (2560, 1440)
    assert p.lens("front").center == (620.0, 642.0) and p.lens("back").cx == 1940.0 and p.crop_half == 550.0


def test_bad_profile_lens_and_size_are_typed_errors_with_a_remedy() -> None:
    with pytest.raises(CameraProfileError, match="unknown camera; use one of theta-s-1280, theta-s-1920"):
        theta_s_profile("theta-z1")
    with pytest.raises(CameraProfileError, match="is not front or back; pass front or back"):
        THETA_S_PROFILES["theta-s-1280"].lens("left")
    with pytest.raises(CameraProfileError, match="cannot hold two lens circles side by side"):
        ThetaSProfile("odd", 1280, 400)
    with pytest.raises(dataclasses.FrozenInstanceError):
        THETA_S_PROFILES["theta-s-1280"].width = 640  # type: ignore[misc]
    with pytest.raises(TypeError):
        THETA_S_PROFILES["x"] = THETA_S_PROFILES["theta-s-1280"]  # type: ignore[index]
