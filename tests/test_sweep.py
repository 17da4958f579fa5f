"""Sweeps: the plan, content-hashed units, the local pool and a Dask LocalCluster, resume."""

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vsreplay.cli import main
from vsreplay.sweeps.run import plan_sweep, read_sweep, run_sweep
from vsreplay.sweeps.spec import load_sweep_spec, parse_sweep_spec

CATALOGUE = Path(__file__).parents[1] / "datasets" / "sweeps" / "occlusion-clutter.toml"
# the catalogue sweep (3 occlusion levels x 2 clutter densities x 3 seeds x 3 trackers),
# made cheap: 12 frames at 160x120
SMALL = ["frames=12", "camera.width=160", "camera.height=120", "camera.fx=150.0",
         "camera.fy=150.0"]


def _units(folder):
    """The unit folders in ``folder`` (not their hidden digests, locks or partials)."""
    return [p for p in folder.iterdir() if not p.name.startswith(".")]


def small_spec(tmp_path, **changes):
    import tomllib

    data = tomllib.loads(CATALOGUE.read_text())
    data["set"] = SMALL
    data["scenario"] = "occlusion-sweep"
    data.update(changes)
    path = tmp_path / "sweep.toml"
    path.write_text(_toml(data))
    return path


def _value(v):
    """A TOML value (inline tables for dicts; JSON's syntax for the rest fits TOML)."""
    import json

    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items()) + "}"
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return json.dumps(v)


def _toml(data):
    lines = [f"{k} = {_value(v)}" for k, v in data.items() if k != "axes"]
    for ax in data.get("axes", []):
        lines.append("[[axes]]")
        lines += [f"{k} = {_value(v)}" for k, v in ax.items()]
    return "\n".join(lines) + "\n"


def test_the_plan_is_the_product_of_axes_and_seeds(tmp_path):
    spec, base = load_sweep_spec(small_spec(tmp_path))
    jobs = plan_sweep(spec, base)
    assert len(jobs) == 3 * 2 * 3
    assert {tuple(sorted(j["labels"].items())) for j in jobs} == {
        (("clutter", c), ("occlusion", o)) for o in (0.2, 0.4, 0.6) for c in (0.0, 40.0)}
    assert len({j["render_key"] for j in jobs}) == 18  # every sequence its own hash
    # the hash is of the content: the same plan again gives the same keys
    assert [j["render_key"] for j in plan_sweep(spec, base)] == [j["render_key"] for j in jobs]
    one = next(j for j in jobs if j["seed"] == 1 and j["labels"] == {"occlusion": 0.4,
                                                                      "clutter": 40.0})
    assert one["spec"]["clutter"]["density_per_m2"] == 40.0
    assert one["spec"]["occluders"][0]["coverage"][2] == [0.5, 0.4]
    assert one["spec"]["seed"] == 1 and one["spec"]["camera"]["width"] == 160


def test_subset_and_ranges():
    spec = parse_sweep_spec({"name": "s", "scenario": "book-clean", "axes": [
        {"name": "blur", "path": "camera.noise_std", "range": {"start": 0, "stop": 2,
                                                               "num": 3}},
        {"path": "clutter.density_per_m2", "values": [0.0, 10.0]}],
        "subset": [{"blur": 1.0}], "seeds": [5]})
    jobs = plan_sweep(spec, CATALOGUE.parent)
    assert [j["labels"] for j in jobs] == [{"blur": 1.0, "clutter.density_per_m2": 0.0},
                                           {"blur": 1.0, "clutter.density_per_m2": 10.0}]


BAD = [  # id, spec changes, message
    ("unknown-axis-path", {"axes": [{"path": "clutter.densty", "values": [1.0]}]},
     "densty"),
    ("empty-product", {"subset": [{"occlusion": 0.9}]}, "not one of the axis's labels"),
    ("empty-values", {"axes": [{"path": "clutter.density_per_m2", "values": []}]},
     "'values' is empty"),
    ("unknown-tracker", {"trackers": ["seed", "nope"]}, "no such tracker"),
    ("bad-value", {"axes": [{"path": "camera.noise_std", "values": [-1.0]}]},
     "camera.noise_std"),
]


@pytest.mark.parametrize("changes, message", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_bad_sweeps_are_one_line_exit_2(tmp_path, capsys, changes, message):
    path = small_spec(tmp_path, **changes)
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and message in err, err
    assert not out.exists()


def test_a_scheduler_that_does_not_answer_is_exit_2_within_the_timeout(tmp_path, capsys):
    path = small_spec(tmp_path)
    t0 = time.perf_counter()
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"),
                 "--scheduler", "tcp://127.0.0.1:9"]) == 2
    assert time.perf_counter() - t0 < 20.0  # SCHEDULER_TIMEOUT_S = 10 s, plus start-up
    err = capsys.readouterr().err
    assert "--scheduler tcp://127.0.0.1:9: cannot connect: Connection refused" in err, err


