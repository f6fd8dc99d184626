"""`gaitforge sweep` on real Dask clusters: a LocalCluster against the same plans run directly, a
separately started `dask scheduler` with two `dask worker` processes of which one is killed mid-sweep,
and a sweep interrupted with Ctrl-C that resumes without re-planning what it finished."""
from __future__ import annotations

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

pytest.importorskip("distributed")

from gaitforge.sweep.design import build_variant  # noqa: E402
from gaitforge.sweep.run import prepare, run_sweep  # noqa: E402
from planner.plan import plan  # noqa: E402
from tests.test_sweep_spec import GRID, PLAN  # noqa: E402

pytestmark = [pytest.mark.dask, pytest.mark.timeout(300)]
BIN = Path(sys.executable).parent


def rows(out: Path) -> list[dict]:
    with open(out / "results.csv", newline="") as f:
        return list(csv.DictReader(f))


def _restore_sigint():
    signal.signal(signal.SIGINT, signal.SIG_DFL)     # a background shell may have set it to ignored


def _popen(args, cwd, **kw):
    """A child in its own process group (so that a kill reaches it and its children, and nothing else)."""
    return subprocess.Popen([str(a) for a in args], cwd=cwd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, start_new_session=True, preexec_fn=_restore_sigint, **kw)


def _end(p: subprocess.Popen, sig=signal.SIGTERM) -> None:
    if p.poll() is None:
        try:
            os.killpg(p.pid, sig)
        except ProcessLookupError:
            pass
    try:
        p.communicate(timeout=30)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.communicate()


def _wait(cond, timeout, what):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        v = cond()
        if v:
            return v
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


