"""gaitforge export: glTF and BVH read back with independent readers (pygltflib, the ``bvh`` package)
and imported into real Blender (bpy, extra 'blender') with its default importer settings.

Plans: one small converged Finger Runner reach (0.3 m, 20 nodes) and cycle (0.8 m/s, 24 nodes), a
few seconds each with IPOPT, plus two synthetic plans that need no solve: a quadruped moving in 3d
(roll, yaw and abduction joints, so every Euler channel moves) and a hopper whose knee slides.
"""
from __future__ import annotations

import base64
import importlib.util
import json
import math
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from gaitforge import cli, exitcodes
from planner.dynamics import get_dynamics
from planner.trajectory import Trajectory, load_report
from sim_playback.bvh_export import bvh_text, euler_zxy, write_bvh
from sim_playback.errors import ExportError
from sim_playback.gltf_export import capsule, write_gltf
from sim_playback.skeleton_pose import skeleton_pose
from plan_support import hopper, make_traj, quad
from urdf_io import load_character

C = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])   # plan (z up) -> Y-up file axes
FPS = 30.0
LOOPS = 2


# --- plans ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def plans(tmp_path_factory) -> dict[str, Path]:
    from planner.plan import plan
    from planner.settings import PlanSettings

    runner = load_character("finger_runner")
    out = {}
    for name, s in (("reach", PlanSettings(distance=0.3, nodes=20)),
                    ("cycle", PlanSettings(task="cycle", speed=0.8, nodes=24))):
        d = tmp_path_factory.mktemp(name)
        assert plan(runner, s, d, quiet=True).converged, name
        out[name] = d / "trajectory.npz"
    return out


def _export(traj_path: Path, out: Path, *extra: str) -> Path:
    assert cli.main(["export", str(traj_path), "--out", str(out), "--fps", str(FPS), *extra]) == 0
    return out


@pytest.fixture(scope="module")
def files(plans, tmp_path_factory) -> dict[str, Path]:
    d = tmp_path_factory.mktemp("export")
    return {"reach.glb": _export(plans["reach"], d / "reach.glb"),
            "reach.gltf": _export(plans["reach"], d / "reach.gltf"),
            "reach.bvh": _export(plans["reach"], d / "reach.bvh"),
            "cycle.glb": _export(plans["cycle"], d / "cycle.glb", "--loops", str(LOOPS)),
            "cycle.bvh": _export(plans["cycle"], d / "cycle.bvh", "--loops", str(LOOPS))}


@pytest.fixture(scope="module")
def quad3d(tmp_path_factory):
    """(morphology, trajectory, glb path, bvh path): a quadruped swaying in 3d, 31 nodes of variable step."""
    m = quad()
    dyn = get_dynamics(m, "3d")
    lay = dyn.layout
    h = 0.02 + 0.01 * np.sin(np.arange(30))                       # variable steps
    t = np.concatenate([[0.0], np.cumsum(h)])
    q = np.zeros((len(t), lay.nq))
    q0 = dict(zip(m.joint_names, m.q0_joints()))
    for i, n in enumerate(lay.q_names):
        q[:, i] = q0.get(n, 0.0) + 0.3 * np.sin(2 * np.pi * t / 0.6 + i)
    q[:, 0] = 0.5 * t                                              # base_x
    q[:, 2] = 0.45 + 0.02 * np.sin(9 * t)                          # base_z
    q[:, 3] = 0.3 * np.sin(5 * t)                                  # roll
    q[:, 5] = 0.8 * t                                              # yaw
    traj = make_traj(m, "3d", t, q, np.zeros_like(q), np.zeros((len(t) - 1, lay.nj)),
                     np.zeros((len(t) - 1, len(m.contacts), 3)))
    pose = skeleton_pose(traj, dyn, fps=FPS)
    d = tmp_path_factory.mktemp("quad3d")
    return m, traj, write_gltf(pose, d / "quad3d.glb", {"character": "quad"}, name="quad"), write_bvh(pose, d / "quad3d.bvh")


