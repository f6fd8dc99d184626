"""``gaitforge plan CHARACTER``: a contact-implicit gait, saved as DIR/trajectory.npz + report.json."""
from __future__ import annotations

import math
import sys
from pathlib import Path

from gaitforge import exitcodes
from gaitforge.replay_tries import (DEFAULT_TRIES, MAX_TRIES, TryOutcome, can_check, describe_seed,
                                    plan_until_it_replays)
from planner.errors import ImpossibleTaskError, PlannerInputError, TerrainError
from planner.nlp import METHOD_BAND, METHOD_GRF
from planner.plan import (REPLAYED_FROUDE, body_band, body_grf, body_step, plan, plan_free_if_mirror_fails,
                          plan_to_step_target, reach_nodes)
from planner.settings import PlanSettings
from planner.step_accuracy import METHOD_STEP, finer_step
from planner.symmetry import can_mirror
from planner.transcription import TRANSCRIPTIONS
from planner.trajectory import Trajectory, TrajectoryFileError
from urdf_io import MorphologyError, load_character

from hw_export.errors import ServoMapError

ERRORS = [(MorphologyError, exitcodes.BAD_INPUT), (PlannerInputError, exitcodes.BAD_INPUT),
          (TrajectoryFileError, exitcodes.BAD_INPUT), (ServoMapError, exitcodes.BAD_INPUT)]


