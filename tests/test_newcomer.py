"""What a newcomer tripped on, each fixed and held: the papers' servo command, steps that say
which steps, feature names in the servo report, speed axes not flattened by one transient,
recordings of the rendered loop with their contours, a recording's report with its corner
error and frames, a second writer to one destination, Ctrl-C, export names that do not
collide."""

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np
import pandas as pd
import pytest
from helpers import make_dataset
from test_recording import read_rrd, values

from vsreplay.cli import main
from vsreplay.errors import InputError
from vsreplay.outputs import DestinationLock

SMALL = ["camera.width=320", "camera.height=240", "camera.fx=300.0", "camera.fy=300.0"]


def test_the_papers_command_runs_the_17_truth_runs_and_not_the_rendered_ones():
    from vsreplay.servo.catalogue import expand_servo_names as _expand_servo_names

    names = _expand_servo_names(["table1-*", "table2-*", "stereo-*", "book-*", "leaf-*",
                                 "!*-rendered"])
    assert len(names) == 17 and not any(n.endswith("-rendered") for n in names)
    assert _expand_servo_names(["table1-*", "!*-rendered"]) == [
        "table1-ibvs", "table1-pbvs", "table1-points-depth", "table1-points3d",
        "table1-pose-fp"]
    with pytest.raises(InputError, match=r"'!nothing-\*': drops none of table1-ibvs"):
        _expand_servo_names(["table1-ibvs", "!nothing-*"])


def test_steps_to_converge_are_what_the_command_line_and_the_report_call_steps(tmp_path,
                                                                               capsys):
    assert main(["servo", "table1-ibvs", "--out", str(tmp_path)]) == 0
    out = capsys.readouterr().out
    run = json.loads((tmp_path / "table1-ibvs" / "run.json").read_text())
    n, ran = run["summary"]["steps_to_converge"]["value"], run["summary"]["steps"]["value"]
    assert f"converged at step {n} ({ran} steps run)" in out
    assert ran > n  # it runs converge_steps more to be sure
    assert f"servo runs: {tmp_path} (1 run folder; vsreplay report" in out
    assert run["law"]["features"] == ["x1", "y1", "x2", "y2", "x3", "y3", "x4", "y4"]
    html = tmp_path / "r.html"
    assert main(["report", str(tmp_path / "table1-ibvs"), "--out", str(html)]) == 0
    text = html.read_text()
    assert "steps to converge" in text and text.count('<table class="scorecard">') == 3
    assert "gain λ" in text and ">0.5<" in text  # the settings table: gain 0.5 /s
    for name in ("x1", "y4"):  # the legend names the features
        assert f">{name}<" in text or f"{name}</" in text or name in text


def test_every_law_is_registered_with_its_catalogue_entry():
    from vsreplay.servo.catalogue import LAW_INFO
    from vsreplay.servo.laws import LAWS

    assert set(LAWS) == set(LAW_INFO)
    assert LAWS["hybrid"].names_for(6) == ["s_x", "s_y", "s_a", "θu_x", "θu_y", "θu_z"]
    assert LAWS["points3d"].names_for(6) == ["X1", "Y1", "Z1", "X2", "Y2", "Z2"]
    assert LAWS["hybrid"].names_for(5) == ["e0", "e1", "e2", "e3", "e4"]  # not its features


def test_a_speed_axis_is_clipped_around_one_transient_and_says_so():
    from matplotlib.figure import Figure

    from vsreplay.reports.servo import CLIP_FACTOR, _clip

    t = np.arange(200) * 0.04
    v = np.sin(t)[:, None] * np.array([[10.0, 5.0, 2.0]])
    v[7, 0] = 11600.0  # one 11.6 m/s step, in mm/s
    ax = Figure().add_subplot()
    ax.plot(t, v)
    _clip(ax, t, v, "mm/s")
    lim = CLIP_FACTOR * np.percentile(np.abs(v), 99)
    assert ax.get_ylim() == pytest.approx((-1.05 * lim, 1.05 * lim))
    (note,) = ax.texts
    assert note.get_text() == "axis clipped: peak 1.16e+04 mm/s at t = 0.28 s"
    calm = Figure().add_subplot()
    _clip(calm, t, np.sin(t), "mm/s")
    assert len(calm.texts) == 0  # no transient: the axis is the data's


@pytest.mark.render
def test_the_rendered_loops_recording_has_its_contours_and_tracking_error(tmp_path):
    out = tmp_path / "servo"
    assert main(["servo", "book-hybrid-rendered", "--steps", "4", "--record", "--quiet",
                 "--set", "scenario_set=" + json.dumps(SMALL), "--out", str(out)]) == 0
    run_dir = out / "book-hybrid-rendered"
    steps = pd.read_parquet(run_dir / "steps.parquet")
    _, data = read_rrd(run_dir / "recording.rrd")
    true = values(data, "world/camera/image/contour/true", "LineStrips2D:strips")
    tracked = values(data, "world/camera/image/contour/tracked", "LineStrips2D:strips")
    assert sorted(true) == sorted(tracked) == list(range(len(steps)))
    err = values(data, "scalars/source/tracking_error_px", "Scalars:scalars")
    np.testing.assert_allclose([err[k][0] for k in sorted(err)],
                               steps["src_tracking_error_px"].to_numpy(), atol=1e-12)
    tracked_npy = np.load(run_dir / "tracked_contours.npy")
    strip = np.asarray(tracked[1][0])  # closed, 0.5 px offset for the viewer
    np.testing.assert_allclose(strip[:-1] - 0.5, tracked_npy[1], atol=1e-4)  # px (float32)


