"""hw_export.preflight: every refusal names the joint (and the frame where one is at fault)."""
from __future__ import annotations

import numpy as np
import pytest

from hw_export.errors import PreflightError
from hw_export.mockbus import MockBus
from hw_export.models import get_model
from hw_export.preflight import check_bus, plan_playback
from hw_export.sdkbus import SdkBus
from hw_export.servomap import parse_servo_map
from hw_support import fast_sdk, servo_map, sine_schedule  # noqa: F401 (fixture)
from planner.schedule import Schedule

J = ("left_hip", "left_knee", "right_hip", "right_knee")


def with_col(s: Schedule, field: str, joint: str, frame: int, value: float) -> Schedule:
    a = getattr(s, field).copy()
    a[frame, s.joint_index(joint)] = value
    return Schedule(**{**s.__dict__, field: a})


def refuse(sched, smap, *match):
    with pytest.raises(PreflightError) as ei:
        plan_playback(sched, smap)
    for m in match:
        assert m in str(ei.value), str(ei.value)
    return ei.value



def _bus_refusal(mb, plan) -> str:
    """The message of the PreflightError that the bus checks raise against ``mb``."""
    bus = SdkBus(mb.path, 1_000_000, latency_ms=25, names={})
    bus.open()
    try:
        with pytest.raises(PreflightError) as ei:
            check_bus(bus, plan)
    finally:
        bus.close()
    return str(ei.value)

def test_a_good_schedule_passes_and_is_converted():
    s = sine_schedule(J)
    plan = plan_playback(s, servo_map(J))
    assert plan.ids == (1, 2, 3, 4) and plan.goal_ticks.shape == (101, 4)
    assert plan.goal_ticks[0, 0] == 2048 and plan.write_address == 112 and plan.write_size == 8
    assert np.all(plan.profile_velocity >= 1)
    assert plan.budget.write_bytes == 14 + 4 * 9 and plan.budget.feedback_every == 2
    # feedback round-robin: servos (0, 2) on even frames, (1, 3) on odd ones; 2 x 21 B replies + request
    assert plan.feedback_group(0) == (0, 2) and plan.feedback_group(7) == (1, 3)
    assert plan.budget.read_bytes == 14 + 2 + 2 * 21


def test_unmapped_joint():
    e = refuse(sine_schedule(J + ("tail",)), servo_map(J), "joint 'tail'", "not mapped")
    assert e.joint == "tail"
    plan_playback(sine_schedule(J + ("tail",)), servo_map(J, ignore=["tail"]))   # explicitly ignored


def test_a_mistyped_joint_table_is_named():
    """[servos.left_kne] in the map: the refusal of the unmapped left_knee names the typo."""
    from dataclasses import replace

    smap = servo_map(J)
    typo = replace(smap, servos=tuple(replace(sv, joint="left_kne") if sv.joint == "left_knee" else sv
                                      for sv in smap.servos))
    refuse(sine_schedule(J), typo, "joint 'left_knee'", "not mapped", "[servos.left_kne]", "a typo for 'left_knee'?")


def test_mapped_joint_missing_from_schedule():
    e = refuse(sine_schedule(J[:3]), servo_map(J), "joint 'right_knee'", "not in the schedule")
    assert e.joint == "right_knee"


def test_duplicate_id():
    """Bad input (exit 2) naming the file when servos.toml is read; plan_playback still refuses a map
    built in code."""
    from dataclasses import replace

    from hw_export.errors import ServoMapError
    with pytest.raises(ServoMapError, match=r"my\.toml: servos\.b\.id: id 1 is already given to joint 'a'"):
        parse_servo_map({"servos": {"a": {"id": 1, "model": "XM430-W350"},
                                    "b": {"id": 1, "model": "XM430-W350"}}}, source="my.toml")
    smap = parse_servo_map({"servos": {"a": {"id": 1, "model": "XM430-W350"},
                                       "b": {"id": 2, "model": "XM430-W350"}}})
    smap = replace(smap, servos=(smap.servos[0], replace(smap.servos[1], id=1)))
    e = refuse(sine_schedule(("a", "b")), smap, "id 1", "'a'", "'b'")
    assert e.joint == "b" and e.servo_id == 1