def test_a_2x2_sweep_on_a_local_cluster_of_2_workers_gives_the_rows_of_the_4_plans_run_directly(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(GRID)
    p = prepare(spec)
    lines = []
    o = run_sweep(p, tmp_path / "out", workers=2, progress=False, echo=lines.append, dashboard_address=":0")
    assert (o.total, o.planned, o.skipped, o.lost, o.interrupted) == (4, 4, 0, (), False)
    assert any("dashboard http://" in s for s in lines), lines
    got = {r["design"]: r for r in rows(tmp_path / "out")}
    assert len(got) == 4
    for d in p.designs:
        m, s = build_variant(p.base, p.settings, p.spec.varies, d.values)
        direct = plan(m, s, tmp_path / "direct" / d.key, quiet=True)
        r = got[d.key]
        assert float(r["leg_scale"]) == dict(d.values)["leg_scale"] and float(r["payload"]) == dict(d.values)["payload"]
        assert r["converged"] == ("true" if direct.converged else "false")
        assert int(r["iterations"]) == direct.report["iterations"]
        assert float(r["cost_of_transport"]) == pytest.approx(direct.report["cost_of_transport"], rel=1e-6)
        assert float(r["peak_grf_bw"]) == pytest.approx(direct.report["loads"]["peak_normal_bw"], rel=1e-6)
        assert r["worker"].startswith("tcp://")
        rep = json.loads((tmp_path / "out" / r["plan_dir"] / "report.json").read_text())
        assert rep["iterations"] == direct.report["iterations"]
        if dict(d.values)["leg_scale"] != 1.0:  # a scaled design exports as itself, not as its base character
            from gaitforge.cli import main

            assert main(["export", str(tmp_path / "out" / r["plan_dir"]), "--out", str(tmp_path / f"{d.key}.bvh")]) == 0
    for f in ("cost_of_transport.png", "map.png"):
        assert (tmp_path / "out" / f).stat().st_size > 5000
    pq = pytest.importorskip("pyarrow.parquet")
    t = pq.read_table(tmp_path / "out" / "results.parquet").to_pylist()
    assert sorted(r["design"] for r in t) == sorted(got)


def test_a_sweep_on_a_dask_scheduler_survives_a_killed_worker(tmp_path):
    """`dask scheduler` + two `dask worker --nthreads 1`; worker A is killed (SIGKILL, nanny and all) while
    it plans a design, after it has finished one; the scheduler re-runs A's design on B."""
    from distributed import Client

    spec = tmp_path / "spec.toml"
    spec.write_text(PLAN.replace("nodes = 20", "nodes = 30") + """
[[vary]]
name = "mu"
kind = "mu"
values = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
""")
    sched_file = tmp_path / "scheduler.json"
    procs = [_popen([BIN / "dask", "scheduler", "--host", "127.0.0.1", "--port", "0", "--dashboard-address", ":0",
                     "--scheduler-file", sched_file], tmp_path)]
    try:
        _wait(lambda: sched_file.exists() and sched_file.stat().st_size > 0, 60, "the scheduler")
        addr = json.loads(sched_file.read_text())["address"]
        for name in ("A", "B"):
            procs.append(_popen([BIN / "dask", "worker", addr, "--nthreads", "1", "--nworkers", "1", "--name", name,
                                 "--no-dashboard"], tmp_path))
        with Client(addr, timeout="30s") as client:
            client.wait_for_workers(2, timeout=60)
            by_name = {w["name"]: a for a, w in client.scheduler_info()["workers"].items()}
            sweep = _popen([BIN / "gaitforge", "sweep", spec, "--out", tmp_path / "out", "--scheduler", addr, "--quiet"],
                           tmp_path)
            out = tmp_path / "out"

            def a_done_and_busy():
                done = out / "results.csv"
                if not done.exists() or not any(r["worker"] == by_name["A"] for r in rows(out)):
                    return None
                busy = client.processing().get(by_name["A"], ())
                return list(busy) or None

            busy = _wait(a_done_and_busy, 180, "worker A to finish one design and start another")
            os.killpg(procs[1].pid, signal.SIGKILL)
            n_at_kill = len(rows(out))
            o, e = sweep.communicate(timeout=240)
        assert sweep.returncode == 0, o[-2000:] + e[-2000:]
        got = rows(out)
        assert n_at_kill < 6 and len(got) == 6 and len({r["design"] for r in got}) == 6
        assert sorted(float(r["mu"]) for r in got) == [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]
        assert {r["worker"] for r in got} == {by_name["A"], by_name["B"]}
        killed = {str(k)[len("design-"):] for k in busy}
        redone = [r for r in got if r["design"] in killed]
        assert redone and all(r["worker"] == by_name["B"] for r in redone), (busy, got)
        assert all((out / r["plan_dir"] / "trajectory.npz").is_file() for r in got)
    finally:
        for p in reversed(procs):
            _end(p)


def test_an_interrupted_sweep_resumes_without_replanning_finished_designs(tmp_path):
    spec = tmp_path / "spec.toml"
    spec.write_text(PLAN + """
[[vary]]
name = "mu"
kind = "mu"
values = [0.1, 1.0, 2.0, 3.0, 4.0]
""")
    out = tmp_path / "out"
    sweep = _popen([BIN / "gaitforge", "sweep", spec, "--out", out, "--workers", "1"], tmp_path)
    try:
        _wait(lambda: (out / "results.csv").exists() and len(rows(out)) >= 2, 120, "two rows")
        os.killpg(sweep.pid, signal.SIGINT)                 # Ctrl-C at the terminal
        o, e = sweep.communicate(timeout=60)
    finally:
        _end(sweep)
    assert sweep.returncode == 4, o + e
    assert "run the same command again" in e and "Traceback" not in e
    first = rows(out)
    assert 2 <= len(first) < 5
    refused = [r for r in first + [] if r["mu"] == "0.1"]
    stamps = {r["design"]: (out / r["plan_dir"] / "report.json").stat().st_mtime_ns
              for r in first if (out / r["plan_dir"] / "report.json").exists()}
    r = subprocess.run([BIN / "gaitforge", "sweep", spec, "--out", out, "--workers", "1", "--quiet"], cwd=tmp_path,
                       capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout + r.stderr
    assert f"{len(first)} already in" in r.stdout and f"{5 - len(first)} to plan" in r.stdout
    assert r.stdout.count("] mu=") == 5 - len(first)           # one line per design planned now
    final = rows(out)
    assert len(final) == 5 and len({x["design"] for x in final}) == 5
    assert final[:len(first)] == first                        # the finished rows, untouched
    for key, t in stamps.items():
        assert (out / f"plans/{key}/report.json").stat().st_mtime_ns == t
    bad = [x for x in final if x["mu"] == "0.1"]
    assert len(bad) == 1 and bad[0]["converged"] == "false" and bad[0]["reason"].startswith("refused:")
    assert all(x["converged"] == "true" for x in final if x["mu"] != "0.1")
    assert refused == [] or refused == bad