def test_a_recordings_report_has_its_corner_error_and_frames(small_book, tmp_path, capsys):
    from vsreplay.dataset import open_dataset

    ds = open_dataset(small_book)
    folder = tmp_path / "clip"
    (folder / "frames").mkdir(parents=True)
    for k in range(ds.n_frames):
        (folder / "frames" / f"{k:04d}.png").write_bytes(ds.frame_path(k).read_bytes())
    truth = ds.truth()
    corners = truth[[f"corner{i}_{c}" for i in range(4) for c in "uv"]].to_numpy()
    np.savetxt(tmp_path / "corners.txt", corners)
    np.savetxt(tmp_path / "init.txt", corners[0].reshape(4, 2))
    assert main(["score", "--images", str(folder), "--init", str(tmp_path / "init.txt"),
                 "--corners", str(tmp_path / "corners.txt"), "--tracker", "klt", "--out",
                 str(tmp_path / "runs")]) == 0
    printed = capsys.readouterr().out.splitlines()
    assert printed[0].split()[-2:] == ["corner", "RMS"]
    df = pd.read_parquet(tmp_path / "runs" / "clip" / "klt" / "frames.parquet")
    mean = float(np.nanmean(df["corner_rms_px"]))
    assert float(next(ln for ln in printed if ln.startswith("klt")).split()[-1]) == \
        pytest.approx(mean, abs=5e-4)
    html = tmp_path / "r.html"
    assert main(["report", str(tmp_path / "runs"), "--out", str(html)]) == 0
    text = html.read_text()
    assert "clip (recording)" in text and "seed None" not in text
    assert "Corner RMS error by frame" in text and "None px" not in text
    assert text.count('<figure class="thumb">') == ds.n_frames  # 5 frames: all shown
    assert "the corner file&#39;s quadrilateral" in text


def test_a_second_writer_to_one_destination_fails_and_leaves_nothing(small_book, tmp_path,
                                                                     capsys):
    assert main(["score", str(small_book), "--tracker", "klt", "--out",
                 str(tmp_path / "runs")]) == 0
    report = tmp_path / "out" / "r.html"
    with DestinationLock(report, "report"):  # a first report being written
        assert main(["report", str(tmp_path / "runs"), "--out", str(report)]) == 2
        assert "is being written by another vsreplay process" in capsys.readouterr().err
        assert sorted(os.listdir(report.parent)) == [".r.html.lock"]  # the first's lock
    assert os.listdir(report.parent) == []
    spec = tmp_path / "s.toml"
    spec.write_text('name = "s"\nscenario = "book-clean"\nset = ["frames=2", '
                    '"camera.width=64", "camera.height=48", "camera.fx=60.0", '
                    '"camera.fy=60.0"]\ntrackers = ["klt"]\n')
    sweep = tmp_path / "sw" / "s"
    with DestinationLock(sweep, "sweep folder"):
        assert main(["sweep", str(spec), "--out", str(sweep), "--quiet"]) == 2
        assert "is being written by another vsreplay process" in capsys.readouterr().err
    assert os.listdir(sweep.parent) == []  # no folder, no lock, no partial


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_generation_exits_130_and_leaves_nothing(tmp_path, sig):
    """Whatever the signal breaks on its way out (a library half-way through an import or a
    C call), the exit is the interruption's, and no output is committed."""
    out = tmp_path / "ds"
    for delay in (0.0, 0.3, 1.0):
        proc = subprocess.Popen([sys.executable, "-m", "vsreplay.cli", "synth", "generate",
                                 "book-clean", "--frames", "30", "--size", "320x240",
                                 "--quiet", "--out", str(out)],
                                stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and not list(tmp_path.glob(".ds.partial-*")):
            time.sleep(0.02)
        time.sleep(delay)
        proc.send_signal(sig)
        _, err = proc.communicate(timeout=60)
        assert proc.returncode == 130, err.decode()[-400:]
        assert err.decode().strip().splitlines()[-1] == "vsreplay: interrupted"
        assert os.listdir(tmp_path) == []


def test_exports_are_named_by_dataset_and_tracker_and_a_collision_names_both(tmp_path,
                                                                             capsys):
    a = make_dataset(tmp_path, "book-clean", ["frames=3", *SMALL], sub="a")
    b = make_dataset(tmp_path, "book-clean", ["frames=3", *SMALL], sub="b")
    assert main(["score", str(a), str(b), "--tracker", "klt", "--out",
                 str(tmp_path / "runs")]) == 0
    out = tmp_path / "x"
    assert main(["export", str(tmp_path / "runs" / "a" / "klt"),
                 str(tmp_path / "runs" / "b" / "klt"), "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["a-klt.rrd", "b-klt.rrd"]
    assert main(["score", str(a), "--tracker", "klt", "--out", str(tmp_path / "runs2")]) == 0
    capsys.readouterr()
    assert main(["export", str(tmp_path / "runs" / "a" / "klt"),
                 str(tmp_path / "runs2" / "a" / "klt"), "--out", str(tmp_path / "y")]) == 2
    err = capsys.readouterr().err
    assert f"{tmp_path / 'runs' / 'a' / 'klt'} and {tmp_path / 'runs2' / 'a' / 'klt'} " \
           f"would both be written to {tmp_path / 'y' / 'a-klt.rrd'}" in err
    assert not (tmp_path / "y").exists()
