"""The ground a plan walks on: flat, a slope, stairs or a height map, as smooth CasADi expressions.

``Terrain.height(x, y)`` (m) and its gradient are twice differentiable everywhere, so the NLP's rows
stay smooth for IPOPT: a slope's foot (the kink at ``x0``) is rounded by a softplus and each stair's
edge by a tanh over ``edge`` m (5 mm by default: the step rises 88% of its height within +-5 mm of
its edge and is exactly flat 10 cm from it); a height map is a cubic B-spline through its grid
(CasADi ``interpolant('bspline')``), held at its border value outside the grid.

Specs (command line ``--terrain``): ``flat``; ``slope:ANGLE_DEG[,X0]`` (rising along +x from x0 m);
``stairs:RISE,RUN,X0[,STEPS]`` (m; the first step's edge at x0, 10 steps unless given); ``heightmap:FILE,
M_PER_CELL[,SCALE[,X0[,Y0]]]`` (a CSV grid of heights in m or a PNG, grey level / max = 1, each times
SCALE; rows along +y, columns along +x, the first cell's centre at (x0, y0), default (-0.5 m, centred
on y = 0)). The character file's ``[planning] terrain = {kind = "slope", angle = 10}`` takes the same
fields by name (``angle``, ``x0``, ``rise``, ``run``, ``steps``, ``edge``, ``file``, ``cell``, ``scale``,
``y0``).
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass, replace
from functools import lru_cache
from pathlib import Path

import casadi as ca
import numpy as np

from planner.errors import TerrainError

KINDS = ("flat", "slope", "stairs", "heightmap")
EDGE = 0.005          # m: default rounding of a stair edge or a slope's foot
EDGE_MARGIN = 0.25    # of a stair's rise: how far limbs pass above its corner and feet swing over it
EDGE_ZONE = 1 / 16    # of a stair's run: the width of the band along each edge where a foot does not stand
DEFAULT_STEPS = 10
MAX_OFFSET = 1e4        # m: x0, y0 at most this far from the start
MAX_HEIGHT = 1e3        # m: a height map's heights (after its scale) within +-this
MAX_CELL = 100.0        # m: a height map's cell at most this
MAX_CELLS = 250_000     # a height map's grid at most this many cells (500 x 500)
FIELDS = {"flat": (), "slope": ("angle", "x0", "edge"), "stairs": ("rise", "run", "x0", "steps", "edge"),
          "heightmap": ("file", "cell", "scale", "x0", "y0")}


@dataclass(frozen=True)
class Terrain:
    """A ground surface z = height(x, y). SI units; ``angle_deg`` degrees. Flat is the default."""

    kind: str = "flat"
    angle_deg: float = 0.0        # slope
    x0: float = 0.0               # slope's foot, first stair edge, height map's first cell centre (m)
    rise: float = 0.0             # stairs, m per step
    run: float = 0.0              # stairs, m per tread
    steps: int = 0                # stairs
    edge: float = EDGE            # m, rounding of edges
    heights: tuple[tuple[float, ...], ...] = ()   # height map (ny rows along y, nx columns along x), m
    cell: float = 0.0             # height map: m between grid cells (pixels)
    y0: float = 0.0               # height map: y of the first row's centre (m)
    source: str = ""              # height map: the file it came from (for messages only)

    @property
    def is_flat(self) -> bool:
        return self.kind == "flat"

    # ---- expressions -------------------------------------------------------------------------------
    def height(self, x, y):
        """Surface height (m) at (x, y): a CasADi expression for SX/MX input, an array for numbers."""
        return self._eval(x, y)[0]

    def gradient(self, x, y):
        """(dh/dx, dh/dy) at (x, y)."""
        _, hx, hy = self._eval(x, y)
        return hx, hy

    @property
    def has_edges(self) -> bool:
        """Whether the surface has sharp convex edges a straight limb can cut while its ends stay above
        it: stairs. Flat ground and a slope up have none; a slope down's top and a height map's bumps
        are obtuse or smooth, and the ends' clearance serves there."""
        return self.kind == "stairs"

    def edge_bump(self, x):
        """Height (m) of a ridge along every stair edge that contact points must clear (0 on terrains
        without edges): EDGE_MARGIN x the rise at the edge, falling off as sech^2 over EDGE_ZONE x the
        run (1% of its height three zones out). A foot then swings over a corner with that margin and
        does not stand on the edge, where a foot in physics slips off or rolls over it; x CasADi or
        numbers."""
        if not self.has_edges:
            return 0 * x
        b, w = EDGE_MARGIN * abs(self.rise), EDGE_ZONE * self.run
        th = ca.tanh if isinstance(x, (ca.SX, ca.MX, ca.DM)) else np.tanh
        return b * sum(1 - th((x - self.x0 - i * self.run) / w) ** 2 for i in range(self.steps))

    def landing_gap(self, p):
        """Height of contact points p (3 x n) above the terrain and its edges' ridges (``edge_bump``):
        the contacts' lower bound; equal to ``gap`` on terrains without edges."""
        return self.gap(p) if not self.has_edges else self.gap(p) - self.edge_bump(p[0, :])

    def envelope(self, reach: float) -> "Terrain":
        """A surface at or above this one everywhere that has every convex edge's full height (to
        0.25%) ``reach`` / 2 before the edge on its open side and half of it ``reach`` before: the
        stairs moved ``reach`` towards their lower side with their edges rounded over ``reach`` / 6, so a
        point within ``reach`` / 2 of an edge must clear its corner, and the surface's slope stays
        moderate (3 rise / reach) for the solver. Terrains without edges are returned as they are."""
        if self.kind == "stairs":
            return replace(self, x0=self.x0 - math.copysign(reach, self.rise), edge=max(self.edge, reach / 6.0))
        return self

    def edge_spacing(self) -> float:
        """Spacing (m) of the points along a limb kept above ``envelope``: a tenth of a stair's run."""
        return 0.1 * self.run

    @property
    def grade(self) -> float:
        """dz/dx of a slope's incline (tan of its angle); 0 for every other kind. A cycle on a slope
        climbs grade x its advance per period."""
        return math.tan(math.radians(self.angle_deg)) if self.kind == "slope" else 0.0

    def gap(self, p, sagittal_y: bool = False):
        """Vertical height of points p (3 x n) above the surface; flat: exactly p[2, :]."""
        if self.is_flat:
            return p[2, :]
        return p[2, :] - self._eval(p[0, :], p[1, :])[0]

    def frame(self, x, y, mode: str):
        """(n, t1, t2): unit normal and tangents (3-vectors) at (x, y). ``sagittal``: the normal in the
        x-z plane (dh/dy ignored), t1 along the surface in x-z, t2 = y. On flat ground: z, x, y."""
        _, hx, hy = self._eval(x, y)
        if mode == "sagittal":
            hy = 0 * hy
        a = _sqrt(1 + hx * hx + hy * hy)
        b = _sqrt(1 + hx * hx)
        n = (-hx / a, -hy / a, 1 / a)
        t1 = (1 / b, 0 * hx, hx / b)
        t2 = (-hx * hy / (a * b), (1 + hx * hx) / (a * b), hy / (a * b))
        return n, t1, t2

    def _eval(self, x, y):
        f = _functions(self)
        if isinstance(x, (ca.SX, ca.MX)) or isinstance(y, (ca.SX, ca.MX)):
            x, y = ca.SX(x) if isinstance(x, (int, float)) else x, y
            n = x.numel()
            if n == 1:
                return f(x, y)
            outs = [f(x[i], y[i]) for i in range(n)]
            return tuple(ca.horzcat(*[o[j] for o in outs]) for j in range(3))
        xa, ya = np.broadcast_arrays(np.asarray(x, dtype=float), np.asarray(y, dtype=float))
        shape = xa.shape
        out = f.map(max(xa.size, 1))(xa.reshape(1, -1), ya.reshape(1, -1)) if xa.size else (np.zeros(0),) * 3
        return tuple(np.array(o, dtype=float).reshape(shape) for o in out)

    def heights_np(self, x, y) -> np.ndarray:
        return np.asarray(self.height(x, y), dtype=float)

    # ---- bounds and description -------------------------------------------------------------------
    def height_range(self, x_lo: float, x_hi: float, y_lo: float = -1.0, y_hi: float = 1.0) -> tuple[float, float]:
        """(lowest, highest) surface height over the box, sampled every cm (and every grid cell)."""
        if self.is_flat:
            return 0.0, 0.0
        nx = int(min(4000, max(50, (x_hi - x_lo) / 0.01)))
        ny = 1 if self.kind != "heightmap" else int(min(400, max(5, (y_hi - y_lo) / max(self.cell, 0.01))))
        X, Y = np.meshgrid(np.linspace(x_lo, x_hi, nx), np.linspace(y_lo, y_hi, ny))
        h = self.heights_np(X, Y)
        return float(h.min()), float(h.max())

    def describe(self) -> str:
        if self.kind == "flat":
            return "flat ground"
        if self.kind == "slope":
            return f"a {self.angle_deg:g} degree slope from x = {self.x0:g} m"
        if self.kind == "stairs":
            return f"{self.steps} stairs of {self.rise:g} m rise and {self.run:g} m run from x = {self.x0:g} m"
        H = np.array(self.heights)
        return (f"a height map {Path(self.source).name or ''} ({H.shape[1]} x {H.shape[0]} cells of {self.cell:g} m, "
                f"heights {H.min():.3g} to {H.max():.3g} m)")

    def grid_axes(self) -> tuple[np.ndarray, np.ndarray]:
        """Height map: the x and y of its columns and rows (m)."""
        H = np.array(self.heights)
        return self.x0 + self.cell * np.arange(H.shape[1]), self.y0 + self.cell * np.arange(H.shape[0])

    def to_json(self) -> str:
        """The terrain as a JSON string (it travels in trajectory.npz and report.json)."""
        d = {k: v for k, v in asdict(self).items() if v != getattr(FLAT, k) or k == "kind"}
        return json.dumps(d, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> "Terrain":
        try:
            d = json.loads(text) if text else {"kind": "flat"}
            if not isinstance(d, dict):
                raise TypeError("not an object")
            if "heights" in d:
                d["heights"] = tuple(tuple(float(v) for v in row) for row in d["heights"])
            t = cls(**d)
        except (TypeError, ValueError) as e:
            raise TerrainError(f"terrain {text[:80]!r}: not a terrain description ({e})") from None
        return t.validate()

    def validate(self) -> "Terrain":
        def bad(what: str) -> None:
            raise TerrainError(f"terrain {self.kind}: {what}")

        if self.kind not in KINDS:
            raise TerrainError(f"terrain kind {self.kind!r} is not one of {', '.join(KINDS)}")
        if not (math.isfinite(self.edge) and self.edge > 0):
            bad(f"edge {self.edge!r} must be a positive number of metres")
        if self.kind == "slope" and not (math.isfinite(self.angle_deg) and -60 < self.angle_deg < 60):
            bad(f"angle {self.angle_deg!r} must be between -60 and 60 degrees")
        if not (math.isfinite(self.x0) and abs(self.x0) <= MAX_OFFSET):
            bad(f"x0 {self.x0!r} must be a number of metres within +-{MAX_OFFSET:g} of the start")
        if self.kind == "stairs":
            if not (math.isfinite(self.rise) and abs(self.rise) <= 1.0):
                bad(f"rise {self.rise!r} must be a number of metres within +-1")
            if not (math.isfinite(self.run) and self.run > 4 * self.edge):
                bad(f"run {self.run!r} must be a number of metres above 4 x the edge rounding ({4 * self.edge:g} m)")
            if not (isinstance(self.steps, int) and 1 <= self.steps <= 200):
                bad(f"steps {self.steps!r} must be an integer from 1 to 200")
        if self.kind == "heightmap":
            H = np.array(self.heights, dtype=float)
            if H.size == 0:
                bad(f"the grid {self.source or ''} is empty: no heights in it")
            if H.ndim == 2 and not np.all(np.isfinite(H)):     # the worse fault first: a grid of any size
                r, c = (int(i) for i in np.argwhere(~np.isfinite(H))[0])
                bad(f"the grid {self.source or ''} holds a non-finite height ({H[r, c]:g} at row {r + 1}, column {c + 1})")
            if H.ndim != 2 or H.shape[0] < 4 or H.shape[1] < 4:
                bad(f"the grid {self.source or ''} must be at least 4 x 4 cells, not {H.shape}")
            if H.size > MAX_CELLS:
                bad(f"the grid {self.source or ''} has {H.shape[0]} x {H.shape[1]} cells, more than {MAX_CELLS}: "
                    "resample it coarser (a plan covers a few metres, and the planner's spline through a larger "
                    "grid takes minutes to build)")
            if np.abs(H).max() > MAX_HEIGHT:
                bad(f"the grid {self.source or ''} reaches {np.abs(H).max():.3g} m (after its scale), beyond +-"
                    f"{MAX_HEIGHT:g} m: check the height scale")
            if not (math.isfinite(self.cell) and 0 < self.cell <= MAX_CELL):
                bad(f"cell {self.cell!r} must be a positive number of metres per cell, at most {MAX_CELL:g}")
            if not (math.isfinite(self.y0) and abs(self.y0) <= MAX_OFFSET):
                bad(f"y0 {self.y0!r} must be a number of metres within +-{MAX_OFFSET:g} of the start")
        return self


FLAT = Terrain()


def _sqrt(v):
    return ca.sqrt(v) if isinstance(v, (ca.SX, ca.MX, ca.DM)) else np.sqrt(v)


@lru_cache(maxsize=32)
def _functions(t: Terrain) -> ca.Function:
    """(x, y) -> (h, dh/dx, dh/dy), SX."""
    x, y = ca.SX.sym("x"), ca.SX.sym("y")
    if t.kind == "flat":
        h = 0 * x
    elif t.kind == "slope":
        u = (x - t.x0) / t.edge
        softplus = ca.fmax(u, 0) + ca.log1p(ca.exp(-ca.fabs(u)))     # log(1 + e^u), overflow-free
        h = math.tan(math.radians(t.angle_deg)) * t.edge * softplus
    elif t.kind == "stairs":
        h = 0
        for i in range(t.steps):
            h = h + 0.5 * t.rise * (1 + ca.tanh((x - t.x0 - i * t.run) / t.edge))
    else:
        H = np.array(t.heights, dtype=float)
        xs, ys = t.grid_axes()
        spline = ca.interpolant("heightmap", "bspline", [xs, ys], H.ravel())   # x fastest: H[iy, ix]
        xc = ca.fmin(ca.fmax(x, xs[0]), xs[-1])
        yc = ca.fmin(ca.fmax(y, ys[0]), ys[-1])
        h = spline(ca.vertcat(xc, yc))
    h = ca.SX(h)
    g = ca.jacobian(h, ca.vertcat(x, y))
    return ca.Function("terrain", [x, y], [h, g[0], g[1]])


# ---- specs -----------------------------------------------------------------------------------------

def _number(kind: str, name: str, text) -> float:
    try:
        v = float(text)
    except (TypeError, ValueError):
        raise TerrainError(f"terrain {kind}: {name} {text!r} is not a number") from None
    if not math.isfinite(v):
        raise TerrainError(f"terrain {kind}: {name} {text!r} is not a finite number")
    return v


def terrain_from_mapping(d: dict, base_dir: Path | None = None) -> Terrain:
    """A Terrain from plain data (the character file's ``[planning] terrain`` table): ``kind`` and the
    fields of that kind by name; a height map's ``file`` is relative to ``base_dir``."""
    kind = d.get("kind", "flat")
    if kind not in KINDS:
        raise TerrainError(f"terrain kind {kind!r} is not one of {', '.join(KINDS)}")
    unknown = sorted(set(d) - {"kind", *FIELDS[kind]})
    if unknown:
        raise TerrainError(f"terrain {kind}: unknown field(s) {', '.join(unknown)} (known: {', '.join(FIELDS[kind]) or 'none'})")
    if kind == "flat":
        return FLAT
    kw = {"kind": kind}
    if "x0" in d:
        kw["x0"] = _number(kind, "x0", d["x0"])
    if "edge" in d:
        kw["edge"] = _number(kind, "edge", d["edge"])
    if kind == "slope":
        if "angle" not in d:
            raise TerrainError("terrain slope: needs angle (degrees)")
        kw["angle_deg"] = _number(kind, "angle", d["angle"])
    elif kind == "stairs":
        for k in ("rise", "run"):
            if k not in d:
                raise TerrainError(f"terrain stairs: needs {k} (m)")
            kw[k] = _number(kind, k, d[k])
        steps = d.get("steps", DEFAULT_STEPS)
        v = _number(kind, "steps", steps)
        if v != int(v):
            raise TerrainError(f"terrain stairs: steps {steps!r} is not a whole number")
        kw["steps"] = int(v)
    else:
        if "file" not in d or "cell" not in d:
            raise TerrainError("terrain heightmap: needs file (a .csv or .png) and cell (metres per cell)")
        path = Path(str(d["file"]))
        if base_dir is not None and not path.is_absolute():
            path = base_dir / path
        scale = _number(kind, "scale", d.get("scale", 1.0))
        H = read_height_grid(path) * scale
        cell = _number(kind, "cell", d["cell"])
        kw.update(heights=tuple(tuple(float(v) for v in row) for row in H), cell=cell, source=str(path),
                  x0=kw.get("x0", -0.5), y0=_number(kind, "y0", d["y0"]) if "y0" in d else -0.5 * cell * (H.shape[0] - 1))
    return Terrain(**kw).validate()


def read_height_grid(path: Path) -> np.ndarray:
    """(ny, nx) heights from a CSV (numbers, comma separated, one row per line, m) or a PNG (grey level
    over the largest level of its bit depth, 0..1; the first image row is the first row, y0)."""
    if not path.is_file():
        raise TerrainError(f"terrain heightmap: {path}: no such file")
    suf = path.suffix.lower()
    if suf == ".csv":
        try:
            lines = (line.partition("#")[0] for line in path.read_text(encoding="utf-8-sig").splitlines())
            rows = [line.split(",") for line in lines if line.strip()]         # '#' comments, as np.loadtxt
        except (OSError, UnicodeDecodeError) as e:
            raise TerrainError(f"terrain heightmap: {path}: unreadable ({e})") from None
        widths = sorted({len(r) for r in rows})
        if len(widths) > 1:
            i = next(i for i, r in enumerate(rows) if len(r) != len(rows[0]))
            raise TerrainError(f"terrain heightmap: {path}: row {i + 1} has {len(rows[i])} values, row 1 has "
                               f"{len(rows[0])}: every row of the grid needs the same number")
        try:
            H = np.array([[float(v) for v in r] for r in rows], dtype=float).reshape(len(rows), widths[0] if widths else 0)
        except ValueError as e:
            raise TerrainError(f"terrain heightmap: {path}: not a CSV grid of numbers ({e})") from None
    elif suf == ".png":
        from PIL import Image, UnidentifiedImageError

        try:
            with Image.open(path) as im:
                mode = im.mode
                arr = np.asarray(im.convert("I") if mode in ("I;16", "I;16B", "I") else im.convert("L"), dtype=float)
        except (UnidentifiedImageError, OSError) as e:
            raise TerrainError(f"terrain heightmap: {path}: not a readable PNG ({e})") from None
        H = arr / (65535.0 if mode.startswith("I") else 255.0)
    else:
        raise TerrainError(f"terrain heightmap: {path}: must be a .csv or .png file")
    return H


def parse_terrain(spec: str, base_dir: Path | None = None) -> Terrain:
    """A Terrain from a command-line spec (see the module docstring)."""
    text = spec.strip()
    kind, _, rest = text.partition(":")
    kind = kind.strip().lower()
    args = [a.strip() for a in rest.split(",")] if rest.strip() else []
    if kind not in KINDS:
        raise TerrainError(f"--terrain {spec!r}: kind {kind!r} is not one of {', '.join(KINDS)} "
                           "(e.g. slope:10, stairs:0.1,0.3,1.0, heightmap:map.csv,0.05)")
    names = {"flat": (), "slope": ("angle", "x0"), "stairs": ("rise", "run", "x0", "steps"),
             "heightmap": ("file", "cell", "scale", "x0", "y0")}[kind]
    need = {"flat": 0, "slope": 1, "stairs": 3, "heightmap": 2}[kind]
    if not (need <= len(args) <= len(names)):
        form = {"flat": "flat", "slope": "slope:ANGLE_DEG[,X0]", "stairs": "stairs:RISE,RUN,X0[,STEPS]",
                "heightmap": "heightmap:FILE,M_PER_CELL[,SCALE[,X0[,Y0]]]"}[kind]
        raise TerrainError(f"--terrain {spec!r}: expected {form}")
    try:
        return terrain_from_mapping({"kind": kind, **dict(zip(names, args))}, base_dir)
    except TerrainError as e:
        raise TerrainError(f"--terrain {spec!r}: {e}") from None


# ---- numeric helpers for saved plans ---------------------------------------------------------------

def world_forces(terrain: Terrain, mode: str, fn: np.ndarray, ft: np.ndarray, P: np.ndarray) -> np.ndarray:
    """(N, nc, 3) world forces from normal ``fn`` (N, nc) and tangential ``ft`` (N, nc, 2) components in
    the terrain's frame under the contacts at ``P`` (N, nc, 3), all in the same units."""
    F = np.zeros(fn.shape + (3,))
    if terrain.is_flat:
        F[..., 0], F[..., 2] = ft[..., 0], fn
        if mode == "3d":
            F[..., 1] = ft[..., 1]
        return F
    n, t1, t2 = (np.stack(v, axis=-1) for v in terrain.frame(P[..., 0], P[..., 1], mode))
    F = fn[..., None] * n + ft[..., 0:1] * t1
    if mode == "3d":
        F = F + ft[..., 1:2] * t2
    return F


def split_forces(terrain: Terrain, mode: str, F: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normal component (...,), tangential part (..., 3)) of world forces F (..., 3) on the terrain
    under the points P (..., 3). Flat: (F_z, (F_x, F_y, 0)) exactly."""
    if terrain.is_flat:
        Ft = F.copy()
        Ft[..., 2] = 0.0
        return F[..., 2].copy(), Ft
    n = np.stack(terrain.frame(P[..., 0], P[..., 1], mode)[0], axis=-1)
    Fn = np.sum(F * n, axis=-1)
    return Fn, F - Fn[..., None] * n


def frame_components(terrain: Terrain, mode: str, F: np.ndarray, P: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(normal (...,), tangential (..., 2)) components of world vectors F (..., 3) in the terrain's frame
    under P (..., 3): the inverse of ``world_forces``. Flat: (F_z, (F_x, F_y)) exactly."""
    if terrain.is_flat:
        return F[..., 2].copy(), F[..., :2].copy()
    n, t1, t2 = (np.stack(v, axis=-1) for v in terrain.frame(P[..., 0], P[..., 1], mode))
    return np.sum(F * n, axis=-1), np.stack([np.sum(F * t1, axis=-1), np.sum(F * t2, axis=-1)], axis=-1)
