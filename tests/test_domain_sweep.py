"""Sampled sweeps end to end: domain units on the local pool and a Dask LocalCluster (the
same bytes), reuse on a rerun, a damaged unit recomputed, the CLI's summary, a sampled
field."""

import json
import subprocess
import sys

import pandas as pd
import pytest

from vsreplay.sweeps.run import read_sweep, run_sweep, verify_sweep
from vsreplay.sweeps.spec import load_sweep_spec

SPEC = """
name = "domain-small"
scenario = "tetrahedron-table1"
laws = ["ibvs", "pbvs"]
servo = {{ set = ["control.stall_time_s=2.0", "control.max_steps=600"] }}
samples = 8
sample_seed = 3
trials_per_unit = 3
{extra}
[[sample]]
quantity = "rotation_deg"
uniform = [0.0, 60.0]

[[sample]]
quantity = "distance_m"
uniform = [0.35, 0.9]
"""


def _spec(folder, extra=""):
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "domain.toml"
    path.write_text(SPEC.format(extra=extra))
    return path


@pytest.fixture(scope="module")
def local(tmp_path_factory):
    root = tmp_path_factory.mktemp("domain")
    spec, base = load_sweep_spec(_spec(root))
    doc = run_sweep(spec, base, root / "local", workers=2)
    return spec, base, root, doc


def test_every_trial_is_a_row_with_its_draws_and_outcome(local):
    _, _, root, doc = local
    assert doc["counts"] == {"computed": 6}            # 2 laws x ceil(8 / 3) units
    df = pd.read_parquet(root / "local" / "domain_results.parquet")
    assert len(df) == 16 and sorted(set(df["law"])) == ["ibvs", "pbvs"]
    assert list(df.columns[:6]) == ["sequence", "seed", "condition", "law", "source",
                                    "sample"]
    assert (df["condition"] == df["law"]).all() and (df["source"] == "truth").all()
    for law in ("ibvs", "pbvs"):                       # the same poses for both laws
        g = df[df["law"] == law].sort_values("sample")
        assert list(g["sample"]) == list(range(8))
        assert g["sample:rotation_deg"].between(0.0, 60.0).all()
    a, b = (df[df["law"] == law].sort_values("sample") for law in ("ibvs", "pbvs"))
    assert a["sample:rotation_deg"].tolist() == b["sample:rotation_deg"].tolist()
    # the initial pose's offset from the desired one is the drawn angle (about the target)
    assert (df["initial_rotation_deg"] - df["sample:rotation_deg"]).abs().max() < 1e-9
    assert set(df["outcome"]) <= {"converged", "out_of_view", "starts_out_of_view",
                                  "joint_limit", "local_minimum", "diverged", "step_cap"}
    stats = doc["domain_statistics"]
    for law in ("ibvs", "pbvs"):
        g = df[df["law"] == law]
        counted = g[~g["outcome"].isin(["unreachable", "starts_out_of_view"])]
        s = stats["laws"][law]["success"]
        assert (s["n"], s["successes"]) == (len(counted),
                                            int((counted["outcome"] == "converged").sum()))
    assert [(p["a"], p["b"]) for p in stats["pairs"]] == [("ibvs", "pbvs")]
    assert set(stats["bins"]) >= {"initial_rotation_deg", "initial_distance_m",
                                  "sample:rotation_deg", "sample:distance_m"}


def test_a_rerun_reuses_every_unit_and_writes_the_same_bytes(local, tmp_path):
    spec, base, root, _ = local
    before = (root / "local" / "domain_results.parquet").read_bytes()
    doc = run_sweep(spec, base, root / "local", workers=1)
    assert doc["counts"] == {"reused": 6}
    assert (root / "local" / "domain_results.parquet").read_bytes() == before
    assert all(p is None for _, _, p in verify_sweep(spec, base, root / "local"))


def test_laws_on_several_sources_are_conditions_on_the_same_poses(tmp_path):
    path = _spec(tmp_path)
    text = path.read_text().replace("samples = 8", "samples = 5").replace(
        'servo = { set', 'servo = { sources = ["truth", "noise:gaussian"], set')
    path.write_text(text)
    spec, base = load_sweep_spec(path)
    doc = run_sweep(spec, base, tmp_path / "out", workers=2)
    df = pd.read_parquet(tmp_path / "out" / "domain_results.parquet")
    conds = ["ibvs @ truth", "ibvs @ noise:gaussian", "pbvs @ truth", "pbvs @ noise:gaussian"]
    assert list(doc["domain_statistics"]["laws"]) == conds
    assert sorted(set(df["condition"])) == sorted(conds) and len(df) == 20
    noisy = df[df["source"] == "noise:gaussian"]
    exact = df[df["source"] == "truth"]
    # the same initial poses under both sources; truth never moves a converged trial's
    # final pose off by more than noise does (1 px noise: the error floor above 0)
    assert noisy["sample:rotation_deg"].tolist() == exact["sample:rotation_deg"].tolist()
    assert noisy["final_position_error_mm"].median() > exact["final_position_error_mm"].median()
    pairs = {(p["a"], p["b"]) for p in doc["domain_statistics"]["pairs"]}
    assert ("ibvs @ truth", "ibvs @ noise:gaussian") in pairs


