"""Benchmark of the seed tracker against a C++ moving-edges tracker, ViSP's, on the same frames
(a command, not a test).

Where Debian's libvisp-dev is installed (``pkg-config visp``), builds the peer
``bench/peers/visp_me_track.cpp`` with one g++ line into ``bench/out/cpp-peer/``, renders two
plain targets with vsreplay's own synthesizer (cached under ``--cache``, the folder name
carrying the spec's hash) and runs the peer and the seed tracker over the same frames in
alternating rounds (peer, seed, peer, seed, ...), both started on frame 0 from the truth:

- ``disc``: the plain white disc of ``disc-on-box`` (hand-held, steep view, clutter behind
  the box); the peer is one ``vpMeEllipse``;
- ``card``: the plain square card of ``card-plain-occlusion`` with its occluder removed
  (``--set occluders=[]``); the peer is four ``vpMeLine``, the corners their intersections.

Prints per target and round both medians of the time per frame (the peer: its tracking
calls alone, its frames decoded to grey before the first; the seed tracker: its step, its
RGB frames decoded once before the rounds) and their ratio seed / peer; the seed tracker's
time by stage; its Python calls per step (cProfile's count over a separate run, divided by
the frames); and a closing table of the median ratio beside both trackers' accuracy against
the dataset's exact truth (mean contour error, px; the card's mean corner error, px;
failures), so that the two trackers are seen doing the same job. Writes
docs/benchmarks/cpp-peer.md and cpp-peer.json (or into ``--out``). Without ViSP it says so
and exits 0: the peer is neither a dependency nor a test.

Usage: .venv/bin/python bench/bench_cpp_peer.py [--target disc card] [--frames 100]
                                                [--size 640x480] [--rounds 7]
                                                [--cache DIR] [--out DIR]
"""

import argparse
import cProfile
import hashlib
import io
import json
import os
import pstats
import shlex
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
from bench_tracker import Preloaded
from provenance import write_tables

from vsreplay.dataset import open_dataset
from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.replay.api import to_gray
from vsreplay.replay.evaluation import frame_table, stage_timing, summarize, true_corners
from vsreplay.replay.metrics import contour_to_curve_error, corner_errors
from vsreplay.replay.registry import make_tracker_factory
from vsreplay.replay.runner import FailureProtocol, run_tracker
from vsreplay.synth.generate import generate, with_image_size
from vsreplay.synth.scenarios import load_scenario

BENCH = Path(__file__).resolve().parent
ROOT = BENCH.parent
SOURCE = BENCH / "peers" / "visp_me_track.cpp"
BUILD = BENCH / "out" / "cpp-peer"
NOT_INSTALLED = "the C++ peer needs Debian's libvisp-dev: apt-get install libvisp-dev; skipped"
FAIL_PX = FailureProtocol().fail_px


@dataclass(frozen=True)
class Target:
    """One target: its scenario, and how the peer tracks it."""

    name: str
    what: str
    scenario: str
    overrides: tuple
    mode: str  # the peer's: ellipse / lines
    peer: str  # its ViSP classes
    range_px: int  # vpMe range at 640 px wide (scaled with the width)


TARGETS = {t.name: t for t in (
    Target("disc", "plain disc (disc-on-box)", "disc-on-box", (), "ellipse", "vpMeEllipse",
           25),
    Target("card", "plain card (card-plain-occlusion, no occluder)", "card-plain-occlusion",
           ("occluders=[]",), "lines", "4 x vpMeLine", 15),
)}
#: the peer's vpMe besides the range, the same for both targets: the sample step is in
#: degrees along the ellipse (120 sites) and in px along a line; threshold, mask and mu are
#: ViSP's tutorial values
ME = {"sample-step": 3.0, "threshold": 15000.0, "mask-size": 5, "mask-number": 180,
      "mu1": 0.5, "mu2": 0.5, "strip": 2, "clip-px": 3.0}
ELLIPSE_INIT_POINTS = 8
TOP_FUNCTIONS = 8


# --------------------------------------------------------------------------- the peer


