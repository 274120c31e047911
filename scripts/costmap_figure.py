"""The figure of docs/costmap.md: where one NO GO frame's obstacle goes, band versus nearest, and the false marks
of each over a whole recording (true poses, the simulator's labels: the projection alone).

    python -m scripts.costmap_figure --sim SIM_OUT --building building_c --recording rec_000 \
        --out docs/images/costmap_projection.png
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from costmap.build import CostmapParams, Trajectory, build_costmap
from costmap.evaluate import Transform2D, truth_on_grid
from costmap.grid import LogOddsGrid
from costmap.inflation import distance_to_lethal_cells
from costmap.mapio import read_map_server
from costmap.projection import nearest_cells
from schemas.io import read_parquet
from schemas.layout import SimLayout
from schemas.tables import TRUTH


def _frames(sim: SimLayout, building: str, stem: str) -> tuple[Trajectory, np.ndarray]:
    t = read_parquet(TRUTH, sim.truth(building, stem)).to_pandas().sort_values("stamp_ns").iloc[::5]
    traj = Trajectory.from_arrays(t.x_m, t.y_m, t.yaw_rad, t.stamp_ns)
    return traj, np.where(t.traversable.to_numpy(), 0.95, 0.05)


def _pick(traj: Trajectory, p_go: np.ndarray, truth, params: CostmapParams) -> int:  # type: ignore[no-untyped-def]
    """A NO GO frame whose obstacle is 0.3-0.6 m ahead (the band's depth assumption is wrong there)."""
    g = truth.geometry
    for i in np.nonzero(p_go < 0.5)[0]:
        x, y, yaw = float(traj.x[i]), float(traj.y[i]), float(traj.yaw[i])
        rows, cols = g.rectangle_cells(x, y, yaw, (0.0, 1.0), params.nogo_width_m / 2)
        occ = truth.data[rows, cols] == 100
        if occ.any():
            wx, wy = g.cell_to_world(rows[occ], cols[occ])
            d = ((wx - x) * math.cos(yaw) + (wy - y) * math.sin(yaw)).min()
            if 0.3 <= d <= 0.6 and i > 10 and p_go[i - 1] < 0.5 and p_go[i - 3] > 0.5:
                return int(i)
    return int(np.nonzero(p_go < 0.5)[0][0])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--sim", type=Path, required=True)
    ap.add_argument("--building", default="building_a")
    ap.add_argument("--recording", default="rec_000")
    ap.add_argument("--out", type=Path, required=True)
    args = ap.parse_args()
    sim = SimLayout(args.sim)
    truth = read_map_server(sim.map_yaml(args.building))
    traj, p_go = _frames(sim, args.building, args.recording)
    params = CostmapParams(projection="nearest")
    band_p = replace(params, projection="band")
    maps = {"band (default)": build_costmap(traj, p_go, band_p), "nearest": build_costmap(traj, p_go, params)}
    geometry = next(iter(maps.values())).geometry
    i = _pick(traj, p_go, truth, params)
    x, y, yaw = float(traj.x[i]), float(traj.y[i]), float(traj.yaw[i])
    # the free evidence every GO frame and the body give (the nearest projection's first pass)
    grid = LogOddsGrid(geometry, params.log_odds)
    for xx, yy, aa, p in zip(traj.x, traj.y, traj.yaw, p_go, strict=True):
        if p >= 0.5:
            grid.miss(*geometry.rectangle_cells(float(xx), float(yy), float(aa), (0.0, 1.0), params.nogo_width_m / 2))
        grid.add(*geometry.disc_cells(float(xx), float(yy), params.robot_radius_m), params.log_odds.l_body)
    near = nearest_cells(geometry, grid.log_odds.copy(), x, y, yaw, 1.0, params.nogo_width_m / 2, params.hit_depth_m)
    band = geometry.rectangle_cells(x, y, yaw, band_p.hit_band, band_p.footprint_width_m / 2)
    obstacle, _free = truth_on_grid(truth, Transform2D(0.0, 0.0, 0.0), geometry)
    near_obs = distance_to_lethal_cells(obstacle) * geometry.resolution <= 0.18 + 1e-9
    fig, axes = plt.subplots(1, 3, figsize=(15, 5.2))
    ext = [geometry.origin_x, geometry.origin_x + geometry.width * geometry.resolution, geometry.origin_y,
           geometry.origin_y + geometry.height * geometry.resolution]
    ax = axes[0]
    img = np.ones((*geometry.shape, 3))
    img[grid.log_odds < 0] = (0.85, 0.95, 0.85)
    img[obstacle] = (0.2, 0.2, 0.2)
    img[band] = (0.9, 0.2, 0.2)
    img[near] = (0.2, 0.4, 0.95)
    ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
    ax.plot(traj.x[max(0, i - 15):i + 1], traj.y[max(0, i - 15):i + 1], ".", color="orange", ms=4)
    ax.arrow(x, y, 0.3 * math.cos(yaw), 0.3 * math.sin(yaw), width=0.03, color="orange")
    c, s = math.cos(yaw), math.sin(yaw)
    corners = [(0, -0.2), (1.0, -0.2), (1.0, 0.2), (0, 0.2), (0, -0.2)]
    ax.plot([x + u * c - v * s for u, v in corners], [y + u * s + v * c for u, v in corners], "k--", lw=1)
    ax.set_xlim(x - 1.6, x + 1.6)
    ax.set_ylim(y - 1.6, y + 1.6)
    ax.set_title("one NO GO frame: band (red) vs nearest (blue)\ngreen: seen free (GO frames, body); "
                 "black: true obstacles\ndashed: the rule's 1.0 x 0.4 m rectangle", fontsize=9)
    for ax, (name, cm) in zip(axes[1:], maps.items(), strict=True):
        img = np.ones((*geometry.shape, 3))
        img[cm.observations > 0] = (0.93, 0.93, 0.93)
        img[obstacle] = (0.55, 0.55, 0.55)
        lethal = cm.lethal
        img[lethal & near_obs] = (0.1, 0.6, 0.1)
        img[lethal & ~near_obs] = (0.9, 0.1, 0.1)
        ax.imshow(img, origin="lower", extent=ext, interpolation="nearest")
        ax.plot(traj.x, traj.y, "-", color="orange", lw=0.6)
        good, bad = int((lethal & near_obs).sum()), int((lethal & ~near_obs).sum())
        ax.set_title(f"{name}: lethal cells within 0.18 m of an obstacle\n{good} (green), {bad} not (red): "
                     f"precision {good / max(good + bad, 1):.2f}", fontsize=9)
        ax.set_aspect("equal")
    fig.suptitle(f"{args.building}/{args.recording}, true poses, the simulator's labels as predictions", fontsize=10)
    fig.tight_layout()
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"frame {i}: wrote {args.out}")


if __name__ == "__main__":
    main()
