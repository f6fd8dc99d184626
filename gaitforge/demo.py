"""``make demo``: the main job on a bundled character, end to end, and a servo-built prototype.

1. load the Finger Runner and print its model; 2. plan the method's task, 8 m from rest, within the
default speed limit (a Froude number of 0.4: 316 nodes instead of the method's 150; bench/NOTES.md,
twelfth session); 3. verify it in MuJoCo under its feedback law, also with model error (masses +-10%,
friction, weaker motors, a push), and animate it beside its replay (GIF); 4. plan a loopable gait cycle within its servos' limits (the 8 m
run needs more torque and speed than Dynamixel servos have, and pre-flight would rightly refuse it),
with its feedback law; 5. verify that cycle the same way: the demo stops if either does not verify;
6. animate the cycle beside its MuJoCo replay (GIF). The servo part is the prototype built from
servos, ``servo_quad`` (eight XM430-W350, 1.5 kg): 7. plan its walking cycle within the servos'
torque-speed lines, with their gear armature; 8. resample it to a 100 Hz schedule, looped ten times;
9. play it on an emulated Dynamixel bus whose servos drive a MuJoCo model of the robot (the real
dynamixel_sdk over a pseudo-terminal, the actuator model between goal and torque) and print the
playback summary and what the simulated robot did (distance, falls, current and heat per servo, an
animation).
"""
from __future__ import annotations

import sys
from pathlib import Path

from gaitforge import exitcodes
from gaitforge.cli import main as cli
from urdf_io import characters_dir


def main(argv: list[str] | None = None) -> int:
    name = (argv or sys.argv[1:] or ["finger_runner"])[0]
    out = Path("runs") / "demo"
    servos = str(characters_dir() / name / "servos.toml")
    quad = out / "servo_quad"
    quad_servos = str(characters_dir() / "servo_quad" / "servos.toml")
    steps = [
        ("model", ["info", name]),
        ("plan: the method's task, 8 m from rest, within the default speed limit (Froude 0.4)",
         ["plan", name, "--out", str(out / "reach")]),
        ("verify: the 8 m run in MuJoCo under its feedback law, also with model error",
         ["verify", str(out / "reach"), "--perturb", "--json", str(out / "reach" / "verify.json")]),
        ("animate: the 8 m run beside its MuJoCo replay",
         ["animate", str(out / "reach"), "--replay", "--out", str(out / "reach" / "animation.gif"), "--quiet"]),
        ("plan: a loopable gait cycle within the servos' torque and speed limits",
         ["plan", name, "--cycle", "--speed", "0.4", "--servos", servos, "--out", str(out / "cycle")]),
        ("verify: the cycle in MuJoCo under its feedback law, also with model error",
         ["verify", str(out / "cycle"), "--perturb", "--json", str(out / "cycle" / "verify.json")]),
        ("animate: the cycle beside its MuJoCo replay",
         ["animate", str(out / "cycle"), "--replay", "--out", str(out / "cycle" / "animation.gif"), "--quiet"]),
        ("servo prototype: servo_quad's walking cycle within its XM430s' torque-speed lines",
         ["plan", "servo_quad", "--cycle", "--servos", quad_servos, "--out", str(quad)]),
        ("schedule: 100 Hz, the cycle looped 10 times",
         ["schedule", str(quad / "trajectory.npz"), "--rate", "100", "--loops", "10",
          "--out", str(quad / "schedule.csv")]),
        ("play on simulated servos (real dynamixel_sdk, emulated XM430s driving servo_quad in MuJoCo)",
         ["play", str(quad / "schedule.csv"), "--servos", quad_servos, "--sim", "--plan", str(quad),
          "--realtime", "--log", str(quad / "playback.csv")]),
    ]
    for title, argv_ in steps:
        print(f"\n=== {title}: gaitforge {' '.join(argv_)}", flush=True)
        rc = cli(argv_)
        if rc != exitcodes.OK:
            print(f"demo: step '{title}' failed with exit code {rc}", file=sys.stderr)
            return rc
    print(f"\ndemo: done; outputs in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