def register(sub) -> None:
    p = sub.add_parser("plan", help="plan a gait (contact-implicit trajectory optimisation)")
    p.add_argument("character", help="bundled name, or path to a .toml or .urdf")
    task = p.add_mutually_exclusive_group()
    task.add_argument("--distance", type=float, help="reach task: base x at the end >= M metres (default 8)")
    task.add_argument("--cycle", action="store_true", help="a periodic gait cycle that loops seamlessly")
    p.add_argument("--speed", type=float, help="cycle: average forward speed, m/s (default 1)")
    p.add_argument("--period", type=float, help="cycle: fixed period in s (default: free within the h band)")
    sym = p.add_mutually_exclusive_group()
    sym.add_argument("--symmetric", dest="symmetric", action="store_true", default=None,
                     help="cycle: the second half period is the first mirrored, left and right swapped (walks, trots, "
                          "paces: no leg limps); needs a body that is its own mirror image and an even --nodes "
                          "(default: the character's [planning] symmetric, else on for a straight cycle of a body "
                          "that is its own mirror image)")
    sym.add_argument("--no-symmetric", dest="symmetric", action="store_false", help="cycle: no mirror rule")
    p.add_argument("--nodes", type=int, help="number of intervals N (default 150 for reach, 40 for cycle)")
    p.add_argument("--hm", type=float, help="master time step, s (default: the character file's, else 0.02 for "
                   "a body whose base stands 0.4 m or more above its feet, less for a smaller one, as the square "
                   "root of its size)")
    p.add_argument("--mu", type=float, help="friction coefficient (default from the character, 5)")
    p.add_argument("--plane", choices=["sagittal", "3d"], help="sagittal-plane restriction or full 3d")
    p.add_argument("--height-band", type=float,
                   help="base height kept within +- this of the initial pose, m (default: the character file's, else "
                        "0.4 for a body whose base stands 0.8 m or more above its feet, half that height for a smaller one)")
    p.add_argument("--friction-directions", type=int, help="directions of the polyhedral cone in 3d (default 10)")
    p.add_argument("--pitch-band", type=float, default=0.5,
                   help="base pitch (and roll in 3d) kept within +- this of the start, rad (default 0.5)")
    p.add_argument("--guess", choices=["gait", "still"], default="gait",
                   help="initial guess: legs swinging in alternation (default) or the pose held still")
    p.add_argument("--seed-stride", type=float, metavar="F",
                   help="the gait seed's stride frequency, F sqrt(g / L) (default 0.3; a reach's later tries of --tries "
                   "take 0.22, then 0.4; report.json replay_tries says which seed a plan came from)")
    p.add_argument("--seed-amplitude", type=float, metavar="A",
                   help="the gait seed's leg swing, A x its default of 0.35 rad at the hip and 0.25 below (default 1; "
                   "a cycle's later tries of --tries take 0.7, then 1.4)")
    p.add_argument("--integrator", choices=list(TRANSCRIPTIONS), default=None,
                   help="transcription of each step: radau3 (default: Radau IIA collocation, order 5), radau2, "
                   "gauss2, hermite_simpson, midpoint, backward (Euler), trapezoidal, forward (the method's paper)")
    p.add_argument("--solver", choices=["ipopt", "fatrop"], default="ipopt",
                   help="the fine stage's solver: ipopt (default) or fatrop (stage-wise Riccati interior point, "
                   "collocation transcriptions and reach tasks only, and without the loading-rate limit; experimental: it "
                   "does not converge on these problems yet)")
    p.add_argument("--max-grf", type=float, metavar="BW",
                   help="peak normal force of any one contact, in body weights (default from the character, else 3 "
                        "on one or two limbs and 5 shared by more: 1.25 for a quadruped; 3 with --servos)")
    p.add_argument("--max-froude", type=float, metavar="F",
                   help="reach: mean speed at most sqrt(F g L), L the body's length scale (base height above its "
                        "lowest contact; default from the character, 0.4); without --nodes the horizon grows to fit "
                        "(0 = no limit: the method's task, 8 m in at most 150 nodes)")
    p.add_argument("--max-loading-rate", type=float, metavar="BW_PER_S",
                   help="how fast any contact's normal force may change, in body weights per second (default "
                        "from the character, 60: a 3 body-weight stance loads over a few 20 ms steps; no limit with --servos "
                        "or --solver fatrop; 0 = no limit)")
    p.add_argument("--effort-fraction", type=float, default=PlanSettings.effort_fraction, metavar="F",
                   help="plan within this share of each joint's effort limit, leaving the rest to the "
                        f"feedback law (default {PlanSettings.effort_fraction})")
    p.add_argument("--smooth", type=float, default=0.0, metavar="W",
                   help="penalise torque changes between steps with weight W (e.g. 0.1): less chatter, "
                        "lower cost of transport, about 1.3x solve time")
    energy = p.add_mutually_exclusive_group()
    energy.add_argument("--energy", dest="energy", action="store_true", default=None,
                        help="second stage: minimise sum tau^2 h at the stage-1 eps (the default, unless the "
                             "character's [planning] has energy = false)")
    energy.add_argument("--no-energy", dest="energy", action="store_false", help="no energy stage")
    rules = p.add_mutually_exclusive_group()
    rules.add_argument("--no-slide", dest="slide", action="store_false",
                       help="loaded feet must not slide (the default, except with --servos)")
    rules.add_argument("--slide", dest="slide", action="store_true",
                       help="loaded feet may slide on the friction cone, as Coulomb allows (the first round's rule, "
                            "and the default with --servos, where the servo_quad walked through its servos only so; "
                            "the first round's sprints carried force on sliding feet that MuJoCo does not reproduce)")
    land = p.add_mutually_exclusive_group()
    land.add_argument("--land-first", dest="contact_at_start", action="store_true",
                      help="a step's force needs its foot on the ground at both of its nodes: a foot lands, then "
                           "loads (the default, except with --servos)")
    land.add_argument("--no-land-first", dest="contact_at_start", action="store_false",
                      help="a step may carry force while its foot is still falling in (the first round's rule, and "
                           "the default with --servos)")
    stand = p.add_mutually_exclusive_group()
    stand.add_argument("--standing-start", dest="standing_start", action="store_true",
                       help="reach: the first step's feet carry at least the body weight (the plan starts standing)")
    stand.add_argument("--no-standing-start", dest="standing_start", action="store_false",
                       help="reach: the plan may start with its feet unloaded, falling from the pose")
    end = p.add_mutually_exclusive_group()
    end.add_argument("--landed-end", dest="landed_end", action="store_true",
                     help="reach: the last step's feet carry at least the body weight and the body is not falling at "
                          "the end (it ends on its feet, not in a leap to the finish)")
    end.add_argument("--no-landed-end", dest="landed_end", action="store_false",
                     help="reach: the plan may end in the air")
    p.add_argument("--no-sagittal-seed", dest="sagittal_seed", action="store_false",
                   help="3d: start from the gait seed, not from the plan in the sagittal plane (the default for "
                        "a reach or cycle without --heading, --to or --turn-rate)")
    p.add_argument("--friction-needs-contact", action="store_true",
                   help="the relaxed complementarity bounds height x (normal + friction force), not height x normal "
                        "force: a foot eps/F above the ground cannot lean on mu times its load sideways")
    p.add_argument("--load-share", type=float, metavar="S",
                   help="every contact carries, averaged over the plan (a cycle's period), at least S of an equal split of "
                        f"the body weight (0 to 1; default: the character's [planning] load_share, else "
                        f"{PlanSettings.load_share:g}; 0: no rule)")
    p.add_argument("--edge-clearance", action="store_true",
                   help="on stairs: points along every limb clear the stair edges by a quarter rise and feet stand on "
                        "treads, not on edges (planned on from the plan without it; slower, and not yet a "
                        "replay that verifies: README, terrain)")
    p.add_argument("--swing-clearance", type=float, metavar="A",
                   help="feet that travel along the ground over a step lift off and touch down at least at slope A "
                        "(the step's two heights above the terrain sum to A x its tangential travel; default: the "
                        "character's [planning] swing_clearance, else 0: no rule)")
    p.set_defaults(slide=None, contact_at_start=None, standing_start=None, landed_end=None)     # None: the default rules (contact_rules)
    p.add_argument("--coarse", type=int, default=3, help="coarse-to-fine factor (1 = solve at full size at once)")
    p.add_argument("--warm-start", type=Path, help="an earlier trajectory.npz (any node count) to start from")
    p.add_argument("--tol", type=float, default=1e-4, help="IPOPT tol (constraint violation is held to 1e-7)")
    p.add_argument("--max-iter", type=int, default=3000)
    p.add_argument("--max-time", type=float, help="stop after this many seconds, saving the iterate")
    p.add_argument("--servos", type=Path, help="servos.toml: plan within those servos' torque (80%% of stall), "
                   "speed (90%% of no-load) and torque-speed line, with their gear armature in the dynamics, "
                   "so that `play` can run the plan on them")
    p.add_argument("--supply", type=float, metavar="V", help="with --servos: the servos' supply voltage "
                   "(default: servos.toml's supply_v, else each model's rated voltage, 12 V for the XM430); scales stall "
                   "torque and speed")
    p.add_argument("--terrain", metavar="SPEC",
                   help="the ground: flat, slope:ANGLE_DEG[,X0], stairs:RISE,RUN,X0[,STEPS] or "
                        "heightmap:FILE.csv|png,M_PER_CELL[,SCALE[,X0[,Y0]]] (default: the character's, flat)")
    p.add_argument("--heading", type=float, metavar="DEG", help="3d reach: the final yaw, degrees (default free; "
                   "taken within +-180, the shorter turn)")
    p.add_argument("--to", metavar="X,Y", help="3d reach: end with the base over the point (X, Y) m instead of "
                                                "x >= --distance (final heading free unless --heading)")
    p.add_argument("--turn-rate", type=float, metavar="DEG_PER_S",
                   help="3d cycle: a turning gait; the loop ends rotated by this rate x the period and moved along the arc")
    p.add_argument("--tries", type=int, metavar="N",
                   help="replay each converged plan in MuJoCo under its feedback law, as `gaitforge verify` does, and "
                   "while it does not verify (or the plan does not converge) plan again from another gait seed, up to "
                   f"N plans in all; the first that verifies is kept, else the best (default {DEFAULT_TRIES} with the "
                   "sim extra installed, from the gait seed; 1: plan once, no replay)")
    p.add_argument("--out", type=Path, help="output folder (default runs/CHARACTER)")
    p.add_argument("--verbose", action="store_true", help="show IPOPT's own log")
    p.add_argument("--quiet", action="store_true", help="no progress lines")
    p.set_defaults(func=run)