def test_a_dask_local_cluster_gives_the_same_bytes(local, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec, base, root, _ = local
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        doc = run_sweep(spec, base, tmp_path / "dask", scheduler=client)
    assert doc["counts"] == {"computed": 6}
    assert (tmp_path / "dask" / "domain_results.parquet").read_bytes() == \
        (root / "local" / "domain_results.parquet").read_bytes()
    assert json.loads((tmp_path / "dask" / "sweep.json").read_text())[
        "domain_statistics"] == json.loads((root / "local" / "sweep.json").read_text())[
        "domain_statistics"]


def test_a_damaged_unit_is_recomputed_and_said_so(local, tmp_path):
    import shutil

    spec, base, root, _ = local
    out = tmp_path / "copy"
    shutil.copytree(root / "local", out)
    unit = sorted(p for p in (out / "units" / "domain").iterdir()
                  if not p.name.startswith("."))[0]
    df = pd.read_parquet(unit / "trials.parquet")
    df.loc[0, "outcome"] = "converged" if df.loc[0, "outcome"] != "converged" else "diverged"
    df.to_parquet(unit / "trials.parquet", index=False)
    bad = [(k, p) for kind, k, p in verify_sweep(spec, base, out) if p]
    assert bad == [(unit.name, bad[0][1])] and "trials.parquet" in bad[0][1]
    doc = run_sweep(spec, base, out, workers=1)
    assert doc["counts"] == {"recomputed": 1, "reused": 5}
    assert (out / "domain_results.parquet").read_bytes() == \
        (root / "local" / "domain_results.parquet").read_bytes()


def test_the_cli_says_each_laws_rate_and_a_sampled_field_reaches_the_trials(tmp_path):
    from vsreplay.servo.domain import TrialRunner
    from vsreplay.servo.spec import load_servo_spec, pose_matrix
    from vsreplay.synth.spec import Pose

    path = _spec(tmp_path)
    text = path.read_text().replace("samples = 8", "samples = 4").replace(
        'laws = ["ibvs", "pbvs"]', 'laws = ["ibvs"]')
    path.write_text(text + '\n[[sample]]\npath = "control.gain"\nvalues = [0.25, 2.0]\n')
    proc = subprocess.run([sys.executable, "-m", "vsreplay.cli", "sweep", str(path), "--out",
                           str(tmp_path / "out"), "--workers", "1"], capture_output=True,
                          text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "2 domain units (4 servo trials, about 0.0 min)" in proc.stdout
    df = pd.read_parquet(tmp_path / "out" / "domain_results.parquet")
    n = int((df["outcome"] == "converged").sum())
    assert f"  ibvs: {n} of " in proc.stdout and "Clopper-Pearson" in proc.stdout
    assert set(df["sample:control.gain"]) <= {0.25, 2.0}
    # each trial ran with its drawn gain: run again by hand with it, and with the other
    unit = json.loads(next((tmp_path / "out" / "units" / "domain").glob("*/unit.json"))
                      .read_text())
    spec, base = load_servo_spec("tetrahedron-table1", law="ibvs", overrides=[
        "control.stall_time_s=2.0", "control.max_steps=600"])
    runner = TrialRunner(spec, base)
    for t in unit["trials"]:
        row = df[df["sample"] == t["sample"]].iloc[0]
        T = pose_matrix(Pose(**t["initial"]))
        gain = t["set"]["control.gain"]
        assert runner.run(T, t["sample"], {"control.gain": gain})["steps"] == row["steps"]
        other = runner.run(T, t["sample"], {"control.gain": 2.25 - gain})
        assert other["steps"] != row["steps"]
    _, res = read_sweep(tmp_path / "out")
    assert res.empty


# --------------------------------------------------------------------------- the gate


def _gate(folder, servo):
    from vsreplay.reports.gate import parse_gate_config, run_gate

    return run_gate(folder, parse_gate_config({"sweep": {"servo": servo}}, "gate.toml"))


def test_the_gate_checks_each_laws_rates_against_the_trials(local):
    from scipy.stats import beta

    _, _, root, _ = local
    folder = root / "local"
    df = pd.read_parquet(folder / "domain_results.parquet")
    g = df[(df["law"] == "ibvs") & ~df["outcome"].isin(["unreachable", "starts_out_of_view"])]
    k, n = int((g["outcome"] == "converged").sum()), len(g)
    rate, low = k / n, (0.0 if k == 0 else beta.ppf(0.025, k, n - k + 1))
    res = _gate(folder, {"laws": ["ibvs"], "min_success_rate": rate,
                         "min_success_lower": min(1.0, low + 1e-6),
                         "max_out_of_view_rate": 1.0})
    checks = {c.kind: c for c in res.checks}
    assert checks["min_success_rate"].passed and checks["min_success_rate"].value == rate
    assert checks["min_success_lower"].value == pytest.approx(low, abs=1e-12)
    assert not checks["min_success_lower"].passed         # 1e-6 above the bound
    assert f"{k} of {n} trials" in checks["min_success_rate"].message
    assert res.exit_code == 1


def test_the_gates_not_worse_between_laws_is_the_conditional_exact_bound(local):
    from scipy.stats import beta

    _, _, root, _ = local
    folder = root / "local"
    df = pd.read_parquet(folder / "domain_results.parquet")
    ok = {law: df[df["condition"] == law].set_index("sample")["outcome"] == "converged"
          for law in ("ibvs", "pbvs")}
    valid = {law: ~df[df["condition"] == law].set_index("sample")["outcome"].isin(
        ["unreachable", "starts_out_of_view"]) for law in ("ibvs", "pbvs")}
    both = valid["ibvs"] & valid["pbvs"]
    a, b = ok["ibvs"][both], ok["pbvs"][both]
    ka, kb, n = int((a & ~b).sum()), int((~a & b).sum()), int(both.sum())
    m = ka + kb
    bound = 0.0 if m == 0 else (2 * (0.0 if ka == 0 else beta.ppf(0.05, ka, kb + 1)) - 1) * m / n
    res = _gate(folder, {"not_worse": [{"a": "ibvs", "b": "pbvs", "margin": 1.0}]})
    (c,) = res.checks
    assert c.value == pytest.approx(bound, abs=1e-12) and c.passed
    assert f"over {n} paired trials" in c.message


@pytest.mark.parametrize("servo, message", [
    ({"laws": ["nope"], "min_success_rate": 0.5}, "'nope' is not a law of the sweep"),
    ({"min_success_rate": 1.5}, "field 'sweep.servo.min_success_rate': expected a fraction"),
    ({"max_success": 0.5}, "field 'sweep.servo': unknown key 'max_success'"),
    ({}, "field 'sweep.servo': expected one of min_success_rate"),
    ({"not_worse": [{"a": "ibvs", "b": "pbvs"}]}, "expected a, b and margin"),
])
def test_bad_servo_gates_are_refused(local, servo, message):
    from vsreplay.errors import InputError

    _, _, root, _ = local
    with pytest.raises(InputError, match=message.replace("(", r"\(").replace("[", r"\[")):
        _gate(root / "local", servo)


# --------------------------------------------------------------------------- the report


def test_the_report_shows_each_conditions_rate_and_a_map_of_every_trial(local, tmp_path):
    import re

    from vsreplay.reports.html import write_report

    _, _, root, doc = local
    out = tmp_path / "report.html"
    write_report([root / "local"], out)
    html = out.read_text()
    assert "Convergence domain: 8 sampled initial poses per condition" in html
    for law in ("ibvs", "pbvs"):
        s = doc["domain_statistics"]["laws"][law]["success"]
        cell = f"{100 * s['rate']:.0f} % [{100 * s['low']:.0f}, {100 * s['high']:.0f}]"
        assert re.search(rf">{law}</td>\s*<td>8</td><td>{s['n']}</td><td>{re.escape(cell)}",
                         html), (law, cell)
    assert html.count('class="fig"') == 2                      # the map; rates and outcomes
    assert "tracker</th><th>sequences" not in html              # no tracker was scored
    df = pd.read_parquet(root / "local" / "domain_results.parquet")
    df["initial_rotation_deg"] = "many"
    bad = tmp_path / "bad"
    import shutil

    shutil.copytree(root / "local", bad)
    df.to_parquet(bad / "domain_results.parquet", index=False)
    proc = subprocess.run([sys.executable, "-m", "vsreplay.cli", "report", str(bad), "--out",
                           str(tmp_path / "bad.html")], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 2
    assert "domain_results.parquet: column 'initial_rotation_deg': expected numbers, found " \
        in proc.stderr
    assert not (tmp_path / "bad.html").exists()


def test_the_claims_tables_are_the_sweeps_numbers(local, tmp_path):
    _, _, root, doc = local
    proc = subprocess.run([sys.executable, "scripts/domain_tables.py", str(root / "local"),
                           "--out", str(tmp_path)], capture_output=True, text=True,
                          timeout=120)
    assert proc.returncode == 0, proc.stderr
    md = (tmp_path / "domain-claims.md").read_text()
    s = doc["domain_statistics"]["laws"]["pbvs"]["success"]
    cell = f"{100 * s['rate']:.1f} [{100 * s['low']:.1f}, {100 * s['high']:.1f}]"
    assert f"| pbvs | {s['n']} | " in md and cell in md
    data = json.loads((tmp_path / "domain-claims.json").read_text())
    assert data["machine"]["commit"] and len(data["sections"]) == 2