# --- the plan, independently of the exporter ------------------------------------------------------
def expected_times(traj: Trajectory, fps: float, loops: int = 1) -> tuple[np.ndarray, float]:
    """The contract's frame times: f / fps for a reach, the last at or after T (showing the pose at T);
    T / round(T fps) for a cycle."""
    T = float(traj.t[-1])
    if traj.task == "cycle":
        n = round(T * fps)
        return np.arange(loops * n + 1) * (T / n), T / n
    return np.arange(math.ceil(T * fps - 1e-9) + 1) / fps, 1.0 / fps


def plan_heads(traj: Trajectory, times: np.ndarray) -> np.ndarray:
    """(F, nb, 3) the plan's body origins at ``times``, linear between nodes; a cycle repeats with the
    base's advance per period added."""
    T = float(traj.t[-1])
    out = []
    ix = list(traj.q_names).index("base_x")
    stride = traj.q[-1, ix] - traj.q[0, ix]
    for t in times:
        k = min(int(t // T), 10**6) if traj.task == "cycle" else 0
        if traj.task == "cycle" and k > 0 and abs(t - k * T) < 1e-9:
            k -= 1                                   # the last frame of a period is the last node
        tau = t - k * T
        p = np.stack([[np.interp(tau, traj.t, traj.body_pos[:, b, i]) for i in range(3)]
                      for b in range(len(traj.body_names))])
        p[:, 0] += k * stride
        out.append(p)
    return np.array(out)


def height(traj: Trajectory) -> float:
    z = np.concatenate([traj.body_pos[0, :, 2], traj.contact_pos[0, :, 2]])
    return float(z.max() - z.min())


def joint_q(traj: Trajectory, times: np.ndarray, name: str) -> np.ndarray:
    T = float(traj.t[-1])
    col = list(traj.q_names).index(name)
    tau = times if traj.task != "cycle" else np.where(times > T + 1e-12, times - T * np.floor((times - 1e-9) / T), times)
    return np.interp(tau, traj.t, traj.q[:, col])


def axis_angle(R: np.ndarray, k: np.ndarray) -> float:
    """Angle rad of rotation matrix R about unit axis k (R must turn about k only)."""
    s = 0.5 * float(np.dot(k, [R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]]))
    return math.atan2(s, 0.5 * (np.trace(R) - 1.0))


def quat_matrix(x, y, z, w) -> np.ndarray:
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                     [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                     [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]])