def settings_from_args(m, args) -> PlanSettings:
    d = m.planning
    cycle = bool(args.cycle)
    nodes = args.nodes if args.nodes is not None else (40 if cycle else d.nodes)
    goal = _goal(getattr(args, "to", None))
    distance = args.distance if args.distance is not None else d.distance
    if goal is not None:
        if args.distance is not None:
            raise PlannerInputError("--to X,Y and --distance: give one goal, not both")
        distance = math.hypot(*goal)
        if distance == 0:
            raise PlannerInputError(f"--to {goal[0]:g},{goal[1]:g}: the goal is the start point; to turn on the "
                                    "spot give --heading DEG alone")
    heading = getattr(args, "heading", None)
    if heading is not None and math.isfinite(heading):
        wrapped = -((-heading + 180.0) % 360.0 - 180.0)      # a final yaw is an angle: (-180, 180]
        if wrapped != heading and abs(heading) != 180.0 and not getattr(args, "quiet", False):
            print(f"  --heading {heading:g}: a final yaw of {wrapped:g} degrees (the shorter turn)", file=sys.stderr)
        heading = wrapped
    turn = getattr(args, "turn_rate", None)
    mode = args.plane or d.plane
    terrain = terrain_of(m, getattr(args, "terrain", None))
    hm = args.hm if args.hm is not None else d.hm if d.hm is not None else body_step(m, mode, terrain)
    s = PlanSettings(
        task="cycle" if cycle else "reach",
        heading=math.radians(heading) if heading is not None else None, goal=goal,
        turn_rate=math.radians(turn) if turn is not None else 0.0,
        distance=distance,
        speed=args.speed if args.speed is not None else d.speed,
        period=args.period, nodes=nodes, hm=hm,
        mu=args.mu if args.mu is not None else d.mu,
        friction_directions=args.friction_directions if args.friction_directions is not None else d.friction_directions,
        mode=mode,
        height_band=args.height_band if args.height_band is not None else d.height_band if d.height_band is not None
        else body_band(m, mode, terrain),
        smooth_weight=args.smooth, pitch_limit=args.pitch_band, guess=args.guess,
        seed_stride=args.seed_stride if getattr(args, "seed_stride", None) is not None else PlanSettings.seed_stride,
        seed_amplitude=(args.seed_amplitude if getattr(args, "seed_amplitude", None) is not None
                        else PlanSettings.seed_amplitude),
        integrator=args.integrator or PlanSettings.integrator, solver=args.solver,
        max_grf=args.max_grf if args.max_grf is not None else d.max_grf if d.max_grf is not None
        else servo_or_body_grf(m, args),
        max_froude=_froude(args.max_froude if getattr(args, "max_froude", None) is not None else d.max_froude),
        load_share=args.load_share if args.load_share is not None else d.load_share,
        friction_needs_contact=getattr(args, "friction_needs_contact", PlanSettings.friction_needs_contact),
        sagittal_seed=getattr(args, "sagittal_seed", PlanSettings.sagittal_seed),
        edge_clearance=getattr(args, "edge_clearance", PlanSettings.edge_clearance),
        swing_clearance=args.swing_clearance if getattr(args, "swing_clearance", None) is not None
        else d.swing_clearance,
        **contact_rules(args, d),
        effort_fraction=args.effort_fraction, energy_stage=args.energy if args.energy is not None else d.energy,
        coarse_factor=args.coarse, tol=args.tol,
        max_iter=args.max_iter, max_time=args.max_time, verbose=args.verbose,
        terrain=terrain, symmetric=_symmetric(args, m, cycle, nodes, mode))
    try:
        return s.validate()
    except PlannerInputError as e:
        raise _from_file(e, m, args) from None


# PlanSettings fields a character file's [planning] can set under the same name as the option that
# overrides it (the plane is the field mode)
_FILE_KEYS = {f: f for f in ("distance", "speed", "nodes", "hm", "mu", "friction_directions", "height_band",
                             "max_grf", "max_froude", "load_share", "swing_clearance", "max_loading_rate",
                             "symmetric")} | {"mode": "plane"}


