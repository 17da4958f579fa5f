"""A tracker brought in, everywhere a built-in one goes: the seed tracker as a Python plug-in
(module:Factory) and as a TraX process (a script serving it) gives the built-in's contours;
plug-in and TraX trackers in sweeps (local pool and a Dask LocalCluster, byte for byte) and
in the closed loop; an installed package's entry point; the trackers listing."""

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from vsreplay.cli import main
from vsreplay.replay.registry import resolve

ROOT = Path(__file__).parents[1]
#: libtrax writes polygon coordinates with 4 decimals (%.4f) and reads them into floats:
#: a contour that crossed the protocol is within 5e-5 + half a float ulp at 640 px (3e-5)
TRAX_PX = 8e-5


def trax_seed_file(folder):
    """A trackers file serving the seed tracker over TraX (vsreplay's own server)."""
    path = Path(folder) / "trackers.toml"
    path.write_text('[trax.seed]\ncommand = ["{python}", "-m", "vsreplay.replay.trax_server", '
                    '"seed"]\ntimeout_s = 30\n')
    return path


@pytest.fixture(scope="module")
def three_ways(small_book, tmp_path_factory):
    """The seed tracker on small_book: built in, as a plug-in, as a TraX process."""
    root = tmp_path_factory.mktemp("three_ways")
    trackers = trax_seed_file(root)
    assert main(["score", str(small_book), "--tracker", "seed", "--tracker",
                 "vsreplay.replay.shape_tracker:seed_tracker", "--tracker", "trax:seed",
                 "--trackers-file", str(trackers), "--out", str(root / "runs")]) == 0
    runs = root / "runs" / small_book.name
    return {name: runs / folder for name, folder in (
        ("builtin", "seed"), ("plugin", "vsreplay.replay.shape_tracker-seed_tracker"),
        ("trax", "trax-seed"))}


def _summary(run_dir):
    doc = json.loads((run_dir / "run.json").read_text())
    return {k: v["value"] for k, v in doc["summary"].items()}


def test_the_seed_tracker_as_a_plugin_equals_the_built_in(three_ways):
    a = np.load(three_ways["builtin"] / "contours.npy")
    b = np.load(three_ways["plugin"] / "contours.npy")
    np.testing.assert_allclose(b, a, atol=1e-9, rtol=0)  # px
    untimed = [k for k in _summary(three_ways["builtin"])
               if not k.startswith(("time_", "fps", "realtime_"))]
    sa, sb = _summary(three_ways["builtin"]), _summary(three_ways["plugin"])
    assert {k: sa[k] for k in untimed} == {k: sb[k] for k in untimed}
    doc = json.loads((three_ways["plugin"] / "run.json").read_text())
    assert doc["tracker"]["origin"].startswith("module vsreplay.replay.shape_tracker")


def test_the_seed_tracker_over_trax_equals_the_built_in_to_the_polygons_precision(three_ways):
    a = np.load(three_ways["builtin"] / "contours.npy")
    b = np.load(three_ways["trax"] / "contours.npy")
    assert np.isfinite(b).all()
    np.testing.assert_allclose(b, a, atol=TRAX_PX, rtol=0)  # px
    sa, sb = _summary(three_ways["builtin"]), _summary(three_ways["trax"])
    # the homography crosses at full precision (a property): corner metrics are the same
    for k in ("corner_rms_mean_px", "homography_error_mean_px", "failures",
              "thetau_error_mean_deg", "nis_mean_per_dof"):
        assert sb[k] == pytest.approx(sa[k], rel=1e-9, abs=1e-12), k
    assert sb["contour_error_mean_px"] == pytest.approx(sa["contour_error_mean_px"],
                                                        abs=TRAX_PX)
    # NEES needs the filter's covariance, which does not cross the protocol
    assert sa["nees_mean_per_dof"] is not None and sb["nees_mean_per_dof"] is None
    # the step time is the round trip; the tracker's own step is a stage of it
    df = pd.read_parquet(three_ways["trax"] / "frames.parquet")
    tracked = df[df["event"] == "track"]
    assert (tracked["step_ms"] > tracked["t_tracker"]).all()
    assert (tracked["t_roundtrip"] > tracked["t_tracker"]).all()


@pytest.fixture(scope="module")
def sweep_spec(tmp_path_factory):
    root = tmp_path_factory.mktemp("sweep_trackers")
    trax_seed_file(root)
    (root / "sweep.toml").write_text(
        'name = "brought-in"\nscenario = "occlusion-sweep"\n'
        'set = ["frames=8", "camera.width=160", "camera.height=120", "camera.fx=150.0", '
        '"camera.fy=150.0"]\nseeds = [1, 2]\n'
        'trackers = ["vsreplay.replay.shape_tracker:seed_tracker?edge_threshold=8.0", '
        '"trax:seed"]\ntrackers_file = "trackers.toml"\n')
    return root


