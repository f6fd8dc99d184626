"""`gaitforge sweep`: the spec, its designs and keys, the results store and run_design, without Dask."""
from __future__ import annotations

import csv
import math

import pytest

from gaitforge import cli
from gaitforge.sweep.design import base_settings, build_variant, design_key, designs, grid_values
from gaitforge.sweep.run import prepare
from gaitforge.sweep.spec import RESULT_COLUMNS, load_spec
from gaitforge.sweep.errors import SweepSpecError
from gaitforge.sweep.store import ResultStore, parse_row, write_parquet
from gaitforge.sweep.task import run_design

PLAN = """character = "finger_runner"
[plan]
distance = 0.3
nodes = 20
integrator = "backward"
"""
GRID = PLAN + """
[[vary]]
name = "leg_scale"
kind = "scale_length"
links = ["left_upper", "left_lower", "right_upper", "right_lower"]
values = [0.9, 1.1]
[[vary]]
name = "payload"
kind = "payload"
link = "palm"
values = [0.0, 0.5]
"""


def write(tmp_path, text, name="spec.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_grid_is_the_product_in_spec_order(tmp_path):
    p = prepare(write(tmp_path, GRID))
    assert [d.values for d in p.designs] == [
        (("leg_scale", 0.9), ("payload", 0.0)), (("leg_scale", 0.9), ("payload", 0.5)),
        (("leg_scale", 1.1), ("payload", 0.0)), (("leg_scale", 1.1), ("payload", 0.5))]
    assert len({d.key for d in p.designs}) == 4
    assert p.settings.distance == 0.3 and p.settings.nodes == 20 and p.settings.integrator == "backward"
    assert p.settings.mu == 5.0            # the character's [planning] where the spec says nothing
    assert p.columns[:2] == ["leg_scale", "payload"] and p.columns[2:] == list(RESULT_COLUMNS)
    m, s = build_variant(p.base, p.settings, p.spec.varies, p.designs[3].values)
    assert m.total_mass == pytest.approx(p.base.total_mass + 4 * 0.3 * 0.1 + 0.5)
    assert design_key(m, s, False) == p.designs[3].key
    assert design_key(m, s, True) != p.designs[3].key       # a verified design is another design


def test_a_rerun_of_the_same_spec_gives_the_same_keys_and_a_changed_setting_other_keys(tmp_path):
    a = prepare(write(tmp_path, GRID))
    b = prepare(write(tmp_path, GRID, "again.toml"))
    c = prepare(write(tmp_path, GRID.replace("nodes = 20", "nodes = 21"), "other.toml"))
    assert [d.key for d in a.designs] == [d.key for d in b.designs]
    assert not {d.key for d in a.designs} & {d.key for d in c.designs}


def test_random_mode_draws_samples_within_ranges_reproducibly(tmp_path):
    text = 'mode = "random"\nsamples = 7\nseed = 3\n' + PLAN + """
[[vary]]
name = "leg"
kind = "scale_length"
range = [0.8, 1.2]
[[vary]]
name = "motor"
kind = "servo"
values = ["XM430-W350", "XM540-W270"]
"""
    spec = load_spec(write(tmp_path, text))
    vals = grid_values(spec)
    assert len(vals) == 7 and vals == grid_values(spec)
    assert all(0.8 <= dict(v)["leg"] <= 1.2 for v in vals)
    assert {dict(v)["motor"] for v in vals} <= {"XM430-W350", "XM540-W270"}
    p = prepare(write(tmp_path, text))
    m, _ = build_variant(p.base, p.settings, p.spec.varies, (("leg", 1.0), ("motor", "XM540-W270")))
    assert all(j.effort == pytest.approx(0.8 * 10.6) for j in m.joints)
    assert all(j.velocity == pytest.approx(0.9 * 30 * 2 * math.pi / 60) for j in m.joints)
    assert len(designs(p.spec, p.base, p.settings)) == 7


BAD = [
    ('kind = "payload"', 'kind = "wingspan"', "vary[1] (payload).kind", "'wingspan' is not one of"),
    ('link = "palm"', 'link = "hand"', "vary[1] (payload).link", "'hand' is not a link of finger_runner"),
    ('links = ["left_upper", "left_lower", "right_upper", "right_lower"]', 'links = ["left_upper", "left_shin"]',
     "vary[0] (leg_scale).links", "'left_shin' is not a link"),
    ("values = [0.0, 0.5]", "values = []", "vary[1] (payload).values", "non-empty"),
    ("values = [0.0, 0.5]", "values = [0.0, -0.5]", "vary[1] (payload).values[1]", ">= 0 kg"),
    ("values = [0.9, 1.1]", "values = [0.9, 0.9]", "vary[0] (leg_scale).values", "repeats"),
    ("values = [0.9, 1.1]", "range = [0.9, 1.1]", "vary[0] (leg_scale).range", "mode = \"random\""),
    ('link = "palm"', 'links = ["palm"]', "vary[1] (payload).links", "takes 'link'"),
    ('name = "payload"', 'name = "converged"', "vary[1] (converged).name", "results column"),
    ('name = "payload"', 'name = "leg_scale"', "vary[1] (leg_scale).name", "two [[vary]]"),
    ("nodes = 20", "nodes = 2", "plan", "--nodes 2"),
    ("nodes = 20", "nodes = 20.5", "plan.nodes", "not an integer"),
    ("nodes = 20", "wobble = 1", "plan.wobble", "unknown plan setting"),
    ('integrator = "backward"', 'integrator = "rk99"', "plan", "--integrator 'rk99'"),
    ('character = "finger_runner"', 'character = "finger_runer"', "finger_runer", "bundled"),
    ('character = "finger_runner"', 'characters = "finger_runner"', "characters", "unknown key"),
    ('kind = "payload"\nlink = "palm"\nvalues = [0.0, 0.5]', 'kind = "speed"\nvalues = [0.5]', "vary[1] (payload).kind",
     "plan.task = \"cycle\""),
    ('kind = "payload"\nlink = "palm"\nvalues = [0.0, 0.5]', 'kind = "servo"\nvalues = ["XM999"]',
     "vary[1] (payload).values[0]", "not a servo model"),
    ('kind = "payload"\nlink = "palm"\nvalues = [0.0, 0.5]', 'kind = "effort_scale"\njoints = ["left_elbow"]\nvalues = [1.0]',
     "vary[1] (payload).joints",
     "'left_elbow' is not a moving joint"),
]


@pytest.mark.parametrize("old, new, field, text", BAD, ids=[b[2] + ":" + b[3][:12] for b in BAD])
def test_a_bad_spec_is_one_line_naming_the_field(tmp_path, capsys, old, new, field, text):
    assert old in GRID
    spec = write(tmp_path, GRID.replace(old, new, 1))
    rc = cli.main(["sweep", str(spec), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    assert field in err and text in err, err
    assert not (tmp_path / "out").exists()         # nothing written for a spec that cannot run


@pytest.mark.parametrize("extra, field", [
    ("", "vary"), ('map = ["leg_scale", "mass"]', "map"), ('mode = "lattice"', "mode"), ("samples = 3", "samples"),
    ('verify = "yes"', "verify")])
def test_more_bad_specs(tmp_path, capsys, extra, field):
    text = (PLAN if extra == "" else extra + "\n" + GRID)
    rc = cli.main(["sweep", str(write(tmp_path, text)), "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and f": {field}:" in err, err


def test_random_mode_needs_samples_and_workers_go_with_a_local_cluster_only(tmp_path, capsys):
    rc = cli.main(["sweep", str(write(tmp_path, 'mode = "random"\n' + GRID)), "--out", str(tmp_path / "o")])
    assert rc == 2 and "samples" in capsys.readouterr().err
    rc = cli.main(["sweep", str(write(tmp_path, GRID)), "--out", str(tmp_path / "o"), "--workers", "2",
                   "--scheduler", "tcp://127.0.0.1:1"])
    assert rc == 2 and "--workers" in capsys.readouterr().err


def test_results_of_another_sweep_are_refused_and_kept(tmp_path, capsys):
    out = tmp_path / "out"
    out.mkdir()
    old = "mu,converged\n2.0,true\n"
    (out / "results.csv").write_text(old)
    rc = cli.main(["sweep", str(write(tmp_path, GRID)), "--out", str(out)])
    err = capsys.readouterr().err
    assert rc == 2 and "another sweep" in err and "use another --out" in err
    assert (out / "results.csv").read_text() == old


def test_an_unreachable_scheduler_is_one_line(tmp_path, capsys):
    dask = pytest.importorskip("dask")
    pytest.importorskip("distributed")   # its defaults loaded first: config.set's exit would drop them all
    with dask.config.set({"distributed.comm.timeouts.connect": "2s"}):
        rc = cli.main(["sweep", str(write(tmp_path, GRID)), "--out", str(tmp_path / "o"), "--scheduler",
                       "tcp://127.0.0.1:9"])
    err = capsys.readouterr().err.strip()
    assert rc == 2 and len(err.splitlines()) == 1 and "cannot connect" in err, err
    assert not (tmp_path / "o").exists()


def test_store_drops_a_row_cut_short_and_keeps_finished_ones(tmp_path):
    cols = ["mu"] + list(RESULT_COLUMNS)
    with ResultStore(tmp_path, cols) as st:
        st.add("k1", {"mu": 1.0, "converged": True, "plan_dir": "plans/k1", "design": "k1", "reason": "a, \"b\""},
               [("report.json", b"{}"), ("character/x.toml", b"x")])
    with open(tmp_path / "results.csv", "a") as f:
        f.write("2.0,true,1.5,0.3")                 # a kill in the middle of a line
    with ResultStore(tmp_path, cols) as st:
        assert st.done_keys() == {"k1"}
        st.add("k2", {"mu": 2.0, "converged": False, "plan_dir": "plans/k2", "design": "k2", "reason": "refused"}, [])
        rows = st.rows()
    assert [r["design"] for r in rows] == ["k1", "k2"] and rows[0]["reason"] == 'a, "b"'
    assert (tmp_path / "plans/k1/character/x.toml").read_bytes() == b"x"
    typed = [parse_row(r, {"mu"}) for r in rows]
    assert typed[0]["converged"] is True and typed[1]["converged"] is False and typed[0]["verified"] is None
    assert math.isnan(typed[1]["cost_of_transport"])
    pq = pytest.importorskip("pyarrow.parquet")
    assert write_parquet(typed, tmp_path / "r.parquet", cols, set())
    back = pq.read_table(tmp_path / "r.parquet").to_pylist()
    assert [r["mu"] for r in back] == [1.0, 2.0] and back[0]["converged"] is True and back[1]["verified"] is None


def test_store_plans_again_a_row_whose_verification_did_not_run_and_sets_aside_another_specs_rows(tmp_path):
    """A row whose replay could not run (a worker without MuJoCo) is not finished: it is not in done_keys
    and its new row replaces it; one whose replay failed otherwise is finished. Rows of designs the spec no longer has move to results-earlier.csv,
    nothing lost."""
    from gaitforge.sweep.store import done_keys

    cols = ["mu"] + list(RESULT_COLUMNS)
    with ResultStore(tmp_path, cols) as st:
        st.add("k1", {"mu": 1.0, "converged": True, "plan_dir": "plans/k1", "design": "k1", "verified": False,
                      "reason": "verify unavailable: replay needs MuJoCo: pip install 'gaitforge[sim]'"}, [("report.json", b"{}")])
        st.add("old", {"mu": 9.0, "converged": True, "plan_dir": "plans/old", "design": "old"}, [])
        st.add("bad", {"mu": 3.0, "converged": True, "plan_dir": "plans/bad", "design": "bad", "verified": False,
                       "reason": "verify error: ReplayModelError: no geometry"}, [])
        assert st.done_keys() == {"old", "bad"}
    assert done_keys(tmp_path) == {"old", "bad"}
    with ResultStore(tmp_path, cols) as st:
        assert st.set_aside({"k1", "k2", "bad"}) == 1
        st.add("k1", {"mu": 1.0, "converged": True, "plan_dir": "plans/k1", "design": "k1", "verified": True}, [])
        rows = st.rows()
    assert [(r["design"], r["verified"]) for r in rows] == [("bad", "false"), ("k1", "true")]
    with open(tmp_path / "results-earlier.csv", newline="") as f:
        earlier = list(csv.DictReader(f))
    assert [r["design"] for r in earlier] == ["old"] and earlier[0]["mu"] == "9.0"
    assert (tmp_path / "plans/old").is_dir()


def test_one_store_per_folder(tmp_path):
    from gaitforge.sweep.errors import SweepResultsError

    cols = ["mu"] + list(RESULT_COLUMNS)
    with ResultStore(tmp_path, cols):
        with pytest.raises(SweepResultsError, match="another sweep is writing"):
            ResultStore(tmp_path, cols)


def _task(p, i, **settings):
    from dataclasses import replace

    t = p.task(p.designs[i])
    if settings:
        s = t.settings.with_(**settings)
        m, s2 = build_variant(p.base, s, p.spec.varies, t.values)
        t = replace(t, settings=s, key=design_key(m, s2, t.verify), plan_dir=f"plans/{design_key(m, s2, t.verify)}")
    return t


def test_run_design_is_a_row_and_a_plan_folder_and_is_repeatable(tmp_path):
    p = prepare(write(tmp_path, GRID))
    t = _task(p, 1)
    a, b = run_design(t, worker="here"), run_design(t, worker="here")
    ra, rb = dict(a.row), dict(b.row)
    assert ra["converged"] is True and ra["reason"] == "" and ra["worker"] == "here"
    assert ra["design"] == t.key and ra["plan_dir"] == f"plans/{t.key}"
    assert 0 < ra["peak_torque_ratio"] <= p.settings.effort_fraction + 1e-6
    assert ra["distance_m"] >= 0.3 - 1e-6 and ra["mass_kg"] == pytest.approx(p.base.total_mass + 0.5 - 4 * 0.3 * 0.1)
    names = dict(a.files)
    assert {"trajectory.npz", "report.json", "gains.npz", "character/finger_runner.toml",
            "character/finger_runner.urdf"} <= set(names)
    same = {k: v for k, v in ra.items() if k != "solve_s"}
    assert same == {k: v for k, v in rb.items() if k != "solve_s"}     # pure: the same task, the same row


def test_run_design_turns_failures_into_rows(tmp_path):
    p = prepare(write(tmp_path, GRID))
    r = dict(run_design(_task(p, 0, max_iter=3), worker="").row)
    assert r["converged"] is False and r["reason"].startswith("IPOPT: Maximum_Iterations_Exceeded"), r
    r = dict(run_design(_task(p, 0, mu=0.1), worker="").row)       # friction cannot give 0.3 m in 0.4 s
    assert r["converged"] is False and r["reason"].startswith("refused: --distance 0.3 m is beyond what friction"), r
    assert math.isnan(r["cost_of_transport"])


@pytest.mark.mujoco
def test_run_design_verifies_in_mujoco_when_asked(tmp_path):
    p = prepare(write(tmp_path, "verify = true\n" + GRID))
    res = run_design(p.task(p.designs[0]), worker="")
    r = dict(res.row)
    assert r["converged"] is True and isinstance(r["verified"], bool)
    assert "verify.json" in dict(res.files)
    assert (r["reason"] == "") == r["verified"]


def test_base_settings_cycle_defaults_to_40_nodes(tmp_path):
    spec = load_spec(write(tmp_path, PLAN.replace("distance = 0.3\nnodes = 20\n", 'task = "cycle"\n')
                           + '[[vary]]\nname = "v"\nkind = "speed"\nvalues = [0.5, 1.0]\n'))
    from urdf_io import load_character

    s = base_settings(spec, load_character("finger_runner"))
    assert s.task == "cycle" and s.nodes == 40


def test_base_settings_take_the_loading_rate_as_the_command_line_does(tmp_path):
    """The character's 60 bw/s by default; [plan] max_loading_rate = 0 is no limit (TOML has no null);
    solver = "fatrop" drops it unless given (FATROP cannot hold its rows)."""
    from urdf_io import load_character

    m = load_character("finger_runner")
    vary = "[[vary]]\nname = \"v\"\nkind = \"mu\"\nvalues = [0.5, 1.0]\n"
    assert base_settings(load_spec(write(tmp_path, PLAN + vary)), m).max_loading_rate == 60.0
    assert base_settings(load_spec(write(tmp_path, PLAN + "max_loading_rate = 0\n" + vary)), m).max_loading_rate is None
    assert base_settings(load_spec(write(tmp_path, PLAN + "max_loading_rate = 45\n" + vary)), m).max_loading_rate == 45
    s = base_settings(load_spec(write(tmp_path, PLAN.replace('"backward"', '"radau3"') + 'solver = "fatrop"\n' + vary)), m)
    assert s.solver == "fatrop" and s.max_loading_rate is None


def test_csv_header_is_the_contract(tmp_path):
    cols = ["leg_scale", "payload"] + list(RESULT_COLUMNS)
    with ResultStore(tmp_path, cols):
        pass
    with open(tmp_path / "results.csv") as f:
        header = next(csv.reader(f))
    assert header[:10] == ["leg_scale", "payload", "converged", "solve_s", "cost_of_transport", "peak_torque_ratio",
                           "peak_grf_bw", "verified", "worker", "plan_dir"]


def test_the_readme_spec_is_valid():
    from pathlib import Path

    p = prepare(Path(__file__).resolve().parents[1] / "docs" / "sweep_finger_runner.toml")
    assert len(p.designs) == 9 and p.spec.verify and p.spec.map_axes == ("leg_scale", "payload_kg")


def test_base_settings_take_the_characters_terrain_and_speed_limit(tmp_path):
    """As `gaitforge plan`: the character file's terrain and max_froude; nodes grow to fit the limit unless
    [plan] gives them (then the limit is dropped when they are too few)."""
    from planner.plan import reach_nodes
    from urdf_io import load_character
    from urdf_io.character import characters_dir

    src = characters_dir() / "finger_runner"
    (tmp_path / "fr.urdf").write_text((src / "finger_runner.urdf").read_text())
    text = (src / "finger_runner.toml").read_text().replace('"finger_runner.urdf"', '"fr.urdf"')
    text = text.replace("[planning]", '[planning]\nterrain = { kind = "slope", angle = 10.0, x0 = 0.2 }\nmax_froude = 0.2', 1)
    (tmp_path / "fr.toml").write_text(text)
    m = load_character(tmp_path / "fr.toml")
    vary = '[[vary]]\nname = "v"\nkind = "mu"\nvalues = [1.0, 2.0]\n'
    grown = base_settings(load_spec(write(tmp_path, 'character = "fr.toml"\n[plan]\ndistance = 8.0\n' + vary)), m)
    assert grown.terrain.kind == "slope" and grown.max_froude == 0.2
    assert grown.nodes == reach_nodes(m, grown) > m.planning.nodes
    fixed = base_settings(load_spec(write(tmp_path, 'character = "fr.toml"\n[plan]\ndistance = 2.0\nnodes = 20\n'
                                          + vary)), m)
    assert fixed.nodes == 20 and fixed.max_froude is None and fixed.terrain.kind == "slope"
    # a limit that needs more nodes than plan grows unasked is refused, as by gaitforge plan, naming the way out
    with pytest.raises(SweepSpecError, match=r"plan: .*needs \d+ nodes.*max_froude = 0"):
        base_settings(load_spec(write(tmp_path, 'character = "fr.toml"\n[plan]\ndistance = 400.0\n' + vary)), m)
    free = base_settings(load_spec(write(tmp_path, 'character = "fr.toml"\n[plan]\ndistance = 400.0\nmax_froude = 0\n'
                                         + vary)), m)
    assert free.max_froude is None and free.nodes == m.planning.nodes