def _from_file(e: PlannerInputError, m, args) -> PlannerInputError:
    """``e`` reworded to name the character file's key when the bad value came from the file (the user
    gave no option for it), not an option the user never typed."""
    key = _FILE_KEYS.get(e.field or "")
    if key is None or getattr(args, key, None) is not None or e.why is None or not str(m.source).endswith(".toml"):
        return e
    where = m.source
    return PlannerInputError(f"{where}: [planning] {key}: {e.why} (or override it with --{key.replace('_', '-')})",
                             field=e.field, why=e.why)


def servo_or_body_grf(m, args) -> float:
    """The per-contact force cap when neither the command line nor the character file gives one: the
    body's (``body_grf``: 3 body weights on one or two limbs, else 5 shared by them), or with --servos the 3 body
    weights its servo walk was measured with (``make demo``; bench/NOTES.md, seventeenth session)."""
    return METHOD_GRF if getattr(args, "servos", None) is not None else body_grf(m)


MAX_AUTO_NODES = 2000   # the most nodes the speed limit may add unasked (a 40 s horizon at 20 ms)


def fit_speed_limit(m, s: PlanSettings, args) -> PlanSettings:
    """The reach's horizon and its speed limit, as ``speed_limit_fit`` fits them to the command line's
    --nodes and --max-froude; what it changed is said on stderr (not with --quiet)."""
    s, said = speed_limit_fit(m, s, nodes_given=args.nodes is not None,
                              froude_given=getattr(args, "max_froude", None) is not None)
    if said and not getattr(args, "quiet", False):
        print(f"  {said}", file=sys.stderr)
    return s


PLAN_WAY_OUT = "plan a shorter distance, or give --nodes, or --max-froude 0 for no speed limit"


def speed_limit_fit(m, s: PlanSettings, *, nodes_given: bool, froude_given: bool,
                    way_out: str = PLAN_WAY_OUT) -> tuple[PlanSettings, str | None]:
    """The reach's horizon and its speed limit, and a sentence saying what changed (None if nothing):
    without given nodes, the nodes grow until the limit's shortest horizon fits (ImpossibleTaskError past
    MAX_AUTO_NODES); with nodes too few for the character's default limit, the limit is dropped; with
    nodes too few for a given limit, the settings stay (the planner's precheck says what the limit needs).
    ``way_out``: what the refusal tells the user to do. Pure: ``gaitforge plan`` and a sweep's base settings fit the same way."""
    need = reach_nodes(m, s)
    if need <= s.nodes:
        return s, None
    if nodes_given:
        if froude_given:
            return s, None
        return s.with_(max_froude=None).validate(), (
            f"{s.nodes} nodes are too few for {s.distance:g} m within the default speed limit (Froude "
            f"{s.max_froude:g}, {need} nodes): planned without it")
    if need > MAX_AUTO_NODES:
        raise ImpossibleTaskError(f"--distance {s.distance:g} m within Froude {s.max_froude:g} needs {need} nodes of "
                                  f"{s.hm:g} s (at most {MAX_AUTO_NODES} are planned unasked): {way_out}")
    return s.with_(nodes=need).validate(), (
        f"{s.nodes} -> {need} nodes: {s.distance:g} m within Froude {s.max_froude:g} takes longer than "
        f"{s.nodes} nodes of {s.hm:g} s")


def _symmetric(args, m, cycle: bool, nodes: int, mode: str) -> bool:
    """--symmetric as given (a reach refuses it); else for a cycle the character file's [planning]
    symmetric; else on for a straight cycle (no --turn-rate) of an even number of steps by a body that is
    its own mirror image (``urdf_io.symmetry``): the four characters' cycles converged in 0.34-0.78 of the
    iterations with even loads and all passed `verify --perturb` (bench/NOTES.md, twenty-fourth session)."""
    given = getattr(args, "symmetric", None)
    if given is not None:
        return bool(given)
    if not cycle:
        return False
    if getattr(args, "turn_rate", None) not in (None, 0.0) or nodes % 2:
        return False                # the file's or the default mirror yields to a turn or an odd --nodes
    if m.planning.symmetric is not None:
        return m.planning.symmetric
    return can_mirror(m, mode)


def replay_tries(args, s: PlanSettings, warm) -> int:
    """How many plans ``plan`` may make to find one that verifies (``--tries``): by default
    ``DEFAULT_TRIES`` when the plan starts from the gait seed and MuJoCo is installed, else 1."""
    n = getattr(args, "tries", None)
    from_seed = warm is None and s.guess == "gait"
    start = "from --warm-start" if warm is not None else "from the pose held still (--guess still)"
    seeded = [f"--{k}" for k in ("seed-stride", "seed-amplitude") if getattr(args, k.replace("-", "_"), None) is not None]
    if seeded and not from_seed:
        raise PlannerInputError(f"{' and '.join(seeded)}: the gait seed is not used by a plan that starts {start}")
    if n is None:
        return DEFAULT_TRIES if from_seed and can_check() else 1
    if not 1 <= n <= MAX_TRIES:
        raise PlannerInputError(f"--tries {n}: must be a whole number from 1 to {MAX_TRIES}")
    if n > 1 and not from_seed:
        raise PlannerInputError(f"--tries {n}: another try starts from another gait seed, and this plan starts "
                                f"{start}: use --tries 1")
    if n > 1 and not can_check():
        raise PlannerInputError(f"--tries {n}: replaying a plan needs MuJoCo (pip install 'gaitforge[sim]'); "
                                "use --tries 1")
    return n


def replay_tried(report: dict) -> dict | None:
    """The kept try's record of report.json ``replay_tries``, or None (planned once, not replayed)."""
    tries = report.get("replay_tries")
    return tries[report.get("replay_kept", 0)] if tries else None


