"""Regenerate the bundled characters of the method's paper as URDF + character files.

    .venv/bin/python characters/make_characters.py

Sizes and masses are plausible real-world ones (SI). Every joint is a pitch joint (axis +y), so the
sagittal mode moves them all. Sign convention: rotating a downward segment by +theta about +y swings
its end backwards (-x); a knee flexes positively (shank back), an elbow negatively (forearm forward).
Torque limits are sized so that 8 m in about 3 s is reachable: roughly 1-2 m g L at hips and knees.
"""
from __future__ import annotations

from pathlib import Path

from urdf_io.morphology import PlanningDefaults
from urdf_io.skeleton import Skeleton
from urdf_io.writer import write_character

HERE = Path(__file__).resolve().parent
G = 9.81


def finger_runner():
    """A two-fingered 'hand' that runs on its fingertips: 5 links, 2 contacts, 2.7 kg, legs 0.5 m."""
    sk = Skeleton("finger_runner").base("palm", mass=1.5, size=(0.20, 0.16, 0.05))
    tau = 14.0
    for side, y in (("left", 0.05), ("right", -0.05)):
        sk.segment(f"{side}_upper", "palm", f"{side}_hip", at=(0.0, y, -0.025), length=0.25, mass=0.3,
                   lower=-1.8, upper=1.8, effort=tau, velocity=30.0, damping=0.01)
        sk.segment(f"{side}_lower", f"{side}_upper", f"{side}_knee", length=0.25, mass=0.3, kind="knee",
                   lower=0.0, upper=2.6, effort=tau, velocity=30.0, damping=0.01, contact=f"{side}_tip")
    init = {"left_hip": -0.35, "left_knee": 0.7, "right_hip": -0.35, "right_knee": 0.7}
    # no energy stage: its 8 m reach passes verify --perturb without it, and the stage ended there in a
    # failed restoration after 772 iterations (bench/NOTES.md, nineteenth session)
    return sk.build(initial=init, planning=PlanningDefaults(height_band=0.4, hm=0.02, energy=False))


def _quadruped(name, *, body_m, body_size, leg_len, leg_m, neck, head_m, tail, tau_hip, tau_knee,
               vel=25.0):
    """Body + 4 two-segment legs + neck/head chain + tail. ``neck`` is a list of (length, mass)."""
    sk = Skeleton(name).base("body", mass=body_m, size=body_size)
    lx, ly, lz = body_size[0] / 2, body_size[1] / 2, -body_size[2] / 2
    (l1, l2), (m1, m2) = leg_len, leg_m
    for end, x, lower_kind in (("front", lx * 0.85, "elbow"), ("hind", -lx * 0.85, "knee")):
        for side, y in (("left", ly), ("right", -ly)):
            p = f"{end}_{side}"
            sk.segment(f"{p}_upper", "body", f"{p}_hip", at=(x, y, lz), length=l1, mass=m1,
                       lower=-1.6, upper=1.6, effort=tau_hip, velocity=vel)
            sk.segment(f"{p}_lower", f"{p}_upper", f"{p}_knee", length=l2, mass=m2, kind=lower_kind,
                       effort=tau_knee, velocity=vel, contact=f"{p}_foot")
    parent, at = "body", (lx, 0.0, body_size[2] * 0.3)
    for i, (L, M, tau) in enumerate(neck):
        nm = "head" if i == len(neck) - 1 else f"neck{i + 1}"
        sk.segment(nm, parent, f"{nm}_joint", at=at, length=L, mass=M, direction=(0.6, 0.0, 0.8),
                   lower=-1.0, upper=1.0, effort=tau, velocity=vel)
        parent, at = nm, None
    if tail:
        L, M, tau = tail
        sk.segment("tail", "body", "tail_joint", at=(-lx, 0.0, 0.0), length=L, mass=M, direction=(-0.8, 0.0, -0.6),
                   lower=-1.0, upper=1.0, effort=tau, velocity=vel)
    return sk


def _crouch(hip: float) -> dict[str, float]:
    """A quadruped's standing pose: elbows and knees bent by 2 x hip, feet under the hips."""
    init = {}
    for end, sign in (("front", 1.0), ("hind", -1.0)):
        for side in ("left", "right"):
            init[f"{end}_{side}_hip"], init[f"{end}_{side}_knee"] = sign * hip, -sign * 2 * hip
    return init


