"""``make bench``: every benchmark, each in its own process, tables under bench/results/.

    .venv/bin/python -m bench.run_all [--quick]

--quick: a short SymPy limit, fewer sweep creatures; for a smoke run.
"""
from __future__ import annotations

import subprocess
import sys
import time

BENCHES = [
    ("dynamics (issue 3)", ["bench.bench_dynamics"], ["bench.bench_dynamics", "--quick"]),
    ("servo streaming (issue 5)", ["bench.bench_servo"], ["bench.bench_servo"]),
    ("Table 1 of the method (issue 7)", ["bench.table1"], ["bench.table1", "--only", "finger_runner", "--single"]),
    ("IPOPT and FATROP side by side (issue 13)", ["bench.solvers"], ["bench.solvers", "--quick"]),
    ("MUMPS orderings on the fine stage (issue 13)", ["bench.orderings"], ["bench.orderings", "--quick"]),
    ("random morphologies (issue 7)", ["bench.sweep"], ["bench.sweep", "--count", "6"]),
    ("default plans in MuJoCo under their feedback law (issue 11)", ["bench.physics"],
     ["bench.physics", "--only", "finger_runner", "--tasks", "cycle"]),
    ("design sweep throughput on Dask (issue 17)", ["bench.sweep_throughput"], ["bench.sweep_throughput", "--quick"]),
    ("servo prototype on simulated servos (issue 15)", ["bench.servo_sim"],
     ["bench.servo_sim", "--speeds", "0.3", "--nodes", "24"]),
    ("3d friction complementarity rows (issue 14)", ["bench.slip_rows"], ["bench.slip_rows", "--quick"]),
]


def main(argv=None) -> int:
    quick = "--quick" in (sys.argv[1:] if argv is None else argv)
    failed = []
    for title, full, short in BENCHES:
        args = short if quick else full
        print(f"\n##### {title}: python -m {' '.join(args)}", flush=True)
        t0 = time.monotonic()
        rc = subprocess.call([sys.executable, "-m", *args])
        print(f"##### {title}: exit {rc} after {time.monotonic() - t0:.0f} s", flush=True)
        if rc != 0:
            failed.append(title)
    if failed:
        print("benchmarks that failed: " + ", ".join(failed), file=sys.stderr)
        return 1
    print("\ntables written under bench/results/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