def visp_flags():
    """``pkg-config --cflags --libs visp`` as a list, and ViSP's version; None if absent."""
    if shutil.which("pkg-config") is None:
        return None
    try:
        flags = subprocess.run(["pkg-config", "--cflags", "--libs", "visp"], capture_output=True,
                               text=True, check=True, timeout=30).stdout
        version = subprocess.run(["pkg-config", "--modversion", "visp"], capture_output=True,
                                 text=True, check=True, timeout=30).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return shlex.split(flags), version


def build_peer(flags, compiler):
    """The peer's executable, built with one g++ line (again only when the source or the line
    changed); returns its path and the line as it reads with pkg-config's output unexpanded."""
    BUILD.mkdir(parents=True, exist_ok=True)
    exe = BUILD / "visp_me_track"
    cmd = [compiler, "-O2", "-o", str(exe), str(SOURCE), *flags]
    stamp = BUILD / "visp_me_track.cmd"
    line = shlex.join(cmd)
    short = (f"{Path(compiler).name} -O2 -o {exe.relative_to(ROOT)} {SOURCE.relative_to(ROOT)} "
             f"$(pkg-config --cflags --libs visp)")
    if exe.is_file() and stamp.is_file() and stamp.read_text() == line \
            and exe.stat().st_mtime >= SOURCE.stat().st_mtime:
        return exe, short
    print(f"building the peer: {short}", flush=True)
    p = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if p.returncode != 0:
        sys.exit(f"the C++ peer did not build ({compiler} exited with {p.returncode}):\n"
                 f"{p.stderr.strip()}")
    stamp.write_text(line)
    return exe, short


def peer_settings(target, width):
    """The peer's options for ``target`` at ``width`` px (its range scaled with the width)."""
    settings = {"range": max(5, round(target.range_px * width / 640)), **ME}
    if target.mode != "lines":
        del settings["clip-px"]  # the sides' option
    return settings


