"""A Ricoh THETA S-like dual-fisheye camera rendered from a :class:`~simulator.world.Building`.

**Frame geometry (the contract ingest crops exactly):** the renderer draws with the THETA S profile objects of
:mod:`schemas.camera` (:data:`CAMERAS` *is* :data:`schemas.camera.THETA_S_PROFILES`, the mapping ingest crops
with), whose docstring gives the rules and their sources. A ``W x H`` frame (1280x720 or 1920x1080) holds two
circular equidistant fisheye images of :data:`FOV_DEG` degrees and radius ``W/4``: the front lens centred at GONet's
(310, 321) at 1280x720 (scaled by ``W/1280``), the back lens at its mirror image about the frame's vertical centre
line, (970, 321); everything outside the two circles is black. Each lens image is stored rotated by 90 degrees:
the front lens is the upright view turned 90 degrees counter-clockwise (``cv2.rotate(crop, cv2.ROTATE_90_CLOCKWISE)``
makes it upright), the back lens the other way. The camera sits :data:`~simulator.world.CAMERA_HEIGHT_M` above
the floor at the robot centre, optical axis horizontal.

**How it renders fast:** about a thousand azimuth rays are cast through the 2-D plan per frame (one sample row per
ray, :data:`N_AZIMUTH` x ``K`` cells). Each sample's surface height becomes the elevation of its top edge as seen
from the camera; the running maximum along the ray is the classic "voxel space" horizon, so for any elevation
the first visible sample is a ``searchsorted``. That fills a table of colours over (azimuth, elevation) bins,
and each lens pixel reads its bin through a precomputed index (its direction never changes in the robot frame).
Lenses are rendered at :data:`RENDER_LENS` pixels across and upscaled.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import numpy.typing as npt

from schemas.camera import LENSES, THETA_S_PROFILES, CameraProfileError, ThetaSProfile, theta_s_profile
from simulator.errors import SimulatorError
from simulator.world import CAMERA_HEIGHT_M, TEXTURE_SIZE, Building

FOV_DEG = 190.0
N_AZIMUTH = 1024
RENDER_LENS = 256
MAX_RANGE_M = 14.0
ROBOT_DECK_RADIUS_M = 0.18  # the robot's own top plate, seen at the bottom of both lenses
ROBOT_DECK_HEIGHT_M = 0.12
CROP_SIZE = 128
AE_TARGET = 100.0  # mean grey level the auto-exposure aims at

U8 = npt.NDArray[np.uint8]
F64 = npt.NDArray[np.float64]
F32 = npt.NDArray[np.float32]


CAMERAS = THETA_S_PROFILES  # the same objects ingest crops with, not a copy


def camera_profile(name: str) -> ThetaSProfile:
    """The THETA S profile called ``name`` (one of :data:`CAMERAS`).

    Raises:
        SimulatorError: Unknown camera.
    """
    try:
        return theta_s_profile(name)
    except CameraProfileError as err:
        raise SimulatorError(err.thing, err.problem, err.hint) from None


def lens_directions(size: int, lens: str) -> tuple[F64, F64, npt.NDArray[np.bool_], F64]:
    """Per stored lens pixel: azimuth and elevation in the robot frame, inside-circle mask, off-axis angle.

    The robot frame is ROS's: ``x`` forward, ``y`` left, ``z`` up; azimuth is counter-clockwise from forward.
    The arrays are laid out as the lens is *stored* in the frame (rotated 90 degrees, see the module doc).

    Args:
        size: Lens image side in pixels (the image circle's diameter).
        lens: ``front`` or ``back``.

    Returns:
        ``(azimuth, elevation, inside, theta)``, each ``size x size``.
    """
    c = (size - 1) / 2
    vv, uu = np.mgrid[0:size, 0:size].astype(np.float64)
    du, dv = (uu - c) / (size / 2), (vv - c) / (size / 2)
    r = np.hypot(du, dv)
    theta = r * math.radians(FOV_DEG / 2)
    phi = np.arctan2(dv, du)
    st = np.sin(theta)
    right, down = st * np.cos(phi), st * np.sin(phi)
    fwd = np.cos(theta)
    if lens == "front":
        dx, dy, dz = fwd, -right, -down
        rot = cv2.ROTATE_90_COUNTERCLOCKWISE
    else:
        dx, dy, dz = -fwd, right, -down
        rot = cv2.ROTATE_90_CLOCKWISE
    az = np.arctan2(dy, dx)
    el = np.arcsin(np.clip(dz, -1, 1))
    inside = r <= 1.0
    out = [np.ascontiguousarray(cv2.rotate(a, rot)) for a in (az, el, inside.astype(np.uint8), theta)]
    return out[0], out[1], out[2].astype(bool), out[3]


def _sample_distances() -> F64:
    d = [0.08]
    while d[-1] < MAX_RANGE_M:
        d.append(d[-1] + min(0.015 + 0.01 * d[-1], 0.06))
    return np.asarray(d, np.float64)


class Renderer:
    """Renders THETA S-like frames of one building for one camera profile.

    Args:
        building: The world.
        profile: The camera.
        lens_px: Render resolution of each lens (upscaled to ``W/2``).
        noise_seed: Seed of the sensor-noise bank (frames pick from it by their own rng).
    """

    def __init__(self, building: Building, profile: ThetaSProfile, lens_px: int = RENDER_LENS,
                 noise_seed: int = 0) -> None:
        self.building = building
        self.profile = profile
        self.lens_px = lens_px
        self.noise_seed = noise_seed
        b = building
        self.ny, self.nx = b.shape
        self.d = _sample_distances()
        self.K = int(self.d.shape[0])
        # height levels: 2 cm steps from -2.0 m
        self.level_h = (np.arange(256) * 0.02 - 2.0).astype(np.float32)
        levels = np.clip(np.round((b.height.astype(np.float64) + 2.0) / 0.02), 0, 255).astype(np.uint8)
        self.level_flat = levels.ravel()
        self.theta_tab = np.arctan2(self.level_h[:, None] - CAMERA_HEIGHT_M, self.d[None, :]).ravel()
        self.d32 = self.d.astype(np.float32)
        self.d_lo32 = np.concatenate([[0.0], self.d[:-1]]).astype(np.float32)
        self.mat_flat = b.material.ravel()
        self.light_flat = b.light.astype(np.float32).ravel()
        self.gain_top, self.gain_side, self.gain_ceiling = (np.float32(g) for g in b.gains)
        self.face_x = np.float32(0.8 + 0.4 * abs(b.key_light[0]))
        self.face_y = np.float32(0.8 + 0.4 * abs(b.key_light[1]))
        self.lamp_flat = b.lamps.ravel()
        self.atlas_flat = b.atlas.reshape(-1, 3).astype(np.float32)
        self.tint = np.array(b.tint, np.float32)
        self.inv_scale = (TEXTURE_SIZE / np.array([m.scale_m for m in b.materials])).astype(np.float32)
        self.d_cells = self.d / b.resolution
        self.k_index = np.arange(self.K)
        self.az_rel = np.arange(N_AZIMUTH) * (2 * math.pi / N_AZIMUTH)
        self.row_offset = 4.0 * np.arange(N_AZIMUTH, dtype=np.float64)
        # per lens pixel inside a circle (both lenses side by side, as stored): its ray row, exact direction
        az_all, el_all, in_all, th_all = [], [], [], []
        for lens in ("front", "back"):
            az, el, inside, theta = lens_directions(lens_px, lens)
            az_all.append(az)
            el_all.append(el)
            in_all.append(inside)
            th_all.append(theta)
        az_i, el_i = np.concatenate(az_all, axis=1).ravel(), np.concatenate(el_all, axis=1).ravel()
        inside_i, theta_i = np.concatenate(in_all, axis=1).ravel(), np.concatenate(th_all, axis=1).ravel()
        pos = np.flatnonzero(inside_i)
        row = np.round((az_i[pos] % (2 * math.pi)) / (2 * math.pi) * N_AZIMUTH).astype(np.int64) % N_AZIMUTH
        query = el_i[pos] + self.row_offset[row]
        order = np.argsort(query, kind="stable")  # sorted queries: cache-friendly searchsorted
        self.pix_pos = pos[order]
        self.pix_row = row[order]
        self.pix_query = query[order]
        self.pix_row_start = self.pix_row * self.K
        el_p = el_i[self.pix_pos]
        self.pix_tan = np.tan(np.clip(el_p, -1.5607, 1.5607)).astype(np.float32)
        self.pix_up = el_p > 0
        self.pix_deck = el_p < -math.atan2(CAMERA_HEIGHT_M - ROBOT_DECK_HEIGHT_M, ROBOT_DECK_RADIUS_M)
        self.pix_ceil_d = np.minimum((b.ceiling_height - CAMERA_HEIGHT_M) / np.maximum(self.pix_tan, 1e-3),
                                     MAX_RANGE_M * 1.5).astype(np.float32)
        self.pix_cos = np.cos(az_i[self.pix_pos]).astype(np.float32)
        self.pix_sin = np.sin(az_i[self.pix_pos]).astype(np.float32)
        self.pix_vignette = (1.0 - 0.35 * (theta_i[self.pix_pos] / math.radians(FOV_DEG / 2)) ** 3).astype(np.float32)
        self._last_pose: tuple[float, float, float] | None = None
        self._last_col: F32 | None = None
        rng = np.random.default_rng(noise_seed)
        self.noise = [rng.normal(0, 2.5, (self.pix_pos.shape[0], 3)).astype(np.float32) for _ in range(4)]

    # ------------------------------------------------------------------------------------------------ sampling

    def ray_cells(self, x: float, y: float, cos_a: F64, sin_a: F64) -> npt.NDArray[np.int32]:
        """Flat cell index of every sample of rays from ``(x, y)`` in directions ``(cos_a, sin_a)``: ``R x K``."""
        b = self.building
        X = (x - b.origin[0]) / b.resolution + cos_a[:, None] * self.d_cells[None, :]
        Y = (y - b.origin[1]) / b.resolution + sin_a[:, None] * self.d_cells[None, :]
        ix = np.clip(X.astype(np.int32), 0, self.nx - 1)
        iy = np.clip(Y.astype(np.int32), 0, self.ny - 1)
        iy *= self.nx
        iy += ix
        return iy

    def horizon(self, cells: npt.NDArray[np.int32]) -> F64:
        """Running maximum along each ray of the elevation of the samples' top edges (``R x K``)."""
        theta = self.theta_tab[self.level_flat[cells].astype(np.int32) * self.K + self.k_index[None, :]]
        out: F64 = np.maximum.accumulate(theta, axis=1)
        return out

    def shade(self, x: float, y: float, cells: npt.NDArray[np.int32], row: npt.NDArray[np.int64],
              cos_a: F32, sin_a: F32, tan_e: F32, hit: npt.NDArray[np.int64]) -> F32:
        """Colour (BGR float) of rays given the sample index each one first hits (``K`` = nothing hit).

        ``cells`` are per ray row (``R x K``); ``row``, ``cos_a``, ``sin_a``, ``tan_e``, ``hit`` per entry.
        Top surfaces are hit exactly (ray-plane distance); vertical faces at the middle of the sample step.
        """
        b = self.building
        K = self.K
        ceil = self.pix_up & (hit >= K)
        np.minimum(hit, K - 1, out=hit)
        base = row * K
        cell = cells.ravel()[base + hit]
        prev = cells.ravel()[base + np.maximum(hit - 1, 0)]
        lev = self.level_flat[cell]
        side = lev > self.level_flat[prev]
        xface = ((cell - prev) % self.nx) != 0
        h = self.level_h[lev]
        d_hi = self.d32[hit]
        d_lo = self.d_lo32[hit]
        d = np.where(side, (d_lo + d_hi) * 0.5, (h - CAMERA_HEIGHT_M) / np.minimum(tan_e, -1e-6))
        np.clip(d, d_lo, d_hi, out=d)
        z = np.minimum(CAMERA_HEIGHT_M + d * tan_e, h)
        px = cos_a * d
        px += x
        py = sin_a * d
        py += y
        u = np.where(side & xface, py, px)
        v = np.where(side, z, py)
        mat = self.mat_flat[cell]
        light = self.light_flat[cell]
        if ceil.any():  # the ray passes over everything: the ceiling
            dc = self.pix_ceil_d[ceil]
            cx = x + cos_a[ceil] * dc
            cy = y + sin_a[ceil] * dc
            u[ceil], v[ceil] = cx, cy
            mat[ceil] = b.ceiling_material
            ix = np.clip(((cx - b.origin[0]) / b.resolution).astype(np.int32), 0, self.nx - 1)
            iy = np.clip(((cy - b.origin[1]) / b.resolution).astype(np.int32), 0, self.ny - 1)
            cc = iy * self.nx + ix
            light[ceil] = self.gain_ceiling * self.light_flat[cc] + np.where(self.lamp_flat[cc], 1.6, 0.0)
        T = TEXTURE_SIZE
        inv = self.inv_scale[mat]
        tu = (u * inv).astype(np.int32) % T
        tv = (v * inv).astype(np.int32) % T
        tv += mat.astype(np.int32) * T
        tv *= T
        tv += tu
        texel = self.atlas_flat[tv]
        # vertical faces: orientation to the key light, and a little occlusion near the floor
        face = np.where(xface, self.face_x, self.face_y) * np.clip(0.6 + 1.6 * z, 0.6, 1.0)
        light *= np.where(side, face * self.gain_side, np.where(ceil, np.float32(1.0), self.gain_top))
        light /= 1.0 + d * d * (1 / 324.0)
        light *= self.pix_vignette
        col = texel * light[:, None]
        col *= self.tint
        col[self.pix_deck] = 38.0
        out: F32 = col.astype(np.float32, copy=False)
        return out

    # --------------------------------------------------------------------------------------------- rendering

    def render_small(self, x: float, y: float, yaw: float, noise_pick: int = 0) -> U8:
        """Both lenses at render resolution, as stored (``lens_px x 2 lens_px``), with vignetting and noise."""
        pose = (float(x), float(y), float(yaw))
        if pose == self._last_pose and self._last_col is not None:  # standing still: the same view
            col = self._last_col.copy()
        else:
            a = yaw + self.az_rel
            cells = self.ray_cells(x, y, np.cos(a), np.sin(a))
            horizon = self.horizon(cells)
            horizon += self.row_offset[:, None]
            hit = np.searchsorted(horizon.ravel(), self.pix_query, side="left") - self.pix_row_start
            cy, sy = np.float32(math.cos(yaw)), np.float32(math.sin(yaw))
            cos_a = cy * self.pix_cos - sy * self.pix_sin
            sin_a = sy * self.pix_cos + cy * self.pix_sin
            col = self.shade(x, y, cells, self.pix_row, cos_a, sin_a, self.pix_tan, hit)
            # auto-exposure over both lenses, as the camera's own
            col *= np.float32(np.clip(AE_TARGET / max(float(col.mean()), 1.0), 0.5, 2.2))
            self._last_pose, self._last_col = pose, col.copy()
        col += self.noise[noise_pick % len(self.noise)]
        small = np.zeros((self.lens_px * 2 * self.lens_px, 3), np.uint8)
        small[self.pix_pos] = np.clip(col, 0, 255).astype(np.uint8)
        return small.reshape(self.lens_px, 2 * self.lens_px, 3)

    def compose(self, small: U8) -> U8:
        """Upscale a :meth:`render_small` image into a full ``H x W`` frame: each lens image scaled to its image
        circle's diameter and centred on the profile's lens centre (sub-pixel exact), black elsewhere."""
        w, h = self.profile.width, self.profile.height
        frame = np.zeros((h, w, 3), np.uint8)
        n = self.lens_px
        for i, lens in enumerate(LENSES):
            g = self.profile.lens(lens)
            _place_lens(frame, small[:, i * n:(i + 1) * n], g.cx, g.cy, g.circle_radius)
        return frame

    def render(self, x: float, y: float, yaw: float, noise_pick: int = 0) -> U8:
        """A full BGR frame seen from map pose ``(x, y, yaw)``."""
        return self.compose(self.render_small(x, y, yaw, noise_pick))


def _place_lens(frame: U8, lens_img: U8, cx: float, cy: float, radius: float) -> None:
    """Draw ``lens_img`` (the image circle's bounding square) into ``frame`` scaled to ``2 * radius`` across and
    centred on ``(cx, cy)`` (continuous pixels), clipped to the frame."""
    h, w = frame.shape[:2]
    k = 2 * radius / lens_img.shape[1]
    x0, x1 = max(0, math.floor(cx - radius)), min(w, math.ceil(cx + radius))
    y0, y1 = max(0, math.floor(cy - radius)), min(h, math.ceil(cy + radius))
    if x1 <= x0 or y1 <= y0:
        return
    # frame pixel X (centre X + 0.5) shows lens pixel u (centre u + 0.5): X + 0.5 = cx - radius + (u + 0.5) * k
    m = np.array([[k, 0.0, cx - radius - x0 + 0.5 * k - 0.5], [0.0, k, cy - radius - y0 + 0.5 * k - 0.5]])
    roi = cv2.warpAffine(lens_img, m, (x1 - x0, y1 - y0), flags=cv2.INTER_LINEAR, borderMode=cv2.BORDER_CONSTANT,
                         borderValue=(0, 0, 0))
    np.maximum(frame[y0:y1, x0:x1], roi, out=frame[y0:y1, x0:x1])


def front_crop(frame_bgr: U8, profile: ThetaSProfile, size: int = CROP_SIZE) -> U8:
    """The front-lens crop exactly as ingest makes it from a full-size frame (``tests/simulator/test_camera.py``
    checks it equals ``pipeline.ingest.crop``'s): the profile's crop square around the lens centre, masked outside
    its inscribed circle, resized with area interpolation, turned upright."""
    g = profile.lens("front")
    side = max(1, round(2 * g.crop_half))
    x0, y0 = round(g.cx - g.crop_half), round(g.cy - g.crop_half)
    crop = np.zeros((side, side, 3), np.uint8)
    h, w = frame_bgr.shape[:2]
    sx0, sy0, sx1, sy1 = max(x0, 0), max(y0, 0), min(x0 + side, w), min(y0 + side, h)
    crop[sy0 - y0:sy1 - y0, sx0 - x0:sx1 - x0] = frame_bgr[sy0:sy1, sx0:sx1]
    c = (side - 1) / 2
    yy, xx = np.mgrid[0:side, 0:side]
    r = g.mask_radius / g.crop_half * side / 2
    crop = crop * (((xx - c) ** 2 + (yy - c) ** 2) <= r * r).astype(np.uint8)[..., None]
    out = cv2.resize(crop, (size, size), interpolation=cv2.INTER_AREA)
    return np.ascontiguousarray(cv2.rotate(out, cv2.ROTATE_90_CLOCKWISE))
