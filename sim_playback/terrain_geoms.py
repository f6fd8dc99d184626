"""The plan's ground in MuJoCo: a plane, boxes for a slope or stairs, a height field for a height map.

Every surface sits one contact-sphere radius ``r`` below the planner's (along its normal for a slope,
straight down otherwise), so a sphere centred on a planned contact point touches it as the point
touches the planner's surface. The boxes' edges are sharp where the planner's terrain rounds them over
``Terrain.edge`` (5 mm by default); a height field is MuJoCo's piecewise-linear triangulation of the
planner's surface (a cubic B-spline through the grid's heights) sampled :data:`UPSAMPLE` times per
cell, and MuJoCo has no ground outside the grid where the planner holds its border heights (the
planner refuses a reach that would leave the map).
"""
from __future__ import annotations

import math

import numpy as np

from planner.terrain import Terrain

BIG = 50.0   # m: half-extent of boxes that stand for unbounded ground
UPSAMPLE = 4            # a height field samples the planner's surface this many times per grid cell ...
MAX_FIELD = 1_000_000   # ... up to this many samples in all


def add_ground(spec, mujoco, terrain: Terrain, r: float, friction, solref) -> list[str]:
    """Add the ground geoms of ``terrain`` to ``spec.worldbody``; returns their names, ``floor`` first."""
    wb = spec.worldbody
    common = dict(friction=friction, contype=1, conaffinity=1, solref=solref)
    BOX = mujoco.mjtGeom.mjGEOM_BOX
    if terrain.kind == "flat":
        wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], pos=[0, 0, -r], **common)
        return ["floor"]
    if terrain.kind == "heightmap":
        xs, ys = terrain.grid_axes()
        # MuJoCo's field is linear between its samples: sample the planner's own surface (a cubic spline
        # through the grid, which rings near a steep change) UPSAMPLE times finer, so the replay's ground
        # is the plan's to a fraction of a cell (a 0.3 m cliff: the spline's 3 cm overshoot was missing)
        f = max(1, min(UPSAMPLE, int(math.sqrt(MAX_FIELD / (len(xs) * len(ys))))))
        xs = np.linspace(xs[0], xs[-1], f * (len(xs) - 1) + 1)
        ys = np.linspace(ys[0], ys[-1], f * (len(ys) - 1) + 1)
        X, Y = np.meshgrid(xs, ys)                            # (ny, nx), rows along +y
        H = terrain.heights_np(X, Y)
        lo, hi = float(H.min()), float(H.max())
        span = max(hi - lo, 1e-6)
        ny, nx = H.shape
        rx, ry = 0.5 * (xs[-1] - xs[0]), 0.5 * (ys[-1] - ys[0])
        spec.add_hfield(name="terrain", size=[rx, ry, span, 0.1 + span], nrow=ny, ncol=nx,
                        userdata=((H - lo) / span).ravel().tolist())
        # the plane under the map: far below its lowest point, so nothing stands on it unnoticed
        wb.add_geom(name="floor", type=mujoco.mjtGeom.mjGEOM_PLANE, size=[0, 0, 1], pos=[0, 0, lo - r - 0.5], **common)
        wb.add_geom(name="terrain", type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname="terrain",
                    pos=[xs[0] + rx, ys[0] + ry, lo - r], **common)
        return ["floor", "terrain"]
    depth = 2.0
    # flat ground before x0, as a box whose top is z = -r and whose far end is x0; it reaches BIG behind
    # the start (x = 0) as well as behind x0, and what lies beyond x0 reaches BIG past both
    back = min(terrain.x0, 0.0) - BIG
    wb.add_geom(name="floor", type=BOX, size=[0.5 * (terrain.x0 - back), BIG, depth],
                pos=[0.5 * (terrain.x0 + back), 0, -r - depth], **common)
    ahead = max(terrain.x0, 0.0) + BIG - terrain.x0      # m along x from x0
    if terrain.kind == "slope":
        a = math.radians(terrain.angle_deg)
        t = np.array([math.cos(a), 0.0, math.sin(a)])
        n = np.array([-math.sin(a), 0.0, math.cos(a)])
        half = 0.5 * ahead / math.cos(a)
        c = np.array([terrain.x0, 0.0, 0.0]) - r * n + half * t - depth * n
        quat = [math.cos(-a / 2), 0.0, math.sin(-a / 2), 0.0]          # about y by -a: x -> t
        wb.add_geom(name="slope", type=BOX, size=[half, BIG, depth], pos=c.tolist(), quat=quat, **common)
        return ["floor", "slope"]
    names = ["floor"]
    low = min(0.0, terrain.rise * terrain.steps) - r - depth
    for i in range(terrain.steps):
        top = (i + 1) * terrain.rise - r
        xa = terrain.x0 + i * terrain.run
        xb = xa + terrain.run if i < terrain.steps - 1 else max(xa, 0.0) + 2 * BIG
        half = 0.5 * (top - low)
        wb.add_geom(name=f"stair{i}", type=BOX, size=[0.5 * (xb - xa), BIG, half],
                    pos=[0.5 * (xa + xb), 0, low + half], **common)
        names.append(f"stair{i}")
    return names
