"""The CLI of the closed loop: ``--source replay:RUN_DIR``, ``--record``, ``export``."""

import json

import numpy as np
import pandas as pd
import pytest
from helpers import make_dataset
from test_recording import read_rrd

from vsreplay.cli import main
from vsreplay.reports.exports import read_tum_like_evo

SMALL = ["frames=16", "camera.width=320", "camera.height=240", "camera.fx=300",
         "camera.fy=300"]


@pytest.fixture(scope="module")
def replay_run(tmp_path_factory):
    """A seed-tracker run folder on a small book dataset, and the dataset."""
    root = tmp_path_factory.mktemp("loop")
    ds = make_dataset(root, "book-clean", SMALL)
    assert main(["score", str(ds), "--tracker", "seed", "--out", str(root / "runs")]) == 0
    return root / "runs" / ds.name / "seed", ds


def _one_line_error(capsys):
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    return err


def test_servo_on_the_errors_of_a_replay_run(replay_run, tmp_path, capsys):
    run, _ = replay_run
    out = tmp_path / "servo"
    assert main(["servo", "book-hybrid", "--source", f"replay:{run}", "--steps", "40",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "book-hybrid" / "run.json").read_text())
    assert doc["source"] == f"replay:{run}"
    fitted = doc["error_model"]["fitted_from"]
    assert fitted["target_kind"] == "book" and fitted["tracker"] == "seed"
    assert fitted["run"] == str(run)
    steps = pd.read_parquet(out / "book-hybrid" / "steps.parquet")
    s = steps[[f"s{i}" for i in range(6)]].to_numpy()
    s_true = steps[[f"s_true{i}" for i in range(6)]].to_numpy()
    np.testing.assert_array_equal(s[0], s_true[0])  # the first frame: exact (the init)
    assert np.any(np.abs(s[1:] - s_true[1:]) > 0)  # then the run's errors


@pytest.mark.parametrize("case, message", [
    ("other-target", "tracked a 'book' target; the servo scenario's target is 'leaf'"),
    ("dataset", "not a vsreplay replay run folder"),
    ("missing", "not a vsreplay replay run folder"),
    ("out-inside", "is inside the input"),
])
def test_bad_replay_sources_are_one_line_exit_2(replay_run, tmp_path, capsys, case, message):
    run, ds = replay_run
    scenario, source, out = "book-hybrid", f"replay:{run}", tmp_path / "servo"
    if case == "other-target":
        scenario = "leaf-hybrid"
    elif case == "dataset":
        source = f"replay:{ds}"
    elif case == "missing":
        source = f"replay:{tmp_path / 'nope'}"
    else:
        out = run / "servo"
    before = sorted(p.name for p in run.iterdir())
    assert main(["servo", scenario, "--source", source, "--out", str(out)]) == 2
    assert message in _one_line_error(capsys)
    assert not out.exists() and sorted(p.name for p in run.iterdir()) == before


def test_servo_record_writes_a_recording_and_a_tum_trajectory(tmp_path):
    out = tmp_path / "servo"
    assert main(["servo", "table1-ibvs", "--steps", "30", "--record", "--out", str(out)]) == 0
    run = out / "table1-ibvs"
    steps = pd.read_parquet(run / "steps.parquet")
    t, poses, _ = read_tum_like_evo(run / "trajectory.tum")
    np.testing.assert_array_equal(t, steps["t_s"].to_numpy())
    np.testing.assert_allclose(poses[:, :3, 3], steps[["cam2world_03", "cam2world_13",
                                                       "cam2world_23"]].to_numpy(), atol=1e-9)
    _, data = read_rrd(run / "recording.rrd")
    rows = next(iter(data["scalars/error_norm"].values()))
    assert len(rows) == len(steps) == 31
    assert [r[0] for r in rows] == list(range(31))


def test_export_writes_recordings_and_trajectories_outside_the_inputs(replay_run, tmp_path,
                                                                      capsys):
    run, ds = replay_run
    out = tmp_path / "exports"
    assert main(["export", str(run), str(ds), "--out", str(out)]) == 0
    # a replay run is named by its dataset and tracker: two trackers' runs never collide
    rrd = f"{ds.name}-seed.rrd"
    assert sorted(p.name for p in out.iterdir()) == sorted([f"{ds.name}.tum", rrd])
    truth = pd.read_parquet(ds / "truth.parquet")
    t, poses, _ = read_tum_like_evo(out / f"{ds.name}.tum")
    np.testing.assert_array_equal(t, truth["t_s"].to_numpy())
    np.testing.assert_allclose(poses[:, 0, 3], truth["cam2world_03"].to_numpy(), atol=1e-12)
    _, data = read_rrd(out / rrd)
    rows = next(iter(data["world/camera"].values()))
    assert sorted(r[0] for r in rows if r[0] is not None) == list(range(16))
    # again without --force: refused, nothing changed
    before = (out / rrd).read_bytes()
    assert main(["export", str(run), "--out", str(out)]) == 2
    assert "already exists" in _one_line_error(capsys)
    assert (out / rrd).read_bytes() == before
    # with --force: a recording is replaced, anything else is not
    (out / f"{ds.name}.tum").write_text("my notes\n")
    assert main(["export", str(run), str(ds), "--out", str(out), "--force"]) == 2
    assert "is not a recording or TUM file an export wrote" in _one_line_error(capsys)
    assert (out / f"{ds.name}.tum").read_text() == "my notes\n"
    assert main(["export", str(run), "--out", str(out), "--force"]) == 0
    capsys.readouterr()
    # into the run folder: refused
    assert main(["export", str(run), "--out", str(run / "x")]) == 2
    assert "is inside the input" in _one_line_error(capsys)