def _travel(traj, s: PlanSettings) -> float:
    """The distance a plan covered, m: forward (x), or in the plane for a goal point (--to)."""
    d = traj.base_pos[-1, :2] - traj.base_pos[0, :2]
    return float(math.hypot(*d)) if s.goal is not None else float(d[0])


def _froude(value: float | None) -> float | None:
    return None if value is None or value == 0 else value


def contact_rules(args, d) -> dict:
    """no_slide, contact_at_start and max_loading_rate from the command line, else the defaults: the
    settings' rules and the character's loading rate, except where measured otherwise. With --servos
    (a plan for position-controlled servos) the first round's rules: through its simulated servos the
    servo_quad walked 59-100% of its planned distance under them and 0.3-16% under the new ones (40, 36
    and 44 nodes; both plans replay under their own law in MuJoCo; bench/NOTES.md, seventh session).
    FATROP cannot hold the loading-rate rows (they tie neighbouring steps' forces). A loading rate of 0
    (command line or character file) is no limit; with --servos or fatrop a character file's rate is
    not used either (give --max-loading-rate)."""
    servo = getattr(args, "servos", None) is not None
    return {"no_slide": (not args.slide) if args.slide is not None else (not servo and PlanSettings.no_slide),
            "contact_at_start": args.contact_at_start if args.contact_at_start is not None
            else (not servo and PlanSettings.contact_at_start),
            # FATROP cannot hold the reach's end rows: off with it unless asked for
            "standing_start": _given_or(args.standing_start, PlanSettings.standing_start and args.solver != "fatrop"),
            "landed_end": _given_or(args.landed_end, PlanSettings.landed_end and args.solver != "fatrop"),
            "max_loading_rate": loading_rate(args.max_loading_rate, None if servo else d.max_loading_rate,
                                             args.solver)}


def _given_or(given, default):
    """The command line's value of a rule, or ``default`` where it was not given (None)."""
    return default if given is None else given


def loading_rate(given: float | None, default: float | None, solver: str) -> float | None:
    """The loading-rate limit a plan takes (PlanSettings.max_loading_rate, bw/s or None): ``given`` (the
    command line's or a sweep spec's) if set, else ``default`` (the character's), none with FATROP,
    which cannot hold its rows; 0 from a user or a character file is no limit."""
    rate = given if given is not None else (None if solver == "fatrop" else default)
    return None if rate == 0 else rate


def _goal(text: str | None) -> tuple[float, float] | None:
    """``--to X,Y`` as (x, y) m."""
    if text is None:
        return None
    try:
        x, y = (float(v) for v in text.split(","))
    except ValueError:
        raise PlannerInputError(f"--to {text!r}: expected X,Y in metres, e.g. --to 2,1") from None
    if not (math.isfinite(x) and math.isfinite(y)):
        raise PlannerInputError(f"--to {text!r}: X and Y must be finite")
    return x, y


def terrain_of(m, spec: str | None):
    """The plan's Terrain: ``--terrain SPEC`` if given, else the character file's [planning] terrain."""
    from planner.terrain import FLAT, parse_terrain, terrain_from_mapping

    if spec is not None:
        return parse_terrain(spec)
    if m.planning.terrain:
        try:
            return terrain_from_mapping(dict(m.planning.terrain))
        except TerrainError as e:
            raise TerrainError(f"{m.source}: planning.terrain: {e}") from None
    return FLAT


TORQUE_DERATE = 0.8    # plan at most this fraction of a servo's stall torque
SPEED_DERATE = 0.9     # and of its no-load speed (resampling between nodes needs headroom)


def apply_servo_limits(m, servo_map, supply_voltage_v: float | None = None):
    """The Morphology with each servo-driven joint's effort, velocity and (position modes) angle range
    capped by its servo: 80% of stall torque, 90% of no-load speed (both at the supply voltage), the
    angles its 0..4095 pulses reach through offset_deg and direction, and limits_rad; and the servo's
    gear armature on the joint (hw_export.actuator). A prismatic joint cannot take a rotary servo."""
    from dataclasses import replace

    from hw_export.actuator import ActuatorParams

    by_joint = {s.joint: s for s in servo_map.servos}
    unknown = sorted(set(by_joint) - set(m.joint_names))
    if unknown:
        raise PlannerInputError(f"{servo_map.source}: servos for joints that {m.name} does not have: {', '.join(unknown)}")
    from hw_export.units import ticks_to_rad

    joints = []
    q0 = dict(zip(m.joint_names, m.q0_joints()))
    for j in m.joints:
        s = by_joint.get(j.name)
        if s is not None:
            if j.type == "prismatic":
                raise PlannerInputError(f"{servo_map.source}: servos.{j.name}: {j.name} is a prismatic (sliding) "
                                        f"joint; a {s.model.name} is a rotary servo and cannot drive it")
            lo, hi = j.lower, j.upper
            if servo_map.mode == "position":   # the servo's 0..4095 pulses, through offset and direction
                a, b = sorted((ticks_to_rad(s.model.position_min, s.offset_deg, s.direction),
                               ticks_to_rad(s.model.position_max, s.offset_deg, s.direction)))
                lo, hi = max(lo, a), min(hi, b)
            if s.limits_rad is not None:
                lo, hi = max(lo, s.limits_rad[0]), min(hi, s.limits_rad[1])
            if not lo < hi:
                raise PlannerInputError(f"{servo_map.source}: servos.{j.name}: the servo's range and the joint's "
                                        f"limits [{j.lower:g}, {j.upper:g}] rad do not overlap (check offset_deg)")
            if not lo <= q0[j.name] <= hi:
                raise PlannerInputError(f"{servo_map.source}: servos.{j.name}: the start angle {q0[j.name]:+.3f} rad is "
                                        f"outside what the servo reaches, [{lo:+.3f}, {hi:+.3f}] rad (check offset_deg)")
            a = ActuatorParams.for_model(s.model, supply_voltage_v)
            # a servo drives the joint: one the model file left passive (no actuator) is driven by it
            j = replace(j, effort=TORQUE_DERATE * a.stall_at_supply_nm if j.passive else
                        min(j.effort, TORQUE_DERATE * a.stall_at_supply_nm), passive=False,
                        velocity=min(j.velocity, SPEED_DERATE * a.no_load_at_supply_rad_s), lower=lo, upper=hi,
                        armature=a.armature)
        joints.append(j)
    return replace(m, joints=tuple(joints))