def canine():
    """A medium dog, 25 kg: body, head, tail, four 2-segment legs = 11 links, 4 contacts."""
    sk = _quadruped("canine", body_m=16.0, body_size=(0.60, 0.22, 0.20), leg_len=(0.25, 0.25), leg_m=(1.2, 0.5),
                    neck=[(0.30, 2.5, 30.0)], head_m=None, tail=(0.30, 0.3, 5.0), tau_hip=60.0, tau_knee=60.0)
    # the energy stage (the default) is what makes its 8 m reach pass with every mass 10% heavier: 99.1%,
    # where without it that replay fell at 4.9 s, its knees planned at the effort reserve (nineteenth session)
    return sk.build(initial=_crouch(0.3), planning=PlanningDefaults(height_band=0.4, hm=0.02))


def giraffe():
    """A young giraffe, 456 kg: body, 2 neck links, head, tail, four 2-segment legs = 13 links."""
    sk = _quadruped("giraffe", body_m=330.0, body_size=(1.40, 0.60, 0.70), leg_len=(0.80, 0.80),
                    leg_m=(14.0, 6.0), neck=[(0.70, 22.0, 2500.0), (0.70, 14.0, 1200.0), (0.45, 8.0, 300.0)],
                    head_m=None, tail=(0.70, 2.0, 60.0), tau_hip=3000.0, tau_knee=3000.0)
    # reaches within Froude 0.2, not the default 0.4: at 0.4 its 8 m does not converge, at 0.3 only in the
    # last-resort cap stage (bench/NOTES.md, twelfth session). No energy stage: with it the 8 m reach fell
    # at 2.1 s (49.5%), without it it passes verify --perturb (nineteenth session)
    return sk.build(initial=_crouch(0.2), planning=PlanningDefaults(height_band=0.4, hm=0.02, max_froude=0.2,
                                                                  energy=False))


def humanoid():
    """An adult human, 72 kg: pelvis, torso, head, 2x(upper arm, forearm), 2x(thigh, shank) = 11 links."""
    sk = Skeleton("humanoid").base("pelvis", mass=11.0, size=(0.20, 0.30, 0.15))
    sk.segment("torso", "pelvis", "waist", at=(0.0, 0.0, 0.07), length=0.50, mass=25.0, radius=0.14,
               direction=(0, 0, 1), lower=-0.6, upper=1.0, effort=250.0, velocity=15.0)
    sk.segment("head", "torso", "neck", length=0.25, mass=5.0, radius=0.09, direction=(0, 0, 1),
               lower=-0.6, upper=0.6, effort=40.0, velocity=15.0)
    for side, y in (("left", 0.20), ("right", -0.20)):
        sk.segment(f"{side}_upper_arm", "torso", f"{side}_shoulder", at=(0.0, y, 0.45), length=0.30, mass=2.0,
                   radius=0.045, lower=-2.5, upper=2.5, effort=60.0, velocity=15.0)
        sk.segment(f"{side}_forearm", f"{side}_upper_arm", f"{side}_elbow", length=0.28, mass=1.5, radius=0.04,
                   kind="elbow", effort=40.0, velocity=15.0)
    for side, y in (("left", 0.10), ("right", -0.10)):
        sk.segment(f"{side}_thigh", "pelvis", f"{side}_hip", at=(0.0, y, -0.07), length=0.45, mass=8.0,
                   radius=0.07, lower=-2.0, upper=1.0, effort=300.0, velocity=15.0)
        sk.segment(f"{side}_shank", f"{side}_thigh", f"{side}_knee", length=0.47, mass=4.0, radius=0.05,
                   kind="knee", effort=300.0, velocity=15.0, contact=f"{side}_foot")
    init = {"left_hip": -0.25, "left_knee": 0.45, "right_hip": -0.25, "right_knee": 0.45,
            "left_elbow": -0.6, "right_elbow": -0.6, "waist": 0.1}
    # no energy stage: with it the 8 m reach ran 86.4% of its distance (short of the 90% band), without
    # it it passes verify --perturb (bench/NOTES.md, nineteenth session)
    return sk.build(initial=init, planning=PlanningDefaults(height_band=0.4, hm=0.02, energy=False))


XM430_KG = 0.082           # ROBOTIS e-Manual: XM430-W350 mass
XM430_STALL_NM = 4.1       # at 12 V
XM430_NO_LOAD_RAD_S = 46.0 * 2.0 * 3.141592653589793 / 60.0


