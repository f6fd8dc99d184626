"""Shared builders for the schedule and hw_export tests (synthetic plans, servo maps, fast SDK)."""
from __future__ import annotations

import numpy as np
import pytest

from hw_export.servomap import ServoMap, parse_servo_map
from planner.schedule import Schedule
from planner.trajectory import Trajectory


def synthetic_trajectory(joints=("left_hip", "left_knee", "right_hip", "right_knee"), *, period=1.0,
                         nodes=23, amp=0.5, task="cycle", lower=-1.5, upper=1.5, tau_amp=0.8,
                         seed=0) -> Trajectory:
    """Sine-wave joints on non-uniform node times with exactly consistent qd (periodic in ``period``)."""
    rng = np.random.default_rng(seed)
    steps = rng.uniform(0.5, 1.5, nodes - 1)
    t = np.concatenate([[0.0], np.cumsum(steps)])
    t *= period / t[-1]
    nj = len(joints)
    w = 2 * np.pi / period
    ph = np.arange(nj) * 0.7
    qj = amp * np.sin(w * t[:, None] + ph)
    qdj = amp * w * np.cos(w * t[:, None] + ph)
    n1 = len(t)
    q = np.hstack([np.zeros((n1, 3)), qj])
    qd = np.hstack([np.zeros((n1, 3)), qdj])
    tau = tau_amp * np.sin(w * t[:-1, None] + ph)
    return Trajectory(
        t=t, q_names=("base_x", "base_z", "base_pitch") + tuple(joints), q=q, qd=qd,
        base_pos=np.zeros((n1, 3)), base_quat_wxyz=np.tile([1.0, 0, 0, 0], (n1, 1)),
        tau_names=tuple(joints), tau=tau, joint_active=np.ones(nj, bool),
        joint_lower=np.full(nj, lower), joint_upper=np.full(nj, upper),
        joint_vel_max=np.full(nj, 10.0), joint_effort_max=np.full(nj, 5.0),
        contact_names=(), contact_pos=np.zeros((n1, 0, 3)), contact_force=np.zeros((n1 - 1, 0, 3)),
        body_names=(), body_parent=np.zeros(0, int), body_pos=np.zeros((n1, 0, 3)),
        character="synthetic", mode="sagittal", task=task, mass=1.0)


def sine_schedule(joints, *, rate=100.0, duration=1.0, amp=0.4, tau_amp=0.5, period=1.0) -> Schedule:
    """A uniform-rate sine schedule (pos/vel consistent) for ``joints``."""
    n = int(round(duration * rate)) + 1
    t = np.arange(n) / rate
    w = 2 * np.pi / period
    ph = np.arange(len(joints)) * 0.5
    pos = amp * np.sin(w * t[:, None] + ph)
    vel = amp * w * np.cos(w * t[:, None] + ph)
    tau = tau_amp * np.cos(w * t[:, None] + ph)
    return Schedule(t=t, joint_names=tuple(joints), pos=pos, vel=vel, tau=tau)


def joint_names(n: int) -> tuple[str, ...]:
    return tuple(f"j{i:02d}" for i in range(1, n + 1))


def servo_map(joints, *, model="XM430-W350", first_id=1, port=None, **top) -> ServoMap:
    data = {"baudrate": 1_000_000, "mode": "position", "ramp_s": 0.05, "latency_ms": 25,
            "retries": 3, "feedback_hz": 50}
    if port:
        data["port"] = port
    data.update(top)
    data["servos"] = {j: {"id": first_id + i, "model": model, "offset_deg": 180.0,
                          "direction": 1 if i % 2 == 0 else -1} for i, j in enumerate(joints)}
    return parse_servo_map(data, source="test-servos.toml")


def write_servos_toml(path, joints, *, model="XM430-W350", port=None, **top) -> str:
    lines = []
    data = {"baudrate": 1_000_000, "mode": "position", "ramp_s": 0.05, "latency_ms": 25, "retries": 3,
            "feedback_hz": 50}
    if port:
        data["port"] = port
    data.update(top)
    for k, v in data.items():
        lines.append(f"{k} = {v!r}" if not isinstance(v, str) else f'{k} = "{v}"')
    for i, j in enumerate(joints):
        lines += ["", f"[servos.{j}]", f"id = {i + 1}", f'model = "{model}"', "offset_deg = 180.0",
                  f"direction = {1 if i % 2 == 0 else -1}"]
    path.write_text("\n".join(lines) + "\n")
    return str(path)


@pytest.fixture
def fast_sdk(monkeypatch):
    """The SDK's module-level latency (ms), which sets its read timeouts (2 x latency + 2 ms). A pty
    needs no USB latency allowance, but on a loaded 2-CPU machine pty data can sit tens of ms (rarely
    over 100 ms) in the kernel before the reader sees it, so the tests keep the SDK's order of timeout (102 ms)
    and the servo maps allow 3 retries; they stay fast because only fault tests wait for a timeout. The
    in-process emulator thread shares the GIL with the SDK's busy-wait for replies, so the switch
    interval is shortened too (restored afterwards)."""
    import sys

    import dynamixel_sdk.port_handler as port_handler
    monkeypatch.setattr(port_handler, "LATENCY_TIMER", 50)
    old = sys.getswitchinterval()
    sys.setswitchinterval(1e-4)
    yield port_handler
    sys.setswitchinterval(old)


def torque_enables(path: str, ids) -> list[tuple[int, int]]:
    """(Torque Enable, comm result) of each servo id on the bus at ``path``, read through a fresh port
    with the real SDK: what a second program would see after a run."""
    import dynamixel_sdk as sdk

    port = sdk.PortHandler(path)
    assert port.openPort()
    try:
        ph = sdk.PacketHandler(2.0)
        return [tuple(ph.read1ByteTxRx(port, i, 64)[:2]) for i in ids]
    finally:
        port.closePort()