def peer_inputs(target, ds, folder):
    """The frame list and the initialisation file of the peer (frame 0's truth: points of the
    rim, or the 4 corners)."""
    folder.mkdir(parents=True, exist_ok=True)
    frames = folder / "frames.txt"
    frames.write_text("".join(f"{ds.frame_path(k)}\n" for k in range(ds.n_frames)))
    if target.mode == "ellipse":
        uv = np.asarray(ds.contours()[0][0])
        points = uv[:: len(uv) // ELLIPSE_INIT_POINTS][:ELLIPSE_INIT_POINTS]
    else:
        points = true_corners(ds.truth().iloc[0].to_dict())
    init = folder / "init.txt"
    np.savetxt(init, points, fmt="%.6f")
    return frames, init


def run_peer(exe, target, inputs, settings):
    """The peer's per-frame table (frame, ms, status, sites, its result)."""
    args = [str(exe), target.mode, *map(str, inputs)]
    for key, value in settings.items():
        args += [f"--{key}", f"{value:g}" if isinstance(value, float) else str(value)]
    p = subprocess.run(args, capture_output=True, text=True, check=False, timeout=900)
    if p.returncode != 0:
        sys.exit(f"the peer failed on {target.name} (exit {p.returncode}): {p.stderr.strip()}")
    return pd.read_csv(io.StringIO(p.stdout), sep="\t", comment="#")


def peer_ms(df):
    return float(np.median(df[df["status"] == "ok"]["ms"]))


def ellipse_points(r, n=1024):
    """``n`` points (n, 2) px on the peer's ellipse, from its centre and second moments (the
    rim of a uniform ellipse is where the Mahalanobis distance to its centre is 2)."""
    L = np.linalg.cholesky(np.array([[r.n20, r.n11], [r.n11, r.n02]]))
    t = np.linspace(0.0, 2 * np.pi, n, endpoint=False)
    return np.array([r.uc, r.vc]) + 2.0 * (L @ np.stack([np.cos(t), np.sin(t)])).T


def polygon_points(corners, n=1024):
    """``n`` points (n, 2) px uniform in arc length on the closed polygon ``corners``."""
    a, b = corners, np.roll(corners, -1, axis=0)
    cum = np.concatenate([[0.0], np.cumsum(np.linalg.norm(b - a, axis=1))])
    s = np.linspace(0.0, cum[-1], n, endpoint=False)
    i = np.searchsorted(cum, s, side="right") - 1
    w = ((s - cum[i]) / (cum[i + 1] - cum[i]))[:, None]
    return (1 - w) * a[i] + w * b[i]


def peer_accuracy(target, df, ds):
    """The peer's contour error (mean and max, px, over frames 1.. tracked within FAIL_PX:
    the distance of its curve to the true visible outline), its corner error (mean, px; the
    card) and the frames it lost or had more than FAIL_PX off (it is not re-initialised)."""
    uv, flags = ds.contours()
    truth = ds.truth()
    symmetric = target.mode == "ellipse"
    errs, corner, failed = [], [], 0
    for r in df[df["frame"] > 0].itertuples():
        k = int(r.frame)
        if r.status != "ok":
            failed += 1
            continue
        if symmetric:
            pts = ellipse_points(r)
        else:
            est = np.array([[getattr(r, f"u{i}"), getattr(r, f"v{i}")] for i in range(4)])
            pts = polygon_points(est)
        e = contour_to_curve_error(pts, np.asarray(uv[k]), None if symmetric else flags[k])
        if not np.isfinite(e) or e > FAIL_PX:
            failed += 1
            continue
        errs.append(e)
        if not symmetric:
            corner.append(corner_errors(est, true_corners(truth.iloc[k].to_dict()))[1])
    return {"peer_err": float(np.mean(errs)) if errs else np.nan,
            "peer_err_max": float(np.max(errs)) if errs else np.nan,
            "peer_corner": float(np.mean(corner)) if corner else np.nan,
            "peer_fail": failed}


# --------------------------------------------------------------------------- the seed tracker


def run_seed(ds):
    """The per-frame rows of one seed-tracker run (the replay protocol: started on frame 0
    from the truth, re-initialised after a failure) and its contours."""
    return run_tracker(make_tracker_factory("seed", ds.fps), ds)


def seed_ms(rows):
    return float(np.median([r["step_ms"] for r in rows
                            if r["event"] == "track" and "step_ms" in r]))


def seed_accuracy(ds, rows, contours):
    df = frame_table(ds, rows, contours)
    s = summarize(df, ds.fps)
    scored = df[df["scored"]]
    corner = s["corner_mean_mean_px"]
    return {"seed_err": s["contour_error_mean_px"],
            "seed_err_max": float(scored["contour_error_px"].max()),
            "seed_corner": np.nan if corner is None else corner,
            "seed_fail": s["failures"]}


def _function_name(key):
    filename, line, name = key
    if filename == "~":
        return name
    path = Path(filename)
    if "site-packages" in path.parts:  # a package's module: from the package on
        path = Path(*path.parts[path.parts.index("site-packages") + 1:])
    else:
        try:
            path = path.resolve().relative_to(ROOT)
        except ValueError:
            path = Path(*path.parts[-2:])
    return f"{path}:{line} {name}"


def python_calls(ds, target):
    """cProfile over the seed tracker's ``track`` calls alone (a run of its own, started on
    frame 0 from the truth, not re-initialised): calls per frame, and the most-called."""
    tracker = make_tracker_factory("seed", ds.fps, ds.camera)()
    frames = list(ds.frames())
    tracker.init(frames[0].image, np.array(ds.contours()[0][0]))
    prof = cProfile.Profile()
    times = []
    for f in frames[1:]:
        t0 = time.perf_counter()
        prof.enable()
        tracker.track(f.image)
        prof.disable()
        times.append(1e3 * (time.perf_counter() - t0))
    n = len(frames) - 1
    stats = {k: v for k, v in pstats.Stats(prof).stats.items() if "_lsprof" not in k[2]}
    total = sum(v[1] for v in stats.values())
    builtin = sum(v[1] for k, v in stats.items() if k[0] == "~")
    row = {"target": target.name, "frames": n, "calls": total / n,
           "python": (total - builtin) / n, "builtin": builtin / n,
           "profiled_ms": float(np.median(times))}
    top = sorted(stats.items(), key=lambda kv: -kv[1][1])[:TOP_FUNCTIONS]
    top_rows = [{"target": target.name, "function": _function_name(k), "calls": v[1] / n,
                 "own_ms": 1e3 * v[2] / n} for k, v in top]
    return row, top_rows


def grey_ms(ds):
    """Median and p95 (ms) of the RGB -> grey conversion that the seed tracker does in its
    step (in its predict stage), timed alone; the peer's frames are grey before it starts."""
    times = []
    for f in ds.frames():
        t0 = time.perf_counter()
        to_gray(f.image)
        times.append(1e3 * (time.perf_counter() - t0))
    return {"median_ms": float(np.median(times)), "p95_ms": float(np.percentile(times, 95))}


def _stage_rank(stage):
    return STAGE_ORDER.index(stage) if stage in STAGE_ORDER else len(STAGE_ORDER)


# --------------------------------------------------------------------------- the run


def dataset_for(target, frames, size, cache):
    """The target's dataset at ``size`` (rendered into ``cache`` unless it is there)."""
    spec, spec_path = load_scenario(target.scenario, [*target.overrides, f"frames={frames}"])
    spec = with_image_size(spec, *size)
    key = hashlib.sha256(json.dumps(spec.resolved(), sort_keys=True).encode()).hexdigest()
    out = cache / f"{target.name}-{size[0]}x{size[1]}-{frames}-{key[:12]}"
    if not (out / "manifest.json").is_file():
        print(f"rendering {target.name} ({target.scenario}"
              + "".join(f" --set {o}" for o in target.overrides)
              + f", {frames} frames, {size[0]}x{size[1]}) into {out}", flush=True)
        generate(spec, out, base_dir=spec_path.parent, force=out.exists())
    return open_dataset(out)


def load_text():
    return " / ".join(f"{x:.2f}" for x in os.getloadavg())


def bench_target(exe, target, ds, rounds):
    """Alternating rounds on one target; prints them and returns the closing-table row, the
    rounds' rows, the seed's stage rows, the call-count rows and the peer's settings row."""
    load = load_text()
    w, h = ds.camera.width, ds.camera.height
    print(f"\n{target.name}: {target.what}, {w}x{h}, {ds.n_frames} frames, {rounds} "
          f"alternating rounds (peer, seed), load {load} at the start", flush=True)
    settings = peer_settings(target, w)
    inputs = peer_inputs(target, ds, BUILD / f"run-{target.name}")
    run_peer(exe, target, inputs, settings)  # warm-up: page cache, dynamic loading
    run_seed(ds)  # warm-up: compiled kernels, caches
    peer_runs, seed_runs, round_rows, ratios = [], [], [], []
    for k in range(rounds):
        peer_runs.append(run_peer(exe, target, inputs, settings))
        seed_runs.append(run_seed(ds))
        p, s = peer_ms(peer_runs[-1]), seed_ms(seed_runs[-1][0])
        ratios.append(s / p)
        round_rows.append({"target": target.name, "round": k + 1, "peer_ms": p, "seed_ms": s,
                           "ratio": ratios[-1], "load": round(os.getloadavg()[0], 2)})
        print(f"  round {k + 1}: peer {p:.3f} ms, seed {s:.2f} ms, seed / peer "
              f"{ratios[-1]:.1f}x", flush=True)
    first = peer_runs[0]
    for other in peer_runs[1:]:  # the peer is deterministic: every round tracked the same
        cols = [c for c in first.columns if c not in ("ms",)]
        if not first[cols].equals(other[cols]):
            print("  note: the peer's results differ between rounds", flush=True)
            break
    row = {"target": target.what, "peer": target.peer, "size": f"{w}x{h}",
           "frames": ds.n_frames, "load": load,
           "peer_ms": float(np.median(pd.concat(peer_runs).query("status == 'ok'")["ms"])),
           "seed_ms": seed_ms([r for rows, _ in seed_runs for r in rows]),
           "ratio": float(np.median(ratios)), "ratio_min": min(ratios),
           "ratio_max": max(ratios), "ratio_range": f"{min(ratios):.1f}-{max(ratios):.1f}",
           **peer_accuracy(target, first, ds), **seed_accuracy(ds, *seed_runs[0])}
    stage_df = pd.DataFrame([{k: v for k, v in r.items() if k != "H"}
                             for rows, _ in seed_runs for r in rows])
    stages = {k.removesuffix("_ms"): t for k, t in stage_timing(stage_df).items()}
    stage_rows = [{"target": target.name, "stage": stage, "median_ms": t["median_ms"],
                   "p95_ms": t["p95_ms"]}
                  for stage, t in sorted(stages.items(), key=lambda kv: _stage_rank(kv[0]))]
    grey = grey_ms(ds)
    stage_rows.insert(1, {"target": target.name, "stage": "(of predict: RGB to grey)",
                          "median_ms": grey["median_ms"], "p95_ms": grey["p95_ms"]})
    print("  seed stages (all rounds):")
    for r in stage_rows:
        print(f"    {r['stage']:<26} median {r['median_ms']:6.2f} ms   p95 "
              f"{r['p95_ms']:6.2f} ms")
    calls, top = python_calls(ds, target)
    row["calls"] = calls["calls"]
    print(f"  seed Python calls per step (cProfile): {calls['calls']:.0f} "
          f"({calls['python']:.0f} to Python functions, {calls['builtin']:.0f} built-in)")
    sites = first[first["status"] == "ok"]["sites"]
    settings_row = {"target": target.name, "peer": target.peer, **settings,
                    "sites": float(np.median(sites)) if len(sites) else np.nan,
                    "init": "8 true rim points, least squares" if target.mode == "ellipse"
                    else "the 4 true corners (each side between them, 15 % in from each end)"}
    return row, round_rows, stage_rows, (calls, top), settings_row


MAIN_COLUMNS = [
    ("target", "target"), ("peer", "peer (ViSP)"), ("size", "size (px)"), ("frames", "frames"),
    ("load", "load at start (1/5/15 min)"), ("peer_ms", "peer (ms/frame)"),
    ("seed_ms", "seed (ms/frame)"), ("ratio", "seed / peer (median of rounds)"),
    ("ratio_range", "seed / peer, rounds' range"),
    ("peer_err", "peer contour error (px)"), ("seed_err", "seed contour error (px)"),
    ("peer_corner", "peer corner error (px)"), ("seed_corner", "seed corner error (px)"),
    ("peer_fail", f"peer frames lost or > {FAIL_PX:g} px"), ("seed_fail", "seed failures"),
    ("calls", "seed Python calls per frame")]
STAGE_ORDER = ("predict", "measure", "update", "match", "total")


def accuracy_rows(target, row):
    """The accuracy section's two rows (peer, seed) of one target."""
    return [{"target": target.name, "tracker": who, "err": row[f"{key}_err"],
             "err_max": row[f"{key}_err_max"], "corner": row[f"{key}_corner"],
             "fail": row[f"{key}_fail"]}
            for who, key in ((target.peer, "peer"), ("seed", "seed"))]


def write(targets, rows, round_rows, stage_rows, call_rows, top_rows, settings_rows, rounds,
          build, start_load, out_dir):
    """The tables (docs/benchmarks/cpp-peer.md and .json, or into ``out_dir``)."""
    return write_tables(
        "cpp-peer", "The seed tracker against a C++ moving-edges tracker (ViSP) on the same "
        "frames",
        [(f"Median time per frame over {rounds} alternating rounds, and accuracy against the "
          "exact truth", MAIN_COLUMNS, rows),
         ("Accuracy against the exact truth, frames 1 to the last",
          [("target", "target"), ("tracker", "tracker"), ("err", "contour error, mean (px)"),
           ("err_max", "contour error, max (px)"), ("corner", "corner error, mean (px)"),
           ("fail", f"frames lost or > {FAIL_PX:g} px (peer) / failures (seed)")],
          [r for t, row in zip(targets, rows, strict=True) for r in accuracy_rows(t, row)]),
         ("The peer: ViSP's classes and settings",
          [("target", "target"), ("peer", "ViSP classes"), ("range", "range (px)"),
           ("sample-step", "sample step (deg on the ellipse, px on a line)"),
           ("threshold", "threshold"), ("mask-size", "mask size (px)"),
           ("mask-number", "masks"), ("mu1", "mu1"), ("mu2", "mu2"), ("strip", "strip (px)"),
           ("clip-px", "lines kept between corners, margin (px)"),
           ("sites", "moving edges kept (median)"), ("init", "initialised from")],
          settings_rows),
         ("The seed tracker's stages (all rounds)",
          [("target", "target"), ("stage", "stage"), ("median_ms", "median (ms)"),
           ("p95_ms", "p95 (ms)")], stage_rows),
         ("Python calls per seed step (cProfile, a run of its own)",
          [("target", "target"), ("frames", "frames"), ("calls", "calls per frame"),
           ("python", "to Python functions"), ("builtin", "to built-ins (C)"),
           ("profiled_ms", "step under the profiler (ms)")], call_rows),
         ("The most-called functions in a seed step",
          [("target", "target"), ("function", "function"), ("calls", "calls per frame"),
           ("own_ms", "own time per frame, profiled (ms)")], top_rows),
         ("Each round",
          [("target", "target"), ("round", "round"), ("peer_ms", "peer (ms/frame)"),
           ("seed_ms", "seed (ms/frame)"), ("ratio", "seed / peer"),
           ("load", "load after the round (1 min)")], round_rows)],
        " ".join(["python bench/bench_cpp_peer.py", *sys.argv[1:]]),
        notes=[
            f"The peer is bench/peers/visp_me_track.cpp, built by the script: `{build}`. It "
            "decodes every frame to 8-bit grey (vpImageIo) before the first, and times the "
            "tracking calls alone (std::chrono::steady_clock): vpMeEllipse::track on the "
            "disc; on the card the four vpMeLine::track, their four intersections and the "
            "step that keeps each side's moving edges between its corners (ViSP's "
            "vpMeLine otherwise grows past the corners along the wood grain and turns).",
            "The seed tracker's time is its step (TrackStep over run_tracker, as "
            "bench_tracker.py measures it) on RGB frames decoded once before the rounds: it "
            "includes its RGB to grey conversion (timed alone in the stage table) and its "
            "colour model, "
            "which the grey peer has no counterpart of. It searches 128 normals "
            "(ShapeTrackerConfig.n_samples) and then iterates its perspective matching; the "
            "peer's moving edges per frame are in its settings' table.",
            "The card keeps the catalogue's gentle motion (at most 3 px a frame) and the "
            "peer a 15 px range there: with 25 px vpMeLine already takes wood-grain edges near "
            "the sides (up to 9 px off), and with a hand-held motion like the disc's (up to "
            "30 px a frame) no setting tried held the card well: a range under 30 px loses it "
            "at its fastest frame, and at 30-40 px only thresholds near 25000 keep it, 4-12 "
            "px off at times (ViSP keeps, among the edges within range above the threshold, "
            "the one whose contrast is most like the last frame's). The disc's white-on-dark "
            "rim has no such rival: ranges of 15 to 30 px all follow it within 0.7 px.",
            "Both start on frame 0 from the truth. The seed tracker runs the replay "
            f"protocol (a failure above {FAIL_PX:g} px is re-initialised 5 frames later); "
            "the peer is never re-initialised, and its frames lost or above "
            f"{FAIL_PX:g} px are counted instead. Contour errors are means over the frames "
            "tracked within that bound: the distance of the tracked outline (the peer's "
            "ellipse or quadrilateral sampled at 1024 points; the seed tracker's contour) "
            "to the true outline; corner errors are the mean distance of the 4 corners.",
            "The ratio is taken round by round (peer, then seed, in the same round) and its "
            "median reported: on a shared 2-core machine the load drifts within a run. The "
            "load is the machine's (1/5/15-minute averages), at the start of each target and "
            f"after each round; at the start of the run it was {start_load}.",
            "Python calls: cProfile's count of every call (Python functions and built-ins) "
            "inside the seed tracker's track(), over a separate run, divided by the frames.",
            "Goal (issue 22): seed / vpMeEllipse <= 2 on the plain disc, in the same round."],
        out_dir=out_dir)


def main():
    interrupt_on_sigterm()  # a killed run removes its partial dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--target", nargs="+", choices=list(TARGETS), default=list(TARGETS))
    ap.add_argument("--frames", type=int, default=100)
    ap.add_argument("--size", default="640x480", help="WxH (the intrinsics scale with it)")
    ap.add_argument("--rounds", type=int, default=7)
    ap.add_argument("--cache", type=Path, default=BUILD / "data",
                    help="where the datasets are rendered and reused")
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    found = visp_flags()
    if found is None:
        print(NOT_INSTALLED)
        return 0
    compiler = os.environ.get("CXX") or shutil.which("g++")
    if compiler is None:
        print("the C++ peer needs a C++ compiler beside libvisp-dev: apt-get install g++; "
              "skipped")
        return 0
    flags, version = found
    w, h = (int(x) for x in args.size.lower().split("x"))
    start_load = load_text()
    print(f"ViSP {version}; load {start_load} at the start")
    exe, build = build_peer(flags, compiler)
    args.cache.mkdir(parents=True, exist_ok=True)
    datasets = {name: Preloaded(dataset_for(TARGETS[name], args.frames, (w, h), args.cache))
                for name in args.target}
    rows, round_rows, stage_rows, call_rows, top_rows, settings_rows = [], [], [], [], [], []
    for name, ds in datasets.items():
        row, rr, sr, (calls, top), settings = bench_target(exe, TARGETS[name], ds, args.rounds)
        rows.append(row)
        round_rows += rr
        stage_rows += sr
        call_rows.append(calls)
        top_rows += top
        settings_rows.append(settings)
    print(f"\nmedian ms per frame, seed / peer ratio (median of rounds, min-max), accuracy "
          f"against the truth (mean contour error px; corners px; peer frames lost or > "
          f"{FAIL_PX:g} px / seed failures); goal: seed / vpMeEllipse <= 2 on the disc")
    print(f"{'target':<7} {'peer':<13} {'load at start':<19} {'peer ms':>8} {'seed ms':>8} "
          f"{'seed/peer':>18}  {'peer px':>8} {'seed px':>8} {'corners peer/seed':>18} "
          f"{'fail':>6} {'calls':>6}")
    for name, r in zip(datasets, rows, strict=True):
        corners = "" if np.isnan(r["peer_corner"]) else \
            f"{r['peer_corner']:.3f} / {r['seed_corner']:.3f}"
        print(f"{name:<7} {r['peer']:<13} {r['load']:<19} {r['peer_ms']:8.3f} "
              f"{r['seed_ms']:8.2f} {r['ratio']:7.1f}x ({r['ratio_min']:.1f}-"
              f"{r['ratio_max']:.1f})  {r['peer_err']:8.3f} {r['seed_err']:8.3f} "
              f"{corners:>18} {r['peer_fail']:>2d} / {r['seed_fail']:<2d} {r['calls']:6.0f}")
    if "disc" in datasets:
        r = rows[list(datasets).index("disc")]
        verdict = "met" if r["ratio"] <= 2 else f"missed, {r['ratio'] / 2:.1f} times over"
        print(f"goal seed / vpMeEllipse <= 2 on the disc: {r['ratio']:.1f}x, {verdict}")
    md = write([TARGETS[n] for n in datasets], rows, round_rows, stage_rows, call_rows,
               top_rows, settings_rows, args.rounds, build, start_load, args.out)
    print(f"tables: {md}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