def test_a_sweep_of_brought_in_trackers_is_the_same_on_the_pool_and_on_dask(sweep_spec,
                                                                           tmp_path):
    distributed = pytest.importorskip("distributed")
    from vsreplay.sweeps.run import run_sweep
    from vsreplay.sweeps.spec import load_sweep_spec

    spec, base = load_sweep_spec(sweep_spec / "sweep.toml")
    local = run_sweep(spec, base, tmp_path / "local", workers=2)
    assert local["counts"] == {"computed": 4}, local["failures"]
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0", host="127.0.0.1") as cluster, \
            distributed.Client(cluster) as client:
        dask = run_sweep(spec, base, tmp_path / "dask", scheduler=client)
    assert dask["counts"] == {"computed": 4}, dask["failures"]
    assert (tmp_path / "dask" / "results.parquet").read_bytes() == \
        (tmp_path / "local" / "results.parquet").read_bytes()
    res = pd.read_parquet(tmp_path / "local" / "results.parquet")
    assert set(res["tracker"]) == set(spec.trackers)
    assert res["contour_error_mean_px"].notna().all()
    # a rerun reuses every unit
    again = run_sweep(spec, base, tmp_path / "local", workers=1)
    assert again["counts"] == {"reused": 4}


def test_a_closed_loop_through_a_trax_tracker_converges_like_the_built_in(tmp_path):
    from vsreplay.servo import runs
    from vsreplay.servo.spec import load_servo_spec

    trackers = trax_seed_file(tmp_path)
    fast = ["control.gain=1.0", "control.max_steps=200"]
    out = {}
    for source in ("rendered:seed", "rendered:trax:seed"):
        spec, base = load_servo_spec("book-hybrid-rendered", [
            *fast, f"source={source!r}", f"trackers_file={json.dumps(str(trackers))}"])
        folder = tmp_path / source.replace(":", "-")
        result, summary, run = runs.run_to_folder(spec, base, folder)
        out[source] = (result, summary, pd.read_parquet(folder / "steps.parquet"), run)
    (rb, _, db, _), (rt, st, dt, run) = out["rendered:seed"], out["rendered:trax:seed"]
    assert rt.stop_reason == "converged" and run["source"] == "rendered:trax:seed"
    assert st["final_position_error_mm"] < 2.0 and st["final_orientation_error_deg"] < 0.2
    err = dt["src_tracking_error_px"].to_numpy()
    assert err[0] == 0.0 and np.isfinite(err).all() and 0 < np.median(err[1:]) < 0.5
    # the same loop with the contour 4 decimals off: the same steps; the end pose within a
    # small part of the servo's own noise floor (the rendered loop ends 0.5 mm, 0.07 deg
    # from the goal), the tracking error per step within 0.01 px
    from vsreplay.geometry import se3

    assert rt.steps == rb.steps
    d = se3.invert(rt.cam2world[-1]) @ rb.cam2world[-1]
    assert 1e3 * np.linalg.norm(d[:3, 3]) < 0.1  # mm
    assert np.rad2deg(np.linalg.norm(se3.log(d)[3:])) < 0.01  # deg
    np.testing.assert_allclose(err, db["src_tracking_error_px"].to_numpy(), atol=0.01)
    assert (dt["src_track_ms"] > db["src_track_ms"]).mean() > 0.9  # the round trip costs


def test_an_installed_plugin_is_found_by_its_entry_point(small_book, tmp_path):
    """The example package (examples/tracker-plugin), installed, is a tracker by its entry
    point's name: listed, scored; it changes no file of vsreplay."""
    target = tmp_path / "site"
    subprocess.run([sys.executable, "-m", "pip", "install", "-q", "--no-deps",
                    "--no-build-isolation", "--target", str(target),
                    str(ROOT / "examples" / "tracker-plugin")], check=True,
                   capture_output=True)
    env = {"PYTHONPATH": str(target), "PATH": "/usr/bin:/bin"}
    vsreplay = [sys.executable, "-m", "vsreplay.cli"]
    listing = subprocess.run([*vsreplay, "trackers"], env=env, capture_output=True,
                             text=True, check=True).stdout
    line = next(ln for ln in listing.splitlines() if ln.startswith("ncc "))
    assert "entry point of vsreplay-example-tracker 1.0.0" in line
    done = subprocess.run([*vsreplay, "score", str(small_book), "--tracker", "ncc", "--out",
                           str(tmp_path / "runs")], env=env, capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    doc = json.loads((tmp_path / "runs" / small_book.name / "ncc" / "run.json").read_text())
    assert doc["tracker"]["name"] == "ncc" and doc["summary"]["frames"]["value"] == 5
    assert doc["tracker"]["config"] == {"search_px": 24, "min_score": 0.6}


def test_the_example_trax_tracker_runs_from_its_trackers_file(small_book, tmp_path):
    entry = resolve("trax:ncc", ROOT / "examples" / "trackers.toml")
    assert entry.capabilities.output == "polygon"
    assert main(["score", str(small_book), "--tracker", "trax:ncc", "--trackers-file",
                 str(ROOT / "examples" / "trackers.toml"), "--out", str(tmp_path / "r")]) == 0
    df = pd.read_parquet(tmp_path / "r" / small_book.name / "trax-ncc" / "frames.parquet")
    # (a translation-only tracker on a book turning in perspective: it may fail, but every
    # answer is read and scored)
    assert list(df["event"][:2]) == ["init", "track"] and set(df["error_raised"]) == {""}
    assert df["contour_error_px"].iloc[1] < 2.0  # px


def test_the_trackers_listing_names_every_kind(tmp_path, capsys):
    trackers = trax_seed_file(tmp_path)
    assert main(["trackers", "--trackers-file", str(trackers)]) == 0
    out = capsys.readouterr().out
    for name in ("seed", "ecc", "klt", "orb", "sift", "dots", "trax:seed"):
        assert any(line.split()[0] == name for line in out.splitlines() if line.strip()), name
    assert f"trackers file {trackers.resolve()}" in out