def rot(axis: str, deg: float) -> np.ndarray:
    a = math.radians(deg)
    c, s = math.cos(a), math.sin(a)
    return {"X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]), "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def rest_world_rot(morph, traj: Trajectory) -> np.ndarray:
    """(nb, 3, 3) body rotations at the first node, from the planner's kinematics."""
    dyn = get_dynamics(morph, traj.mode)
    cols = [list(traj.q_names).index(n) for n in dyn.layout.q_names]
    R = np.array(dyn.body_rot(traj.q[0, cols]))
    return np.stack([R[:, 3 * b:3 * b + 3] for b in range(len(traj.body_names))])


# --- glTF read back with pygltflib ------------------------------------------------------------------
class Gltf:
    """A glTF file as pygltflib reads it, with its accessors as numpy arrays."""

    DTYPES = {5126: np.float32, 5125: np.uint32, 5123: np.uint16, 5121: np.uint8}
    SIZES = {"SCALAR": 1, "VEC3": 3, "VEC4": 4, "MAT4": 16}

    def __init__(self, path: Path):
        import pygltflib

        self.g = pygltflib.GLTF2().load(str(path))
        uri = self.g.buffers[0].uri
        if uri:
            self.blob = base64.b64decode(uri.split(",", 1)[1])
        else:
            self.blob = self.g.binary_blob()

    def acc(self, i: int) -> np.ndarray:
        a = self.g.accessors[i]
        bv = self.g.bufferViews[a.bufferView]
        n = self.SIZES[a.type]
        arr = np.frombuffer(self.blob, dtype=self.DTYPES[a.componentType], count=a.count * n,
                            offset=bv.byteOffset + (a.byteOffset or 0))
        return arr.reshape(a.count, n)

    def channels(self) -> dict[tuple[str, str], tuple[np.ndarray, np.ndarray]]:
        (anim,) = self.g.animations
        out = {}
        for ch in anim.channels:
            s = anim.samplers[ch.sampler]
            assert s.interpolation == "LINEAR"
            out[(self.g.nodes[ch.target.node].name, ch.target.path)] = (self.acc(s.input)[:, 0], self.acc(s.output))
        return out


def _check_gltf_angles(path: Path, traj: Trajectory, morph, loops: int = 1) -> None:
    g = Gltf(path)
    times, _ = expected_times(traj, FPS, loops)
    ch = g.channels()
    names = [n.name for n in g.g.nodes]
    # every bone, named as its body, nested as the bodies are
    assert names[:len(traj.body_names)] == list(traj.body_names)
    for b, p in enumerate(traj.body_parent):
        if p >= 0:
            assert b in g.g.nodes[p].children
    for j in morph.joints:
        tt, quats = ch[(j.child, "rotation")]
        assert np.allclose(tt, times, atol=1e-6)
        Cax = C @ np.asarray(j.axis)
        O = C @ np.asarray(j.origin_rot) @ C.T
        got = np.array([axis_angle(O.T @ quat_matrix(*qq), Cax) for qq in quats.astype(float)])
        assert np.allclose(got, joint_q(traj, times, j.name), atol=2e-6), j.name
        # the rest pose is the first frame
        rest = g.g.nodes[names.index(j.child)].rotation
        assert np.allclose(rest, quats[0], atol=1e-6)
    # the base: translation channel = the base position
    tt, root = ch[(traj.body_names[0], "translation")]
    want = plan_heads(traj, times)[:, 0]
    assert np.allclose(root @ C, want, atol=1e-5)


def test_gltf_read_back_gives_the_plans_joint_angles(files, plans):
    traj = Trajectory.load(plans["reach"])
    morph = load_character(traj.character)
    for name in ("reach.glb", "reach.gltf"):
        _check_gltf_angles(files[name], traj, morph)


def test_gltf_cycle_loops_seamlessly_with_the_base_advancing(files, plans):
    traj = Trajectory.load(plans["cycle"])
    _check_gltf_angles(files["cycle.glb"], traj, load_character(traj.character), loops=LOOPS)
    ch = Gltf(files["cycle.glb"]).channels()
    n = round(traj.t[-1] * FPS)
    for (bone, path), (tt, v) in ch.items():
        assert len(tt) == LOOPS * n + 1
        if path == "rotation":
            assert np.allclose(v[0], v[n], atol=2e-6) and np.allclose(v[0], v[-1], atol=2e-6), bone
    root = ch[(traj.body_names[0], "translation")][1] @ C
    stride = traj.base_pos[-1, 0] - traj.base_pos[0, 0]
    assert stride > 0.2
    assert np.allclose(root[-1] - root[0], [LOOPS * stride, 0, 0], atol=1e-5)
    assert np.allclose(root[n] - root[0], [stride, 0, 0], atol=1e-5)


def test_gltf_extras_hold_the_metadata_and_contact_events(files, plans):
    traj = Trajectory.load(plans["cycle"])
    report = load_report(plans["cycle"])
    g = Gltf(files["cycle.glb"]).g
    x = g.scenes[g.scene].extras["gaitforge"]
    assert x["character"] == "finger_runner" and x["task"] == "cycle" and x["converged"] is True
    assert x["distance_m"] == pytest.approx(report["distance_m"])
    assert x["loops"] == LOOPS and x["frames"] == LOOPS * round(traj.t[-1] * FPS) + 1
    ev = x["contact_events"]
    assert ev and {e["contact"] for e in ev} <= set(traj.contact_names)
    T = traj.t[-1]
    fn = traj.contact_force[:, :, 2] > 0.02 * traj.mass * 9.81
    for e in ev:
        tau = e["time_s"] % T
        k = int(np.argmin(np.minimum(np.abs(traj.t - tau), np.abs(traj.t - tau - T))))
        assert min(abs(traj.t[k] - tau), abs(traj.t[k] - tau - T), abs(traj.t[k] - tau + T)) < 1e-9
        c = traj.contact_names.index(e["contact"])
        assert fn[k % traj.n_intervals, c] == (e["event"] == "touchdown")
    for c in traj.contact_names:       # each contact alternates touch-down and lift-off
        kinds = [e["event"] for e in ev if e["contact"] == c]
        assert all(a != b for a, b in zip(kinds, kinds[1:])), (c, kinds)
    reach = Gltf(files["reach.glb"]).g
    assert reach.scenes[0].extras["gaitforge"]["distance_requested_m"] == 0.3


def test_gltf_mesh_is_skinned_to_every_bone(files):
    g = Gltf(files["reach.glb"])
    (mesh_node,) = [n for n in g.g.nodes if n.mesh is not None]
    assert mesh_node.skin == 0
    prim = g.g.meshes[mesh_node.mesh].primitives[0]
    J, W = g.acc(prim.attributes.JOINTS_0), g.acc(prim.attributes.WEIGHTS_0)
    assert set(J[:, 0]) == set(range(len(g.g.skins[0].joints)))
    assert np.allclose(W.sum(axis=1), 1.0)
    ibm = g.acc(g.g.skins[0].inverseBindMatrices).reshape(-1, 4, 4)
    assert np.allclose(ibm[:, 3, 3], 1.0)


# --- BVH read back with the bvh package ---------------------------------------------------------------
def _check_bvh(path: Path, traj: Trajectory, morph, loops: int = 1) -> None:
    from bvh import Bvh

    mocap = Bvh(path.read_text())
    times, dt = expected_times(traj, FPS, loops)
    assert mocap.nframes == len(times) and mocap.frame_time == pytest.approx(dt, abs=1e-8)
    assert mocap.get_joints_names() == list(traj.body_names)
    root = traj.body_names[0]
    rc = ["Xposition", "Yposition", "Zposition", "Zrotation", "Xrotation", "Yrotation"]
    assert mocap.joint_channels(root) == rc
    heads0 = traj.body_pos[0]
    for b, p in enumerate(traj.body_parent):
        if p >= 0:
            name = traj.body_names[b]
            assert mocap.joint_channels(name) == ["Zrotation", "Xrotation", "Yrotation"]
            assert np.allclose(np.array(mocap.joint_offset(name)) @ C, heads0[b] - heads0[p], atol=2e-6)
    want_root = plan_heads(traj, times)[:, 0]
    got_root = np.array([mocap.frame_joint_channels(f, root, rc[:3]) for f in range(mocap.nframes)]) @ C
    assert np.allclose(got_root, want_root, atol=2e-6)
    R0 = rest_world_rot(morph, traj)
    for j in morph.joints:
        b = traj.body_names.index(j.child)
        k_world = R0[b] @ np.asarray(j.axis)            # the joint's axis at the rest pose (= the first frame)
        want = joint_q(traj, times, j.name) - joint_q(traj, times[:1], j.name)[0]
        got = []
        for f in range(mocap.nframes):
            z, x, y = mocap.frame_joint_channels(f, j.child, ["Zrotation", "Xrotation", "Yrotation"])
            r = C.T @ (rot("Z", z) @ rot("X", x) @ rot("Y", y)) @ C
            got.append(axis_angle(r, k_world))
        assert np.allclose(np.unwrap(got), want, atol=1e-5), j.name


def test_bvh_read_back_gives_the_plans_joint_angles(files, plans, quad3d):
    for name, key, loops in (("reach.bvh", "reach", 1), ("cycle.bvh", "cycle", LOOPS)):
        traj = Trajectory.load(plans[key])
        _check_bvh(files[name], traj, load_character(traj.character), loops)
    m, traj, _, bvh_path = quad3d
    _check_bvh(bvh_path, traj, m)
    runner = Trajectory.load(plans["cycle"])
    assert files["cycle.bvh"].read_text().count("CHANNELS") == len(runner.body_names)


def test_bvh_cycle_last_frame_meets_first(files, plans):
    from bvh import Bvh

    traj = Trajectory.load(plans["cycle"])
    mocap = Bvh(files["cycle.bvh"].read_text())
    n = round(traj.t[-1] * FPS)
    first, mid, last = (np.array(mocap.frames[i], dtype=float) for i in (0, n, LOOPS * n))
    stride = traj.base_pos[-1, 0] - traj.base_pos[0, 0]
    for a in (mid, last):
        d = (a - first + 180.0) % 360.0 - 180.0
        assert np.allclose(d[3:], 0.0, atol=1e-4)       # every rotation as at the start (degrees)
    assert np.allclose(last[:3] - first[:3], [LOOPS * stride, 0, 0], atol=2e-6)


# --- real Blender ----------------------------------------------------------------------------------
needs_bpy = pytest.mark.skipif(importlib.util.find_spec("bpy") is None,
                               reason="bpy (Blender as a module, extra 'blender') is not installed")


@pytest.fixture(scope="module")
def blender(files, plans, quad3d, tmp_path_factory):
    """What Blender's default importers show for each file (one bpy subprocess for all)."""
    cases = {}
    for name, key, loops in (("reach.glb", "reach", 1), ("reach.gltf", "reach", 1), ("reach.bvh", "reach", 1),
                             ("cycle.glb", "cycle", LOOPS), ("cycle.bvh", "cycle", LOOPS)):
        cases[name] = (files[name], Trajectory.load(plans[key]), loops)
    _, qtraj, qglb, qbvh = quad3d
    cases["quad3d.glb"] = (qglb, qtraj, 1)
    cases["quad3d.bvh"] = (qbvh, qtraj, 1)
    spec = []
    for name, (path, traj, loops) in cases.items():
        times, dt = expected_times(traj, FPS, loops)
        spec.append({"path": str(path), "times": [float(t) for t in times], "bvh_frame_time": dt})
    f = tmp_path_factory.mktemp("blender") / "spec.json"
    f.write_text(json.dumps(spec))
    r = subprocess.run([sys.executable, str(Path(__file__).with_name("blender_probe.py")), str(f)],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr[-3000:]
    line = next(ln for ln in r.stdout.splitlines() if ln.startswith("PROBE-JSON "))
    got = json.loads(line[len("PROBE-JSON "):])
    return {name: (case, res) for (name, case), res in zip(cases.items(), got)}


@needs_bpy
@pytest.mark.blender
@pytest.mark.parametrize("name", ["reach.glb", "reach.gltf", "reach.bvh", "cycle.glb", "cycle.bvh",
                                  "quad3d.glb", "quad3d.bvh"])
def test_blender_default_import_gives_the_plans_bone_heads(blender, name):
    (path, traj, loops), res = blender[name]
    assert res["result"] == ["FINISHED"] and len(res["armatures"]) == 1
    times, dt = expected_times(traj, FPS, loops)
    want = plan_heads(traj, times)
    tol = 0.005 + 0.02 * height(traj)
    worst = 0.0
    for f, heads in enumerate(res["heads"]):
        assert set(heads) == set(traj.body_names)
        for b, bone in enumerate(traj.body_names):
            worst = max(worst, float(np.linalg.norm(np.array(heads[bone]) - want[f, b])))
    assert worst <= tol, f"{name}: a bone head is {worst * 1e3:.2f} mm off the plan (tolerance {tol * 1e3:.1f} mm)"
    # and Blender reproduces the exported poses themselves (the planner's kinematics at the frames) to 0.1 mm
    morph = quad() if name.startswith("quad") else load_character(traj.character)
    pose = skeleton_pose(traj, get_dynamics(morph, traj.mode), fps=FPS, loops=loops)
    exact = max(float(np.linalg.norm(np.array(h[bone]) - pose.world_pos[f, b]))
                for f, h in enumerate(res["heads"]) for b, bone in enumerate(traj.body_names))
    assert exact <= 1e-4, f"{name}: {exact * 1e3:.3f} mm off the exported pose"
    # the frame count matches the duration at the frame rate, in Blender's own frames
    (action,) = res["actions"].values()
    assert action["keys"] == [len(times)]
    if name.endswith(".bvh"):
        assert action["frame_range"] == [1.0, float(len(times))]
    else:
        assert action["last_key"] == pytest.approx(times[-1] * res["scene_fps"], abs=1e-3)
        assert res["meshes"], "the capsule mesh is parented to the armature"
        assert res["scene_props"]["gaitforge"]["frames"] == len(times)     # the extras, as custom properties
    if traj.task == "cycle":           # a looped cycle's last frame meets its first, the base moved on
        first, last = res["heads"][0], res["heads"][-1]
        stride = traj.base_pos[-1, 0] - traj.base_pos[0, 0]
        for bone in traj.body_names:
            assert np.allclose(np.array(last[bone]) - first[bone], [loops * stride, 0, 0], atol=1e-3), bone


# --- pieces and bad input ---------------------------------------------------------------------------
def test_frame_grid_whole_frames_per_cycle_period(plans):
    traj = Trajectory.load(plans["cycle"])
    for fps in (24.0, 30.0, 60.0):
        pose = skeleton_pose(traj, get_dynamics(load_character(traj.character), "sagittal"), fps=fps, loops=3)
        n = round(traj.t[-1] * fps)
        assert pose.n_frames == 3 * n + 1
        assert pose.frame_time * n == pytest.approx(traj.t[-1], rel=1e-12)
        # n is the nearest whole number of frames to T fps, so the rate is off by at most half a frame per T
        assert abs(1 / pose.frame_time - fps) <= 0.5 / traj.t[-1] + 1e-9


def test_euler_zxy_round_trip():
    rng = np.random.default_rng(3)
    for _ in range(200):
        z, x, y = rng.uniform(-179, 179), rng.uniform(-89, 89), rng.uniform(-179, 179)
        R = rot("Z", z) @ rot("X", x) @ rot("Y", y)
        assert np.allclose(np.degrees(euler_zxy(R)), [z, x, y], atol=1e-8)
    R = rot("Z", 30) @ rot("X", 90) @ rot("Y", 20)                    # gimbal lock: the same rotation back
    z, x, y = np.degrees(euler_zxy(R))
    assert np.allclose(rot("Z", z) @ rot("X", x) @ rot("Y", y), R, atol=1e-9)


def test_capsule_is_closed_with_outward_faces():
    for a, b in (([0, 0, 0], [0.1, 0.2, -0.3]), ([0, 0, 0], [0, 0, 0]), ([1, 2, 3], [1, 2, 2.5])):
        v, n, tri = capsule(np.array(a, float), np.array(b, float), 0.05)
        edges = {}
        for t in tri:
            for i in range(3):
                e = tuple(sorted((t[i], t[(i + 1) % 3])))
                edges[e] = edges.get(e, 0) + 1
        assert set(edges.values()) == {2}                              # watertight
        assert len(v) - len(edges) + len(tri) == 2                     # a sphere's Euler characteristic
        fn = np.cross(v[tri[:, 1]] - v[tri[:, 0]], v[tri[:, 2]] - v[tri[:, 0]])
        assert np.all(np.einsum("ij,ij->i", fn, n[tri].mean(axis=1)) > 0)
        assert np.allclose(np.linalg.norm(n, axis=1), 1.0)


def test_sliding_joint_animates_translation_in_gltf_and_is_refused_by_bvh(tmp_path):
    m = hopper()
    knee = next(j for j in m.joints if j.name == "knee")
    m = replace(m, joints=tuple(replace(j, type="prismatic", axis=(0.0, 0.0, 1.0), lower=-0.1, upper=0.1)
                                if j is knee else j for j in m.joints), initial_joints=())
    dyn = get_dynamics(m, "sagittal")
    t = np.linspace(0.0, 0.4, 11)
    q = np.zeros((11, dyn.layout.nq))
    q[:, 1] = 0.5
    q[:, dyn.layout.q_names.index("knee")] = 0.05 * np.sin(10 * t)
    traj = make_traj(m, "sagittal", t, q, np.zeros_like(q), np.zeros((10, dyn.layout.nj)), np.zeros((10, 1, 3)))
    pose = skeleton_pose(traj, dyn, fps=25)
    g = Gltf(write_gltf(pose, tmp_path / "slide.glb", {}))
    tt, tr = g.channels()[("shin", "translation")]
    want = np.interp(tt, t, q[:, dyn.layout.q_names.index("knee")])
    # the shin's offset from the thigh frame slides along the knee axis (z) by the joint position
    assert np.allclose((tr @ C)[:, 2] - (tr @ C)[0, 2], want - want[0], atol=1e-6)
    with pytest.raises(ExportError, match="shin.*prismatic"):
        bvh_text(pose)


def _run(argv, capsys):
    code = cli.main(argv)
    return code, capsys.readouterr().err


def test_bad_input_is_one_line_and_writes_nothing(plans, tmp_path, capsys):
    keep = tmp_path / "keep.glb"
    keep.write_bytes(b"precious")
    cases = [
        (["export", str(plans["reach"]), "--out", str(tmp_path / "run.fbx")], "use .glb, .gltf or .bvh"),
        (["export", str(plans["reach"]), "--out", str(keep), "--loops", "2"], "only a cycle loops"),
        (["export", str(plans["reach"]), "--out", str(keep), "--fps", "0"], "--fps"),
        (["export", str(plans["reach"]), "--out", str(keep), "--fps", "nan"], "--fps"),
        (["export", str(plans["cycle"]), "--out", str(keep), "--loops", "0"], "--loops"),
        (["export", str(plans["reach"]), "--out", str(keep), "--character", "humanoid"], "another character"),
        (["export", str(tmp_path / "none.npz"), "--out", str(keep)], "no such trajectory"),
    ]
    for argv, why in cases:
        code, err = _run(argv, capsys)
        assert code == exitcodes.BAD_INPUT, (argv, err)
        assert len(err.strip().splitlines()) == 1 and why in err, (argv, err)
        assert "Traceback" not in err
    assert keep.read_bytes() == b"precious"
    assert not list(tmp_path.glob("*.part")) and not (tmp_path / "run.fbx").exists()


def test_export_prints_what_it_wrote(plans, tmp_path, capsys):
    assert cli.main(["export", str(plans["cycle"].parent), "--out", str(tmp_path / "c.bvh"), "--loops", "3"]) == 0
    out = capsys.readouterr().out
    assert "c.bvh" in out and "3 loops" in out and "frames" in out
    assert (tmp_path / "c.bvh").read_text().startswith("HIERARCHY\nROOT palm\n")


def test_a_reach_export_ends_on_the_plans_last_pose():
    """A reach's frames are f / fps and the last one shows the plan's end: a 0.46 s reach at 1 fps is two
    frames, the start and the end (it was one still frame), and at 30 fps the 15th frame holds the end."""
    m = hopper()
    dyn = get_dynamics(m, "sagittal")
    lay = dyn.layout
    t = np.linspace(0.0, 0.46, 24)
    q = np.zeros((24, lay.nq))
    q[:, 0], q[:, 1] = 0.5 * t, 0.4
    traj = make_traj(m, "sagittal", t, q, np.zeros_like(q), np.zeros((23, lay.nj)), np.zeros((23, 1, 3)))
    for fps, frames in ((1.0, 2), (30.0, 15)):
        pose = skeleton_pose(traj, dyn, fps=fps)
        assert pose.n_frames == frames and pose.frame_time == pytest.approx(1 / fps)
        assert pose.t[-1] >= t[-1] > pose.t[-2]
        assert pose.world_pos[-1, 0] == pytest.approx(traj.body_pos[-1, 0], abs=1e-9)


def test_read_back_at_the_nodes_when_frames_fall_on_them(tmp_path):
    """A plan whose nodes are 1/25 s apart, exported at 25 fps: every frame is a node, and both files give
    the node's joint angles and base position themselves (no interpolation between)."""
    from bvh import Bvh

    m = hopper()
    dyn = get_dynamics(m, "sagittal")
    lay = dyn.layout
    t = np.arange(16) / 25.0
    q = np.zeros((16, lay.nq))
    q[:, 0], q[:, 1], q[:, 2] = 0.3 * t, 0.4 + 0.03 * np.sin(7 * t), 0.2 * np.sin(5 * t)
    q[:, lay.q_names.index("hip")] = 0.6 * np.sin(9 * t)
    q[:, lay.q_names.index("knee")] = 0.5 + 0.4 * np.sin(11 * t) ** 2
    traj = make_traj(m, "sagittal", t, q, np.zeros_like(q), np.zeros((15, lay.nj)), np.zeros((15, 1, 3)))
    pose = skeleton_pose(traj, dyn, fps=25.0)
    assert pose.n_frames == 16
    g = Gltf(write_gltf(pose, tmp_path / "h.glb", {}))
    mocap = Bvh(write_bvh(pose, tmp_path / "h.bvh").read_text())
    ch = g.channels()
    R0 = rest_world_rot(m, traj)
    for j in m.joints:
        col = list(traj.q_names).index(j.name)
        gl = [axis_angle(C @ np.asarray(j.origin_rot).T @ C.T @ quat_matrix(*qq), C @ np.asarray(j.axis))
              for qq in ch[(j.child, "rotation")][1].astype(float)]
        assert np.allclose(gl, traj.q[:, col], atol=2e-6), j.name
        k = R0[traj.body_names.index(j.child)] @ np.asarray(j.axis)
        bv = [axis_angle(C.T @ (rot("Z", z) @ rot("X", x) @ rot("Y", y)) @ C, k) + traj.q[0, col]
              for z, x, y in (mocap.frame_joint_channels(f, j.child, ["Zrotation", "Xrotation", "Yrotation"])
                              for f in range(mocap.nframes))]
        assert np.allclose(bv, traj.q[:, col], atol=1e-5), j.name
    base = ch[("torso", "translation")][1] @ C
    assert np.allclose(base, traj.base_pos, atol=1e-6)


def test_a_turning_cycle_loops_along_its_circle():
    """A 3d cycle that turns 90 degrees per period along an arc (as --turn-rate plans one): four loops
    walk the whole circle, every frame on it, with no jump where one loop meets the next, and end
    where they began, turned a full turn. A straight cycle still just advances."""
    m = quad()
    dyn = get_dynamics(m, "3d")
    lay = dyn.layout
    T, r, fps = 0.8, 0.6, 50.0
    w = (math.pi / 2) / T
    t = np.linspace(0.0, T, 41)
    q = np.zeros((len(t), lay.nq))
    q0 = dict(zip(m.joint_names, m.q0_joints()))
    for i, n in enumerate(lay.q_names[lay.n_base:], start=lay.n_base):
        q[:, i] = q0.get(n, 0.0) + 0.2 * np.sin(2 * np.pi * t / T + i)       # joints repeat each period
    q[:, 0], q[:, 1] = r * np.sin(w * t), r * (1 - np.cos(w * t))            # an arc about (0, r)
    q[:, 2] = 0.4
    q[:, 5] = w * t                                                          # yaw along the arc
    traj = replace(make_traj(m, "3d", t, q, np.zeros_like(q), np.zeros((len(t) - 1, lay.nj)),
                             np.zeros((len(t) - 1, len(m.contacts), 3))), task="cycle")
    pose = skeleton_pose(traj, dyn, fps=fps, loops=4)
    assert pose.loop_gap < 1e-9
    names = list(traj.q_names)
    x, y, yaw = (pose.q[:, names.index(n)] for n in ("base_x", "base_y", "base_yaw"))
    assert np.allclose(np.hypot(x, y - r), r, atol=2e-3)          # every frame on the circle (chords: < 2 mm)
    step = np.hypot(np.diff(x), np.diff(y))
    assert step.max() < 1.05 * step.min()                         # no jump at the loops' seams
    assert abs(x[-1]) < 1e-9 and abs(y[-1]) < 1e-9 and yaw[-1] == pytest.approx(2 * math.pi)
    assert np.allclose(np.diff(yaw), np.diff(yaw)[0])
    base = pose.world_pos[:, 0]
    assert np.allclose(base[-1], base[0], atol=1e-9)              # the base body ends where it began
    # straight: the same cycle without the turn advances x by its own advance each loop
    qs = q.copy()
    qs[:, 0], qs[:, 1], qs[:, 5] = 0.5 * t, 0.0, 0.0
    straight = replace(make_traj(m, "3d", t, qs, np.zeros_like(qs), np.zeros((len(t) - 1, lay.nj)),
                                 np.zeros((len(t) - 1, len(m.contacts), 3))), task="cycle")
    ps = skeleton_pose(straight, dyn, fps=fps, loops=3)
    xs = ps.q[:, names.index("base_x")]
    assert xs[-1] == pytest.approx(3 * 0.5 * T) and np.allclose(ps.q[:, names.index("base_yaw")], 0.0)
