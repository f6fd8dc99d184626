"""``make demo``: the main job on a bundled character, end to end.

1. load the Finger Runner and print its model; 2. plan the method's task (8 m from rest, 150 nodes);
3. plan a loopable gait cycle within its servos' limits (the 8 m sprint needs more torque and speed
than Dynamixel servos have, and pre-flight would rightly refuse it), with its feedback law; 4. verify
that cycle in MuJoCo under its feedback law, also with model error (masses +-10%, friction, weaker
motors, a push): the demo stops if it does not verify; 5. animate it beside its MuJoCo replay (GIF);
6. resample it to a 100 Hz schedule, looped three times; 7. play it on an emulated Dynamixel bus (the
real dynamixel_sdk over a pseudo-terminal) and print the playback summary.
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
    steps = [
        ("model", ["info", name]),
        ("plan: the method's task (8 m from rest, 150 nodes)", ["plan", name, "--out", str(out / "reach")]),
        ("plan: a loopable gait cycle within the servos' torque and speed limits",
         ["plan", name, "--cycle", "--speed", "0.4", "--servos", servos, "--out", str(out / "cycle")]),
        ("verify: the cycle in MuJoCo under its feedback law, also with model error",
         ["verify", str(out / "cycle"), "--perturb", "--json", str(out / "cycle" / "verify.json")]),
        ("animate: the cycle beside its MuJoCo replay",
         ["animate", str(out / "cycle"), "--replay", "--out", str(out / "cycle" / "animation.gif"), "--quiet"]),
        ("schedule: 100 Hz, the cycle looped 3 times",
         ["schedule", str(out / "cycle" / "trajectory.npz"), "--rate", "100", "--loops", "3",
          "--out", str(out / "schedule.csv")]),
        ("play on the mock bus (real dynamixel_sdk, emulated XM430s)",
         ["play", str(out / "schedule.csv"), "--servos", servos, "--mock", "--log", str(out / "playback.csv")]),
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
