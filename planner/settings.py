"""Plan settings: one frozen dataclass, defaults from the method's paper and the character file."""
from __future__ import annotations

import math

import numpy as np
from dataclasses import dataclass, replace

from planner.errors import PlannerInputError
from planner.terrain import FLAT, Terrain

MAX_TURN_RATE = 2 * math.pi      # rad/s: a turning cycle's yaw rate at most one turn a second


# PlanSettings fields whose ``gaitforge plan`` option has another name (errors name the option a user types)
_FLAGS = {"goal": "to", "pitch_limit": "pitch-band", "smooth_weight": "smooth", "coarse_factor": "coarse",
          "energy_stage": "energy", "mode": "plane"}


@dataclass(frozen=True)
class PlanSettings:
    """Everything a plan depends on besides the Morphology. SI units, radians.

    task: ``reach`` (start at rest in the initial pose, end with base x >= ``distance``) or
    ``cycle`` (periodic gait: final state = initial state except base x, which advances by
    ``speed`` x period, and on a slope base z, which climbs with it; ``turn_rate``: turned and moved
    along an arc). ``integrator``: the transcription of each interval (planner.transcription):
    ``radau3`` (default: Radau IIA collocation, order 5, so each step is the continuous motion under its
    held torque and force), ``radau2``, ``gauss2``, ``hermite_simpson``, ``midpoint``, ``backward``
    Euler (the first round's), ``trapezoidal`` or ``forward`` Euler (the method's paper). ``max_grf``
    bounds each contact's normal force in body weights (animals and robots take about 2-3) and
    ``max_loading_rate`` how fast it may change (body weights per second). The contact rules by default:
    a loaded foot does not slide (``no_slide``) and a step carries force only with its foot on the ground
    at both of its nodes (``contact_at_start``). Under the first round's rules (False, False, no rate
    limit) the sprints carried force on feet that hover and slide, two of the four characters' cycles
    failed a perturbation in MuJoCo and the Canine's 8 m sprint did not converge (bench/NOTES.md,
    seventh session; ``gaitforge plan --servos`` keeps them, measured there too).
    """

    task: str = "reach"
    distance: float = 8.0
    speed: float = 1.0
    period: float | None = None            # cycle: fixed period (s); None = free within the h band
    nodes: int = 150
    hm: float = 0.02
    h_min: float = 0.8
    h_max: float = 1.0
    max_froude: float | None = None        # reach: mean speed at most sqrt(max_froude g L), L the plan's length
                                           # scale (planner.nlp.characteristic_length): a lower bound on the steps
    mu: float = 5.0
    friction_directions: int = 10
    mode: str = "sagittal"
    height_band: float = 0.4
    integrator: str = "radau3"             # a name of planner.transcription.TRANSCRIPTIONS
    coarse_integrator: str | None = "backward"   # the coarse stage's transcription (None: as the fine one)
    max_grf: float | None = 3.0            # body weights: peak normal force of any one contact (None: 20)
    max_loading_rate: float | None = 60.0  # body weights per second: how fast a contact's force may change
                                           # (None: no limit)
    contact_at_start: bool = True          # a step's force needs its contact on the ground at both of its
                                           # nodes: a foot lands, then loads (no force while it falls in)
    standing_start: bool = False           # reach: the first step's contacts carry at least the body weight
                                           # (the plan starts standing, not in a free fall from the pose)
    landed_end: bool = False               # reach: the last step's too (it ends on its feet, not mid-leap)
    sagittal_seed: bool = True             # 3d reach or cycle in the plane: plan it sagittal first, start from it
    load_share: float = 0.0                # every contact carries, averaged over the plan (a cycle's period),
                                           # at least this share of an equal split of the body weight (0: no rule)
    friction_needs_contact: bool = False   # the complementarity bounds z (F_z + |F_t|), not z F_z: a foot off the
                                           # ground by eps / F carries no friction beyond that either
    stage_contact: bool = False            # collocation: complementarity at interior stages as well
    effort_fraction: float = 0.85          # plan within this share of each effort limit: the rest is the
                                           # feedback law's (and a 10% weaker motor's) headroom
    # drives' torque-speed lines, (joint, slope N m s/rad): |tau + slope qd| <= effort_fraction x effort at
    # every stage of every step, i.e. a motor's line (stall torque over no-load speed) through the
    # planned torque box's corners; the box |tau| <= effort_fraction x effort still holds as well
    torque_speed: tuple = ()
    energy_stage: bool = False
    stop_at_tolerance: bool = True         # the fine stage stops at its first iterate with eps at half the
                                           # complementarity tolerance and every row within constr_viol_tol
    coarse_factor: int = 3                 # solve N/coarse_factor nodes first; 1 = no coarse stage
    coarse_tol: float = 1e-4               # IPOPT tol of the coarse stage (it only seeds the fine one)
    coarse_constr_viol_tol: float = 1e-7
    tol: float = 1e-4
    constr_viol_tol: float = 1e-7           # 10x inside the residual tolerance of 1e-6
    max_iter: int = 3000
    max_time: float | None = None
    solver: str = "ipopt"                  # the fine stage's NLP solver: ipopt, or fatrop (planner/fatrop.py;
                                           # measured not to converge on these problems yet, bench/NOTES.md)
    linear_solver: str = "mumps"
    # MUMPS fill-reducing ordering. 6 = QAMD: on the banded KKT systems of a 150-node transcription
    # it factorises 1.2-1.5x faster than the METIS nested dissection that MUMPS's automatic choice (7)
    # takes at that size; the coarse stage keeps 7, which picks AMF there (bench/NOTES.md)
    mumps_pivot_order: int = 6
    eps_weight: float = 1e3
    reg_weight: float = 1e-3
    grf_weight: float = 0.0                # weight of the mean square normal force (body weights^2)
    smooth_weight: float = 0.0             # weight of sum (u[k+1] - u[k])^2 / N: less torque chatter
    no_slide: bool = True                  # loaded feet must not slide: F_z x slip speed <= eps as well
    verbose: bool = False
    pitch_limit: float = 0.5               # base pitch (and roll in 3d) within +- this of the start, rad
    guess: str = "gait"                    # gait: legs swing in alternation; still: pose held
    seed_stride: float = 0.3               # the gait seed's stride frequency, in sqrt(g / L)
    seed_amplitude: float = 1.0            # the gait seed's leg swing, x its default (0.35 rad hip, 0.25 below)
    ipopt_options: tuple = ()              # extra (name, value) IPOPT options, e.g. (("mu_init", 1e-2),)
    terrain: Terrain = FLAT                # the ground (planner.terrain): contacts, clearance, friction follow it
    edge_clearance: bool = False           # on stairs: limbs clear the edges, feet clear a ridge along them
                                           # (planned on from the plan without it; planner.plan)
    heading: float | None = None           # reach, 3d: the final base yaw, rad (None: free)
    goal: tuple[float, float] | None = None   # reach, 3d: the base ends at this (x, y), m (None: x >= distance)
    slip_rows: str = "dissipation"         # 3d friction complementarity: one row per contact, mu F_z gamma +
                                           # v_t . F_t <= eps ("dissipation"), or K + 1 rows ("per_direction");
                                           # sagittal plans always take the K + 1 = 3 rows
    swing_clearance: float = 0.0           # feet that travel over a step lift off and touch down at least at this
                                           # slope: gap_k + gap_k+1 >= this x tangential travel (0: no rows;
                                           # planner.constraints.swing_rows)
    turn_rate: float = 0.0                 # cycle, 3d: yaw rate, rad/s; the loop ends rotated by turn_rate x T
    symmetric: bool = False                # cycle: the second half period mirrors the first (left and right
                                           # swap: planner.constraints.symmetric_rows), so no leg limps

    def hover_load(self, fn, friction):
        """The force whose product with a contact's height the relaxed complementarity bounds: the normal
        force ``fn``, and with ``friction_needs_contact`` the friction ``friction`` (>= |F_t|) as well.
        Works on CasADi and NumPy arrays alike (the NLP's rows and the seed's check)."""
        return fn + friction if self.friction_needs_contact else fn

    def validate(self) -> "PlanSettings":
        """The settings, checked; a bad one raises PlannerInputError naming its ``gaitforge plan`` option."""
        def bad(name, why):
            v = getattr(self, name)
            if name in ("heading", "turn_rate") and isinstance(v, (int, float)):
                v = round(math.degrees(v), 9)      # given in degrees (per second) on the command line
            if name == "goal" and v is not None:
                v = ",".join(f"{float(c):g}" for c in v)
            flag = _FLAGS.get(name, name).replace('_', '-')
            if isinstance(v, bool):             # a switch: its name says it
                raise PlannerInputError(f"--{flag}: {why}", field=name, why=why)
            raise PlannerInputError(f"--{flag} {v!r}: {why}" if name != "goal" else f"--{flag} {v}: {why}",
                                    field=name, why=why)

        if self.task not in ("reach", "cycle"):
            bad("task", "must be reach or cycle")
        if self.mode not in ("sagittal", "3d"):
            bad("mode", "must be sagittal or 3d")
        from planner.transcription import TRANSCRIPTIONS
        for name in ("integrator", "coarse_integrator"):
            if getattr(self, name) is not None and getattr(self, name) not in TRANSCRIPTIONS:
                bad(name, "must be one of " + ", ".join(TRANSCRIPTIONS))
        if not (math.isfinite(self.effort_fraction) and 0 < self.effort_fraction <= 1):
            bad("effort_fraction", "must be in (0, 1]")
        for item in self.torque_speed:
            if not (isinstance(item, tuple) and len(item) == 2 and isinstance(item[0], str)
                    and isinstance(item[1], (int, float)) and math.isfinite(item[1]) and item[1] >= 0):
                raise PlannerInputError(f"torque-speed line {item!r}: must be (joint name, slope >= 0 N m s/rad)")
        if self.max_loading_rate is not None and not (math.isfinite(self.max_loading_rate) and self.max_loading_rate > 0):
            bad("max_loading_rate", "must be a positive number of body weights per second (0 on the command line "
                "or in a character file: no limit)")
        if self.max_grf is not None and not (math.isfinite(self.max_grf) and self.max_grf > 0):
            bad("max_grf", "must be a positive number of body weights")
        if not (isinstance(self.nodes, int) and 4 <= self.nodes <= 5000):
            bad("nodes", "must be an integer from 4 to 5000")
        for name in ("hm", "mu", "height_band"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                bad(name, "must be a positive number")
        if not (0 < self.h_min <= self.h_max):
            bad("h_min", "needs 0 < h_min <= h_max")
        if self.max_froude is not None and not (isinstance(self.max_froude, (int, float))
                                                and math.isfinite(self.max_froude) and self.max_froude > 0):
            bad("max_froude", "must be a positive number (v^2 / (g L) of the mean speed); 0 on the command line or in a character file: no limit")
        if self.task == "reach" and not (math.isfinite(self.distance) and self.distance >= 0):
            bad("distance", "must be a non-negative number of metres")
        if self.task == "reach" and self.distance == 0 and self.heading is None:
            bad("distance", "a reach of 0 m has nothing to do (the optimiser spends its horizon falling): give a "
                "distance, or --cycle --speed 0 to step in place, or in 3d --heading DEG to turn on the spot")
        if self.task == "cycle" and not math.isfinite(self.speed):
            bad("speed", "must be a finite speed in m/s")
        if self.period is not None and not (self.period > 0):
            bad("period", "must be positive")
        if self.friction_directions < 3 and self.mode == "3d":
            bad("friction_directions", "needs at least 3 in 3d")
        if self.solver not in ("ipopt", "fatrop"):
            bad("solver", "must be ipopt or fatrop")
        if self.solver == "fatrop" and self.max_loading_rate is not None:
            bad("solver", "fatrop cannot hold the loading-rate limit (its rows tie neighbouring steps' forces): add "
                "--max-loading-rate 0 or use ipopt")
        if not (isinstance(self.load_share, (int, float)) and math.isfinite(self.load_share) and 0.0 <= self.load_share <= 1.0):
            bad("load_share", "must be a number from 0 to 1 (the share of an equal split of the body weight)")
        if self.solver == "fatrop" and (self.standing_start or self.landed_end) and self.task == "reach":
            bad("solver", "fatrop cannot hold the standing start or the landed end (rows of the first or last "
                "step's forces outside its stage-wise form): add --no-standing-start --no-landed-end or use ipopt")
        if self.solver == "fatrop" and self.load_share > 0:
            bad("solver", "fatrop cannot hold the load share (a row of each contact's force over every step): add "
                "--load-share 0 or use ipopt")
        if self.solver == "fatrop" and self.task == "cycle":
            bad("solver", "fatrop cannot hold a cycle's periodicity (it couples the first and last stages): use ipopt")
        if self.guess not in ("still", "gait"):
            bad("guess", "must be still or gait")
        if not (isinstance(self.seed_stride, (int, float)) and math.isfinite(self.seed_stride)
                and 0.05 <= self.seed_stride <= 2.0):
            bad("seed_stride", "must be a number from 0.05 to 2 (strides per second in sqrt(g / L))")
        if not (isinstance(self.seed_amplitude, (int, float)) and math.isfinite(self.seed_amplitude)
                and 0.0 <= self.seed_amplitude <= 3.0):
            bad("seed_amplitude", "must be a number from 0 to 3 (x the gait seed's default swing)")
        for name in ("tol", "constr_viol_tol", "coarse_tol", "coarse_constr_viol_tol"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                bad(name, "must be a positive number")
        if not (isinstance(self.max_iter, int) and self.max_iter >= 0):
            bad("max_iter", "must be a non-negative integer")
        for name in ("smooth_weight", "reg_weight", "eps_weight", "grf_weight"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                bad(name, "must be a non-negative number")
        if not (isinstance(self.swing_clearance, (int, float)) and math.isfinite(self.swing_clearance)
                and 0.0 <= self.swing_clearance <= 10.0):
            bad("swing_clearance", "must be a number from 0 (no rule) to 10 (a lift-off slope, rise per metre of travel)")
        if not (math.isfinite(self.pitch_limit) and 0 < self.pitch_limit <= 1.5):
            bad("pitch_limit", "must be in (0, 1.5] rad")
        if not (isinstance(self.friction_directions, int) and self.friction_directions >= 1):
            bad("friction_directions", "must be a positive integer")
        if self.mumps_pivot_order not in range(8) or self.mumps_pivot_order == 1:
            bad("mumps_pivot_order", "must be 0 (AMD), 2 (AMF), 3 (SCOTCH), 4 (PORD), 5 (METIS), 6 (QAMD) or 7 (auto)")
        if not isinstance(self.terrain, Terrain):
            bad("terrain", "must be a planner.terrain.Terrain")
        self.terrain.validate()
        if self.task == "cycle" and self.terrain.kind not in ("flat", "slope"):
            raise PlannerInputError(f"--terrain: {self.terrain.describe()}: a --cycle loops on flat ground or a slope "
                                    "only (on stairs or a height map the ground under it does not repeat: plan a "
                                    "reach task on this terrain)")
        if self.task == "cycle" and self.terrain.kind == "slope" and self.turn_rate != 0.0:
            raise PlannerInputError(f"--terrain: {self.terrain.describe()}: a turning --cycle loops on flat ground "
                                    "only (on a slope the ground turns under it: drop --turn-rate)")
        for name in ("heading", "goal", "turn_rate"):
            v = getattr(self, name)
            if v is None or v == 0.0:
                continue
            if self.mode != "3d":
                bad(name, "needs --plane 3d (the sagittal model cannot turn)")
            if not all(math.isfinite(float(c)) for c in np.atleast_1d(np.asarray(v, dtype=float))):
                bad(name, "must be finite")
        if (self.heading is not None or self.goal is not None) and self.task != "reach":
            bad("heading" if self.heading is not None else "goal", "is for a reach task (a cycle turns with --turn-rate)")
        if math.isfinite(self.turn_rate) and abs(self.turn_rate) > MAX_TURN_RATE:
            bad("turn_rate", f"must be within +-{math.degrees(MAX_TURN_RATE):g} degrees per second")
        if self.turn_rate != 0.0 and self.task != "cycle":
            bad("turn_rate", "is for a --cycle (a reach task turns with --heading or --to)")
        if self.symmetric and self.task != "cycle":
            bad("symmetric", "is for a --cycle (a reach starts and ends at rest, so its halves cannot mirror)")
        if self.symmetric and self.turn_rate != 0.0:
            bad("symmetric", "and --turn-rate: a turning gait is not its own mirror image (drop one)")
        if self.symmetric and self.nodes % 2:
            bad("nodes", "a --symmetric cycle needs an even number of steps (half of them per mirrored half)")
        if self.goal is not None and len(self.goal) != 2:
            bad("goal", "must be (x, y) in m")
        if self.slip_rows not in ("dissipation", "per_direction"):
            bad("slip_rows", "must be dissipation or per_direction")
        if self.coarse_factor < 1:
            bad("coarse_factor", "must be at least 1")
        if self.max_time is not None and not self.max_time > 0:
            bad("max_time", "must be positive")
        return self

    def with_(self, **kw) -> "PlanSettings":
        return replace(self, **kw)

    def to_dict(self) -> dict:
        import json
        from dataclasses import asdict

        return asdict(self) | {"terrain": json.loads(self.terrain.to_json())}