def test_position_out_of_servo_range():
    s = with_col(sine_schedule(J), "pos", "left_knee", 37, 3.3)      # 180 deg - 189 deg < 0
    e = refuse(s, servo_map(J), "joint 'left_knee'", "frame 37", "outside the servo's range 0..4095")
    assert (e.joint, e.frame) == ("left_knee", 37)


def test_position_outside_joint_limits():
    smap = parse_servo_map({"servos": {j: {"id": i + 1, "model": "XM430-W350", "offset_deg": 180.0,
                                          "limits_rad": [-0.3, 0.3]} for i, j in enumerate(J)}})
    e = refuse(sine_schedule(J), smap, "joint 'left_hip'", "joint's limits")
    assert e.frame == int(np.argmax(np.abs(sine_schedule(J).pos[:, 0]) > 0.3))


def test_torque_over_stall():
    s = with_col(sine_schedule(J), "tau", "right_hip", 12, -4.5)
    e = refuse(s, servo_map(J), "joint 'right_hip'", "frame 12", "stall torque 4.1 N m")
    assert e.frame == 12


def test_velocity_over_max():
    s = with_col(sine_schedule(J), "vel", "right_knee", 80, 5.0)
    e = refuse(s, servo_map(J), "joint 'right_knee'", "frame 80", "maximum 4.817 rad/s")
    assert e.frame == 80


def test_position_step_faster_than_the_servo():
    s = sine_schedule(J)
    pos = s.pos.copy()
    pos[50:, 1] += 0.2                      # a 0.2 rad jump in 10 ms = 20 rad/s
    e = refuse(Schedule(**{**s.__dict__, "pos": pos}), servo_map(J), "joint 'left_knee'", "frame 50",
               "step from frame 49")
    assert e.frame == 50


def test_rate_mismatch_and_timing():
    refuse(sine_schedule(J, rate=100), servo_map(J, rate_hz=200), "100 Hz", "rate_hz = 200")
    twelve = tuple(f"j{i}" for i in range(12))
    refuse(sine_schedule(twelve, rate=400), servo_map(twelve, baudrate=57600, feedback_hz=400),
           "timing", "57600 baud")


def test_xl430_current_mode_refused_when_map_built_directly():
    smap = servo_map(J, model="XL430-W250")
    from dataclasses import replace
    refuse(sine_schedule(J), replace(smap, mode="current_position"), "XL430-W250 has no current control",
           "joint 'left_hip'")


@pytest.mark.timeout(20)
def test_bus_checks_ping_model_and_limits(fast_sdk):
    s = sine_schedule(J)
    smap = servo_map(J)
    plan = plan_playback(s, smap)
    xm, xl = get_model("XM430-W350"), get_model("XL430-W250")
    cases = [({1: xm, 2: xm, 3: xm}, "joint 'right_knee' (id 4", "no answer to PING"),
             ({1: xm, 2: xl, 3: xm, 4: xm}, "joint 'left_knee' (id 2", "model number 1060 (XL430-W250)")]
    for servos, who, what in cases:
        with MockBus(servos) as mb:
            err = _bus_refusal(mb, plan)
            assert who in err and what in err
            assert not any(mb.torque_enabled(i) for i in mb.ids)
    with MockBus({i: xm for i in (1, 2, 3, 4)}) as mb:
        mb.set_register(3, "max_position_limit", 2100)
        err = _bus_refusal(mb, plan)
        k = int(np.argmax(plan.goal_ticks[:, 2] > 2100))
        assert "joint 'right_hip'" in err and f"frame {k} " in err
        assert "Position Limits 0..2100" in err


@pytest.mark.timeout(20)
@pytest.mark.parametrize("level, words", [(1, "Status Return Level (register 68) is 1"),
                                          (0, "answers PING but not a READ of its Status Return Level")])
def test_a_servo_that_does_not_answer_every_instruction_is_refused_before_torque(fast_sdk, level, words):
    """Status Return Level 1 (replies to PING and READ only) or 0 (PING only): the player could not
    confirm torque on or off, so pre-flight names the servo and the register, and no torque is enabled."""
    plan = plan_playback(sine_schedule(J), servo_map(J))
    with MockBus({i: get_model("XM430-W350") for i in (1, 2, 3, 4)}) as mb:
        mb.set_register(3, "status_return_level", level)
        err = _bus_refusal(mb, plan)
        assert "joint 'right_hip' (id 3" in err and words in err
        assert "set it to 2" in err
        assert not any(mb.torque_enabled(i) for i in mb.ids)