def servo_quad():
    """A small quadruped built from eight XM430-W350 servos (hip and knee pitch per leg), 1.52 kg.

    The body (0.24 x 0.14 x 0.06 m, 0.95 kg) carries the four hip servos (0.33 kg), frame plates and
    brackets (0.20 kg), a 3S LiPo of 2200 mAh (0.18 kg), controller and USB-serial adapter (0.08 kg),
    wiring and screws (0.16 kg). Each thigh (hip to knee 0.10 m, 0.107 kg) is a bracket pair with the
    knee servo at its lower end (centre of mass 0.07 m from the hip); each shank (0.11 m, 0.035 kg) a
    bracket and a rubber foot. Proportions of hobby Dynamixel quadrupeds (legs ~0.2 m, hips ~0.2 m
    apart). Joint limits are the servos' (4.1 N m stall, 46 rev/min at 12 V); ground friction 1.0
    (rubber on a hard floor)."""
    body = (0.24, 0.14, 0.06)
    sk = Skeleton("servo_quad").base("body", mass=0.95, size=body)
    lx, ly, lz = 0.10, body[1] / 2, -body[2] / 2
    for end, x, lower_kind in (("front", lx, "elbow"), ("hind", -lx, "knee")):
        for side, y in (("left", ly), ("right", -ly)):
            p = f"{end}_{side}"
            sk.segment(f"{p}_upper", "body", f"{p}_hip", at=(x, y, lz), length=0.10, mass=0.025 + XM430_KG,
                       radius=0.015, lower=-1.5, upper=1.5, effort=XM430_STALL_NM, velocity=XM430_NO_LOAD_RAD_S)
            sk.segment(f"{p}_lower", f"{p}_upper", f"{p}_knee", length=0.11, mass=0.035, radius=0.01,
                       kind=lower_kind, effort=XM430_STALL_NM, velocity=XM430_NO_LOAD_RAD_S, contact=f"{p}_foot")
    m = sk.build(initial=_crouch(0.5), planning=PlanningDefaults(plane="sagittal", height_band=0.08, mu=1.0,
                                                                   distance=1.0, speed=0.3, nodes=40, hm=0.02,
                                                                   # its walk through the servos was
                                                                   # measured without the energy stage
                                                                   energy=False))
    return _with_servo_at_end(m, [f"{e}_{s}_upper" for e in ("front", "hind") for s in ("left", "right")],
                              bracket_kg=0.025, length=0.10, servo_at=0.085)


XM430_SIZE = (0.0285, 0.034, 0.0465)    # m, x y z of the servo's case as it sits in the leg


def _with_servo_at_end(m, links, *, bracket_kg, length, servo_at):
    """The rod links ``links`` remade as a uniform bracket (``bracket_kg``, ``length`` m down the link)
    plus an XM430 case (``XM430_KG``, a box) centred ``servo_at`` m down: centre of mass and inertia of
    the two (parallel-axis theorem)."""
    from dataclasses import replace

    import numpy as np

    from urdf_io.morphology import as_mat3, as_vec3

    def at(mass, d, I):
        return I + mass * (np.dot(d, d) * np.eye(3) - np.outer(d, d))

    bodies = []
    for b in m.bodies:
        if b.name in links:
            r = 0.01
            rod = np.diag([bracket_kg * (3 * r * r + length ** 2) / 12] * 2 + [bracket_kg * r * r / 2])
            x, y, z = XM430_SIZE
            box = XM430_KG / 12 * np.diag([y * y + z * z, x * x + z * z, x * x + y * y])
            total = bracket_kg + XM430_KG
            com = np.array([0.0, 0.0, -(bracket_kg * length / 2 + XM430_KG * servo_at) / total])
            I = at(bracket_kg, np.array([0, 0, -length / 2]) - com, rod) + at(XM430_KG, np.array([0, 0, -servo_at]) - com, box)
            assert abs(b.mass - total) < 1e-12
            b = replace(b, com=as_vec3(com), inertia=as_mat3(I))
        bodies.append(b)
    return replace(m, bodies=tuple(bodies))


ALL = {"finger_runner": finger_runner, "canine": canine, "humanoid": humanoid, "giraffe": giraffe,
       "servo_quad": servo_quad}


def main() -> None:
    for name, make in ALL.items():
        m = make()
        path = write_character(m, HERE / name, name)
        print(f"wrote {path} ({len(m.bodies)} links, {len(m.contacts)} contacts, {m.total_mass:.1f} kg)")


if __name__ == "__main__":
    main()