def unmapped_joints_note(m, servo_map, mode: str) -> str | None:
    """A sentence naming the joints of the schedule (every joint: in the plane, the held ones too) that the
    servo map neither drives nor ignores: those it moves are planned at the model's torque limit, and
    `gaitforge play` refuses a schedule with any of them; None if none."""
    from planner.dynamics import layout

    mapped = {s.joint for s in servo_map.servos} | set(servo_map.ignore)
    moving = set(layout(m, mode).joint_names)
    free = [j for j in m.joints if j.name not in mapped]
    if not free:
        return None
    what = ", ".join(f"{j.name} (passive)" if j.passive else f"{j.name} ({j.effort:g} N m)" if j.name in moving
                     else f"{j.name} (held)" for j in free)
    passive = any(j.passive for j in free)
    return (f"{servo_map.source}: no servo for {what}: planned at the model's torque limit"
            f"{' (a passive one with none)' if passive else ''}; `gaitforge play` "
            "refuses a joint neither mapped nor in the map's 'ignore'")


def servo_torque_speed(servo_map) -> tuple[tuple[str, float], ...]:
    """(joint, slope N m s/rad) of each servo's torque-speed line (stall torque / no-load speed), for
    PlanSettings.torque_speed: the plan keeps |tau + slope qd| within its torque box."""
    from hw_export.actuator import ActuatorParams

    return tuple((s.joint, ActuatorParams.for_model(s.model).back_emf_nms) for s in servo_map.servos)


def spring_note(m, s) -> str | None:
    """A sentence naming the joint springs too quick for the plan's step (``fast_springs``), with the step
    they need; None when there are none."""
    if not any(j.stiffness for j in m.joints):
        return None
    from planner.dynamics import get_dynamics
    from planner.nlp import initial_pose
    from planner.step_accuracy import fast_springs

    dyn = get_dynamics(m, s.mode)
    fast = fast_springs(dyn, {j.name: j.stiffness for j in m.joints}, initial_pose(m, dyn, s.terrain), s.hm)
    if not fast:
        return None
    need = 1.0 / max(w for _, w in fast)
    what = ", ".join(f"{n} ({w / (2 * math.pi):.3g} Hz)" for n, w in fast[:4]) + (" ..." if len(fast) > 4 else "")
    return (f"joint springs swing faster than a {s.hm * 1e3:g} ms step follows: {what}; the plan's steps will "
            f"miss continuous time there: a step of at most {need * 1e3:.2g} ms (--hm) follows them")


def model_notes(m, servo_map=None) -> list[str]:
    """The model's warnings, those on limits that read as placeholders first (a plan takes them at their
    word); with ``servo_map``, without the note on placeholder efforts: the servos cap the joints they
    drive, and ``unmapped_joints_note`` names the others with their efforts."""
    from urdf_io.build import PLACEHOLDER_EFFORT_NOTE, PLACEHOLDER_NOTE

    notes = [w for w in m.warnings if servo_map is None or PLACEHOLDER_EFFORT_NOTE not in w]
    return sorted(notes, key=lambda w: PLACEHOLDER_NOTE not in w)     # stable: the rest in their order


def print_model_notes(m, limit: int = 5, servo_map=None) -> None:
    """The model's notes (``model_notes``: which character file, guessed contacts, tolerated URDF
    quirks, placeholder limits), at most ``limit`` of them, on stderr: a plan says what it was made from."""
    notes = model_notes(m, servo_map)
    for w in notes[:limit]:
        print(f"  {m.name}: {w}", file=sys.stderr)
    if len(notes) > limit:
        print(f"  {m.name}: {len(notes) - limit} more notes on the model: gaitforge info", file=sys.stderr)


def run(args) -> int:
    from planner.ipopt import StopOnSignal

    # Ctrl-C and SIGTERM set the event from here on, instead of raising: a KeyboardInterrupt raised while
    # the model loads or the speed limit is fitted (CasADi at work) can be swallowed there, and the plan
    # ran on (1 run in 10 of `plan canine` signalled 0.6 s in, on a loaded machine); the event stops the
    # plan at its first iterate, which is saved, marked interrupted
    with StopOnSignal() as stop:
        return _run(args, stop)