@pytest.fixture(scope="module")
def local_sweep(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep")
    path = small_spec(root)
    spec, base = load_sweep_spec(path)
    doc = run_sweep(spec, base, root / "local", workers=2)
    return spec, base, root, doc


def test_the_local_pool_runs_every_unit(local_sweep):
    _, _, root, doc = local_sweep
    assert doc["counts"] == {"computed": 54}
    _, res = read_sweep(root / "local")
    assert len(res) == 54 and set(res["tracker"]) == {"seed", "ecc", "klt"}
    assert res["frames"].eq(12).all()
    assert len(_units(root / "local" / "units" / "datasets")) == 18
    assert len(list((root / "local" / "units" / "datasets").glob(".*.digest.json"))) == 18
    stats = doc["statistics"]
    assert {m["tracker"] for m in stats["metrics"]} == {"seed", "ecc", "klt"}
    assert {p["b"] for p in stats["paired"]} == {"ecc", "klt"}


def test_a_dask_local_cluster_gives_the_same_bytes(local_sweep, tmp_path):
    distributed = pytest.importorskip("distributed")
    spec, base, root, _ = local_sweep
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        doc = run_sweep(spec, base, tmp_path / "dask", scheduler=client)
    assert doc["counts"] == {"computed": 54}
    assert (tmp_path / "dask" / "results.parquet").read_bytes() == \
        (root / "local" / "results.parquet").read_bytes()
    for sub in ("datasets", "runs"):
        assert sorted(p.name for p in (tmp_path / "dask" / "units" / sub).iterdir()) == \
            sorted(p.name for p in (root / "local" / "units" / sub).iterdir())


def test_a_killed_sweep_resumes_computing_only_the_missing_units(local_sweep, tmp_path):
    root = local_sweep[2]
    path = small_spec(tmp_path)
    out = tmp_path / "resumed"
    proc = subprocess.Popen([sys.executable, "-m", "vsreplay.cli", "sweep", str(path),
                             "--out", str(out), "--workers", "2", "--quiet"],
                            start_new_session=True, stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL)
    runs = out / "units" / "runs"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        done = [p for p in runs.iterdir() if not p.name.startswith(".")] \
            if runs.is_dir() else []
        if len(done) >= 12:
            break
        time.sleep(0.2)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    assert not (out / "sweep.json").exists()  # killed: not finished
    finished = {p.name for p in runs.iterdir() if not p.name.startswith(".")}
    assert 12 <= len(finished) < 54
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    units = pd.read_parquet(out / "units.parquet")
    counts = units["status"].value_counts().to_dict()
    assert counts.get("failed", 0) == 0
    assert counts["reused"] >= len(finished)  # every finished run is valid and reused
    assert counts["reused"] + counts["computed"] == 54
    assert (out / "results.parquet").read_bytes() == \
        (root / "local" / "results.parquet").read_bytes()


def test_the_gate_checks_sweep_statistics_and_paired_not_worse(local_sweep, tmp_path, capsys):
    from vsreplay.sweeps import stats
    from vsreplay.sweeps.summary import SEED, paired_values

    _, _, root, doc = local_sweep
    sweep = root / "local"
    ecc = next(m for m in doc["statistics"]["metrics"] if m["tracker"] == "ecc"
               and m["metric"] == "contour_error_mean_px")
    _, res = read_sweep(sweep)
    a, b = paired_values(res, "klt", "ecc", "contour_error_mean_px")
    bound = stats.not_worse(a, b, 0.0, "lower", rng=np.random.default_rng(SEED))["bound"]
    config = tmp_path / "gate.toml"
    config.write_text(f"""
[sweep]
trackers = ["ecc"]
[sweep.metrics.contour_error_mean_px]
max_mean = {ecc["mean"] + 1e-9}
max_upper = {ecc["high"] - 1e-9}
[[sweep.not_worse]]
a = "klt"
b = "ecc"
metric = "contour_error_mean_px"
margin = {bound + 1e-9}
""")
    assert main(["gate", str(sweep), "--config", str(config)]) == 1
    out = capsys.readouterr().out.splitlines()
    marks = [line.split()[0] for line in out if line.split()[:1] in (["PASS"], ["FAIL"])]
    assert marks == ["PASS", "FAIL", "PASS"]  # mean just under, upper bound just over
    assert any("klt not worse than ecc" in line for line in out)


@pytest.mark.parametrize("text, message", [
    ("[sweep.metrics.contour_error_mean_px]\nmax_avg = 1\n", "unknown key 'max_avg'"),
    ("[sweep.metrics.time_median_ms]\nmax_mean = 1\n", "a sweep gates the statistics of"),
    ("[[sweep.not_worse]]\na = 'seed'\nb = 'nope'\nmetric = 'corner_rms_mean_px'\n"
     "margin = 1\n", "'nope' is not a tracker of the sweep"),
    ("[metrics.contour_error_mean_px]\nmax = 1\n", "no [sweep] part for the sweep folder"),
])
def test_bad_sweep_gates_are_exit_2(local_sweep, tmp_path, capsys, text, message):
    config = tmp_path / "gate.toml"
    config.write_text(text)
    assert main(["gate", str(local_sweep[2] / "local"), "--config", str(config)]) == 2
    assert message in capsys.readouterr().err


def test_the_sweep_report(local_sweep, tmp_path):
    from vsreplay.reports.html import write_report

    html = write_report([local_sweep[2] / "local"], tmp_path / "r.html").read_text()
    assert "Sweep occlusion-clutter" in html
    assert html.count("<h3>Robustness: failures per 100 frames") == 1
    assert html.count("<h3>Mean contour error over the first two axes") == 1
    # 2 paired comparisons x 4 headline metrics, one table row each
    assert html.count("<td class=\"name\">seed</td><td class=\"name\">") == 8


def test_each_folder_is_told_by_its_kind(local_sweep, tmp_path):
    from vsreplay.dataset.format import FORMAT
    from vsreplay.fileio import FOLDER_KINDS, folder_kind

    _, _, root, _ = local_sweep
    units = root / "local" / "units"
    dataset = _units(units / "datasets")[0]
    run = next(p for p in (units / "runs").rglob("run.json")).parent
    assert folder_kind(root / "local") == "sweep"
    assert folder_kind(dataset) == "dataset"
    assert folder_kind(run) == "replay run"
    assert FOLDER_KINDS["dataset"][3] == FORMAT
    # a document without the file beside it, a symlink, a foreign format: none of them
    half = tmp_path / "half"
    half.mkdir()
    shutil.copy(run / "run.json", half / "run.json")
    (tmp_path / "link").symlink_to(run)
    foreign = tmp_path / "foreign"
    shutil.copytree(dataset, foreign, ignore=shutil.ignore_patterns("frames*", "*.png"))
    (foreign / "manifest.json").write_text('{"format": "other-dataset"}')
    assert [folder_kind(p) for p in (half, tmp_path / "link", foreign, tmp_path)] == [None] * 4


def test_servo_trials_as_units_of_a_sweep(tmp_path, capsys):
    path = tmp_path / "laws.toml"
    path.write_text(_toml({
        "name": "laws", "scenario": "book-clean", "seeds": [1, 2], "trackers": [],
        "laws": ["hybrid", "2half-d"],
        "servo": {"source": "noise:gaussian", "set": ["control.max_steps=300",
                                                      "control.tolerance=2e-3",
                                                      "noise.sigma_px=0.5"]}}))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    servo = pd.read_parquet(out / "servo_results.parquet")
    assert sorted(servo["law"]) == ["2half-d", "2half-d", "hybrid", "hybrid"]
    # each trial is the servo run vsreplay servo gives for the same spec
    from vsreplay.servo.runs import read_servo_run

    row = servo[(servo["law"] == "hybrid") & (servo["seed"] == 1)].iloc[0]
    run, _ = read_servo_run(out / "units" / "servo" / row["run"])
    assert run["spec"]["seed"] == 1 and run["source"] == "noise:gaussian"
    assert row["final_position_error_mm"] == run["summary"]["final_position_error_mm"]["value"]
    # the seed draws the noise: two seeds, two different runs
    h = servo[servo["law"] == "hybrid"]["final_position_error_mm"].to_numpy()
    assert h[0] != h[1]
    doc = read_sweep(out)[0]
    rate = next(m for m in doc["servo_statistics"]["metrics"] if m["law"] == "hybrid"
                and m["metric"] == "converged")
    assert rate["n"] == 2 and rate["mean"] == servo[servo["law"] == "hybrid"][
        "converged"].mean()
    # again: every trial reused
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert set(pd.read_parquet(out / "units.parquet")["status"]) == {"reused"}
    assert "4 reused" in capsys.readouterr().out


def test_a_failing_unit_is_recorded_and_the_sweep_goes_on(tmp_path, capsys):
    # looking away from the target: that sequence's rendering fails (the target is behind
    # the camera), the other is rendered and scored
    path = tmp_path / "fail.toml"
    path.write_text(_toml({
        "name": "fail", "scenario": "book-clean", "seeds": [1], "trackers": ["seed"],
        "set": ["frames=4", "camera.width=160", "camera.height=120", "camera.fx=150.0",
                "camera.fy=150.0"],
        "axes": [{"name": "look", "path": "trajectory.initial.look_at_m",
                  "values": [[0.01, 0.0, 0.0], [0.09, -0.06, -1.0]], "labels": ["at", "away"]}]}))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    text = capsys.readouterr().out
    assert "1 computed, 0 reused, 1 failed units" in text and "render:" in text
    doc, res = read_sweep(out)
    assert doc["counts"] == {"computed": 1, "failed": 1}
    (failure,) = doc["failures"]
    assert "behind the camera" in failure["message"]
    assert res.set_index("axis:look").loc["at", "frames"] == 4
    assert pd.isna(res.set_index("axis:look").loc["away", "frames"])
    assert len(_units(out / "units" / "datasets")) == 1  # the good one only


@pytest.mark.parametrize("axis, message", [
    ({"path": "camera.noise_std", "values": [0.5, 2.0], "labels": ["off", 2.0]},
     "'labels' mixes numbers and names"),
    ({"path": "camera.noise_std", "values": [0.5, 2.0], "labels": ["a", "a"]},
     "two values share a label"),
])
def test_bad_axis_labels_are_exit_2(tmp_path, capsys, axis, message):
    path = small_spec(tmp_path, axes=[axis])
    assert main(["sweep", str(path), "--out", str(tmp_path / "o"), "--dry-run"]) == 2
    assert message in capsys.readouterr().err


def test_range_labels_are_round_numbers_a_subset_can_name():
    spec = parse_sweep_spec({"name": "s", "scenario": "book-clean", "axes": [
        {"name": "noise", "path": "camera.noise_std", "range": {"start": 0, "stop": 1,
                                                                "num": 11}}],
        "subset": [{"noise": 0.3}]})
    assert spec.axes[0].resolved_labels()[3] == 0.3
    (job,) = plan_sweep(spec, CATALOGUE.parent)
    assert job["spec"]["camera"]["noise_std"] == 0.3


def test_a_servo_unit_is_recomputed_when_its_scenario_file_changes(tmp_path, capsys):
    # the servo spec names its scenario by path; the unit's key holds the file's content
    scenario = tmp_path / "mybook.toml"
    text = (CATALOGUE.parents[1] / "book-clean.toml").read_text()
    scenario.write_text(text.replace('name = "book-clean"', 'name = "mybook"'))
    path = tmp_path / "s.toml"
    path.write_text(_toml({"name": "s", "scenario": "mybook.toml", "trackers": [],
                           "laws": ["hybrid"], "servo": {"set": ["control.max_steps=20"]}}))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    first = pd.read_parquet(out / "servo_results.parquet")
    moved = scenario.read_text().replace("t_m = [0.09, -0.06, -0.55]", "t_m = [0.05, -0.06, -0.55]")
    assert moved != scenario.read_text()
    scenario.write_text(moved)
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    assert pd.read_parquet(out / "units.parquet")["status"].tolist() == ["computed"]
    again = pd.read_parquet(out / "servo_results.parquet")
    assert again["run"].iloc[0] != first["run"].iloc[0]
    assert again["path_length_ratio"].iloc[0] != first["path_length_ratio"].iloc[0]


def test_the_gate_of_a_sweep_without_scores_fails_its_checks_cleanly(tmp_path, capsys):
    path = tmp_path / "laws.toml"
    path.write_text(_toml({"name": "laws", "scenario": "book-clean", "trackers": [],
                           "laws": ["hybrid"], "servo": {"set": ["control.max_steps=10"]}}))
    out = tmp_path / "out"
    assert main(["sweep", str(path), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    config = tmp_path / "g.toml"
    config.write_text("[[sweep.not_worse]]\na = 'x'\nb = 'y'\nmetric = 'corner_rms_mean_px'\n"
                      "margin = 1\n")
    capsys.readouterr()
    assert main(["gate", str(out), "--config", str(config)]) == 2  # no trackers x, y
    assert "'x' is not a tracker of the sweep" in capsys.readouterr().err
    config.write_text('[sweep]\nmetrics = "x"\n')
    assert main(["gate", str(out), "--config", str(config)]) == 2
    assert "field 'sweep.metrics': expected a table" in capsys.readouterr().err


def test_no_output_inside_a_servo_run_folder(tmp_path, capsys):
    out = tmp_path / "servo"
    assert main(["servo", "table1-ibvs", "--steps", "5", "--out", str(out)]) == 0
    run = out / "table1-ibvs"
    before = sorted(p.name for p in run.iterdir())
    path = small_spec(tmp_path)
    assert main(["sweep", str(path), "--out", str(run / "sub"), "--dry-run"]) == 2
    assert "is inside the vsreplay dataset or run folder" in capsys.readouterr().err
    assert sorted(p.name for p in run.iterdir()) == before