def _run(args, stop) -> int:
    m = load_character(args.character)
    smap = None
    if args.supply is not None:
        if args.servos is None:
            raise PlannerInputError("--supply needs --servos (the servos it powers)")
        if not (math.isfinite(args.supply) and 0 < args.supply <= 30):
            raise PlannerInputError(f"--supply {args.supply!r}: must be a voltage in (0, 30] V")
    if args.servos is not None:
        from gaitforge.servo_maps import load_servo_map

        smap = load_servo_map(args.servos)
    if not args.quiet:
        print_model_notes(m, servo_map=smap)
    if smap is not None:
        if args.supply is not None:
            from hw_export.servomap import supply_out_of_range

            why = supply_out_of_range(smap.servos, args.supply)
            if why:
                raise PlannerInputError(f"--supply {why}")
        m = apply_servo_limits(m, smap, args.supply if args.supply is not None else smap.supply_v)
    s = settings_from_args(m, args)
    if smap is not None and not args.quiet:
        note = unmapped_joints_note(m, smap, s.mode)
        if note:
            print(f"  {note}", file=sys.stderr)
    own_step = args.hm is None and m.planning.hm is None     # the step is ours: for the body's size, refined if too coarse
    if own_step and not args.quiet and s.hm < METHOD_STEP:
        print(f"  step {s.hm * 1e3:g} ms for a body this size (20 ms from a 0.4 m length scale up; --hm, or hm in "
              "the character file's [planning], to choose)", file=sys.stderr)
    if args.height_band is None and m.planning.height_band is None and not args.quiet and s.height_band < METHOD_BAND:
        print(f"  base height within +-{s.height_band:.3g} m of the start for a body this size (0.4 m from a base "
              "0.8 m above its feet up; --height-band, or height_band in the character file's [planning], to choose)",
              file=sys.stderr)
    s = fit_speed_limit(m, s, args)
    if s.edge_clearance and not s.terrain.has_edges and not args.quiet:
        print(f"  --edge-clearance: {s.terrain.describe()} has no stair edges to clear; it changes nothing",
              file=sys.stderr)
    if s.symmetric and not args.quiet:
        print("  mirror-symmetric cycle: the second half period is the first with left and right swapped"
              + (" (--no-symmetric for a free one)" if getattr(args, "symmetric", None) is None else ""), file=sys.stderr)
    elif (s.task == "cycle" and s.nodes % 2 and getattr(args, "symmetric", None) is None and not args.quiet
          and not s.turn_rate and can_mirror(m, s.mode)):
        print(f"  free cycle: {s.nodes} steps are odd, and a mirror-symmetric one needs an even number (--nodes "
              f"{s.nodes + 1})", file=sys.stderr)
    if not args.quiet:
        note = spring_note(m, s)
        if note:
            print(f"  {note}", file=sys.stderr)
    if smap is not None:
        s = s.with_(torque_speed=servo_torque_speed(smap)).validate()
    out = args.out or Path("runs") / m.name
    warm = Trajectory.load(args.warm_start) if args.warm_start else None
    planner = plan_to_step_target if own_step else plan
    if s.symmetric and getattr(args, "symmetric", None) is None and m.planning.symmetric is None:
        # the mirror is our default, not the user's: a mirrored cycle that stalls gets the free one too
        def once(m, s, out, **kw):
            return plan_free_if_mirror_fails(m, s, out, planner=planner, warm_start=warm, **kw)
    else:
        def once(m, s, out, **kw):
            return planner(m, s, out, warm_start=warm, **kw)
    tries = replay_tries(args, s, warm)
    if tries > 1:
        r = plan_until_it_replays(m, s, out, planner=once, tries=tries, quiet=args.quiet, stop=stop,
                                  log=lambda msg: None if args.quiet else print(msg, file=sys.stderr, flush=True))
    else:
        r = once(m, s, out, quiet=args.quiet, stop=stop)
    rep = r.report
    res = rep["residuals"]
    verdict = "interrupted" if r.interrupted else ("converged" if r.converged else "NOT converged")
    print(f"{m.name}: {verdict} (solver: {rep['status']}); {rep['iterations']} iterations in {rep['wall_s']['total']:.1f} s; "
          f"distance {_travel(r.trajectory, s):.2f} m in {rep['duration_s']:.2f} s"
          + (f" (Froude {rep['froude']:.2f})" if s.task == "reach" and rep.get("froude") is not None else "")
          + f"; eps {rep['eps']:.2e}; "
          f"cost of transport {rep['cost_of_transport']:.3f}")
    tried = rep.get("mirror_tried")
    if tried:
        print(f"  a free cycle: the mirror-symmetric one did not converge ({tried['status']}; "
              f"{tried['iterations']} iterations, {tried['wall_s']:.1f} s)")
    if not s.terrain.is_flat:
        print(f"  terrain: {s.terrain.describe()} (contact heights and friction cones measured to its surface)")
    if s.heading is not None or s.goal is not None or s.turn_rate:
        yaw = r.trajectory.q[-1, list(r.trajectory.q_names).index("base_yaw")]
        print(f"  ends at x {r.trajectory.base_pos[-1, 0]:+.3f} m, y {r.trajectory.base_pos[-1, 1]:+.3f} m, "
              f"yaw {math.degrees(yaw):+.1f} deg")
    print("  residuals: " + ", ".join(f"{k} {v:.2e}{'' if rep['within_tolerance'].get(k, True) else ' (OVER)'}"
                                      for k, v in res.items()))
    acc = rep.get("step_accuracy", {}).get("joint_error_rad")
    if acc:
        print(f"  each step against continuous time: joint error median {acc['median']:.1e}, 90% {acc['p90']:.1e}, "
              f"worst {acc['max']:.1e} rad ({'within' if rep['step_accuracy']['meets_target'] else 'OUTSIDE'} "
              "the 1e-3 / 1e-2 rad target)")
        first = rep.get("step_refined_from")
        if first:
            print(f"  planned again at a finer step: the first plan, {first['nodes']} nodes of {first['hm'] * 1e3:g} ms "
                  f"({first['iterations']} iterations, {first['wall_s']:.1f} s), missed the target at "
                  f"{first['joint_error_rad']['p90']:.1e} rad (90%)")
        finer = finer_step(acc["median"], acc["p90"], rep["settings"]["hm"], rep["settings"]["requested_nodes"])
        if finer is not None:
            print(f"  the step is too coarse for this body's motion: replan with --hm {finer[0]:g} --nodes {finer[1]} "
                  "(the same horizon; the error falls about as the step to the 4th power or faster)")
    fr = rep.get("froude")
    if s.task == "reach" and fr is not None and fr > REPLAYED_FROUDE:
        print(f"  fast for its size: Froude {fr:.2f} (mean speed^2 / g L); reaches from rest above about "
              f"{REPLAYED_FROUDE:g} have fallen in MuJoCo under their feedback law, most at 0.6 and below have "
              "replayed: a lower speed (a shorter --distance or more --nodes) gives a plan physics follows more surely")
    loads = rep.get("loads")
    if loads:
        print(f"  loads: peak normal force {loads['peak_normal_bw']:.2f} body weights, peak loading rate "
              f"{loads['peak_loading_rate_bw_per_s']:.0f} bw/s, all feet off the ground "
              f"{100 * loads['airborne_fraction']:.0f}% of the time; duty factor "
              + ", ".join(f"{n} {c['duty_factor']:.2f}" for n, c in loads["contacts"].items()))
        if s.task == "reach" and loads.get("end_flight_s", 0.0) > 0.0 and loads.get("end_base_vz", 0.0) < 0.0:
            print(f"  the reach ends mid-fall: no foot loaded for its last {loads['end_flight_s']:.2f} s, the base "
                  f"falling at {-loads['end_base_vz']:.2f} m/s at the end (--landed-end: it ends on its feet)")
    held = rep.get("held_joints")
    if held and held["joints"]:
        worst = max(held["joints"].items(), key=lambda kv: kv[1]["peak_abs_torque_Nm"])
        print(f"  held joints (out of the plane, full 3D inverse dynamics): largest {worst[0]} "
              f"{worst[1]['peak_abs_torque_Nm']:.3g} N m")
        if held["over_limit"]:
            print(f"{m.name}: WARNING: holding {', '.join(held['over_limit'])} still needs more torque than "
                  "its limit" + (" (its servo's, derated)" if args.servos else "") + "; see report.json held_joints",
                  file=sys.stderr)
    fb = rep.get("feedback")
    where = r.out_dir or out       # an interrupted re-plan writes beside the plan it leaves in place
    pm = (fb or {}).get("period_multiplier")
    print(f"  wrote {where / 'trajectory.npz'}, {where / 'report.json'}"
          + (f" and the feedback law {where / 'gains.npz'}" if fb else "")
          + (f" (an error left after a period is x {pm:.2f} of the last in the plan's model"
             + (": the law does not hold the loop" if pm >= 1 else "") + ")" if pm is not None else ""))
    kept = replay_tried(rep)
    if kept is not None:
        n = len(rep["replay_tries"])
        print(f"  replay in MuJoCo under its feedback law (as gaitforge verify): {TryOutcome.from_dict(kept).replay_text()}"
              + (f"; try {rep['replay_kept'] + 1} of {n} kept, from the gait seed with "
                 f"{describe_seed(kept['seed_stride'], kept['seed_amplitude'])}" if n > 1 else ""))
        if kept["verifies"] is False and r.converged:
            print(f"{m.name}: WARNING: the plan converged but does not verify in MuJoCo "
                  f"({', '.join(kept['failed']) or kept.get('error') or 'replay'}) after {n} "
                  f"{'try' if n == 1 else 'tries'}: see `gaitforge verify {where}`", file=sys.stderr)
    if r.interrupted:
        print(f"{m.name}: interrupted ({r.status}); the current iterate was saved, marked interrupted",
              file=sys.stderr)
        return exitcodes.INTERRUPTED
    if rep.get("replay_tries_interrupted"):
        print(f"{m.name}: interrupted during the replay-checked tries (after {len(rep['replay_tries'])}); the best "
              "plan so far is kept", file=sys.stderr)
        return exitcodes.INTERRUPTED
    if rep.get("free_cycle_interrupted"):
        print(f"{m.name}: interrupted while planning the free cycle; the mirror-symmetric plan (not converged) is "
              "kept", file=sys.stderr)
        return exitcodes.INTERRUPTED
    if rep.get("step_refinement_interrupted"):
        print(f"{m.name}: interrupted while planning again at a finer step; the first plan (converged, its steps "
              "over the accuracy target) is kept", file=sys.stderr)
        return exitcodes.INTERRUPTED
    if not r.converged:
        bad = [k for k, ok in rep["within_tolerance"].items() if not ok]
        why = f"residuals over tolerance: {', '.join(bad)}" if bad else f"IPOPT: {r.status}"
        if "Infeasible" in r.status:
            why += " (the task looks infeasible for this character: try a shorter distance, more nodes, " \
                   "or higher torque limits)"
        print(f"{m.name}: did NOT converge ({why}); arrays saved for inspection", file=sys.stderr)
        return exitcodes.NOT_CONVERGED
    return exitcodes.OK
