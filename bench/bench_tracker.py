"""Benchmark of the seed tracker against OpenCV ECC on the same frames (a command, not a test).

Generates (or reuses, with --dataset) 640x480 datasets, decodes their frames once into
memory, then runs the seed tracker and the ECC baseline over the same frames in
alternating rounds of the same run. Prints, per dataset and round, each tracker's
median time per frame and the ratio ECC / seed; the seed tracker's per-stage times
(median and p95, ms, over all rounds); and a closing table with the median ratio
over the rounds beside both trackers' accuracy (mean contour error, px; failures per
100 frames), so that "faster at equal or better accuracy" can be read off one line.
(Alternating rounds: on a shared 2-core machine the load drifts within a run; a
ratio taken round by round sees both trackers under the same load.) Writes
docs/benchmarks/tracker.md and tracker.json (or into ``--out``).

Usage: .venv/bin/python bench/bench_tracker.py [--scenario NAME ...] [--frames 60]
                                               [--dataset DIR ...] [--rounds 5] [--out DIR]
"""

import argparse
import sys
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from provenance import write_tables

from vsreplay.dataset import open_dataset
from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.replay.evaluation import frame_table, stage_timing, summarize
from vsreplay.replay.registry import make_tracker_factory
from vsreplay.replay.runner import run_tracker
from vsreplay.synth.generate import generate
from vsreplay.synth.scenarios import load_scenario

TRACKERS = ("seed", "ecc")


class Preloaded:
    """A dataset whose frames are decoded once (PNG decoding is not the trackers' time)."""

    def __init__(self, ds):
        self._ds = ds
        self._frames = list(ds.frames())

    def frames(self, start=0, stop=None):
        return iter(self._frames[start:stop])

    def __getattr__(self, name):
        return getattr(self._ds, name)


def run(name, ds):
    """Frame table of tracker ``name`` over ``ds``."""
    rows, contours = run_tracker(make_tracker_factory(name, ds.fps), ds)
    return frame_table(ds, rows, contours)


def step_median(df):
    return float(np.median(df[df["event"] == "track"]["step_ms"]))


def accuracy(df, fps):
    """(mean contour error px, failures per 100 processed frames) of one run, as the
    scorecard has them."""
    s = summarize(df, fps)
    err, fail = s["contour_error_mean_px"], s["failures_per_100_frames"]
    return (np.nan if err is None else err), (np.nan if fail is None else fail)


def bench_dataset(ds, rounds):
    """Alternating rounds on one dataset; prints them and returns the closing-table row,
    the rounds' rows and the seed tracker's stage rows."""
    dataset = ds.manifest["scenario"]
    print(f"\n{dataset}: {ds.camera.width}x{ds.camera.height}, "
          f"{ds.n_frames} frames, {rounds} alternating rounds")
    run("seed", ds)  # warm-up: compiled kernels, caches
    runs = {name: [] for name in TRACKERS}
    ratios, round_rows = [], []
    for k in range(rounds):
        for name in TRACKERS:
            runs[name].append(run(name, ds))
        med = {name: step_median(r[-1]) for name, r in runs.items()}
        ratios.append(med["ecc"] / med["seed"])
        round_rows.append({"dataset": dataset, "round": k + 1, "seed_ms": med["seed"],
                           "ecc_ms": med["ecc"], "ratio": ratios[-1]})
        print(f"  round {k + 1}: seed {med['seed']:.2f} ms, ecc {med['ecc']:.2f} ms, "
              f"ratio {ratios[-1]:.2f}x")
    print("  seed stages (all rounds):")
    stage_rows = []
    for stage, t in stage_timing(pd.concat(runs["seed"])).items():
        stage_rows.append({"dataset": dataset, "stage": stage.removesuffix("_ms"),
                           "median_ms": t["median_ms"], "p95_ms": t["p95_ms"]})
        print(f"    {stage:<12} median {t['median_ms']:6.2f} ms   p95 {t['p95_ms']:6.2f} ms")
    row = {"dataset": dataset, "size": f"{ds.camera.width}x{ds.camera.height}",
           "frames": ds.n_frames, "ratio": float(np.median(ratios)),
           "ratio_min": min(ratios), "ratio_max": max(ratios)}
    for name in TRACKERS:
        row[f"{name}_ms"] = step_median(pd.concat(runs[name]))
        row[f"{name}_err"], row[f"{name}_fail"] = accuracy(runs[name][0], ds.fps)
    return row, round_rows, stage_rows


def write(rows, round_rows, stage_rows, rounds, out_dir):
    """The tables (docs/benchmarks/tracker.md and .json, or into ``out_dir``)."""
    return write_tables(
        "tracker", "The seed tracker against OpenCV ECC on the same frames",
        [(f"Median step time over {rounds} alternating rounds, and accuracy",
          [("dataset", "dataset"), ("size", "size (px)"), ("frames", "frames"),
           ("seed_ms", "seed step (ms)"), ("ecc_ms", "ECC step (ms)"),
           ("ratio", "ECC / seed (median of rounds)"), ("ratio_min", "ECC / seed, min"),
           ("ratio_max", "ECC / seed, max"), ("seed_err", "seed contour error (px)"),
           ("seed_fail", "seed failures per 100 frames"),
           ("ecc_err", "ECC contour error (px)"), ("ecc_fail", "ECC failures per 100 frames")],
          rows),
         ("The seed tracker's stages (all rounds)",
          [("dataset", "dataset"), ("stage", "stage"), ("median_ms", "median (ms)"),
           ("p95_ms", "p95 (ms)")], stage_rows),
         ("Each round",
          [("dataset", "dataset"), ("round", "round"), ("seed_ms", "seed step (ms)"),
           ("ecc_ms", "ECC step (ms)"), ("ratio", "ECC / seed")], round_rows)],
        "python bench/bench_tracker.py " + " ".join(sys.argv[1:]),
        notes=["Step times are medians over the tracked frames (re-initialisations left out); "
               "the frames are decoded once, before the rounds, so PNG decoding is not counted.",
               "Accuracy is the first round's: mean contour error over scored frames and "
               "failures per 100 processed frames, as the scorecard has them.",
               "Goals: seed <= 5 ms, ECC / seed >= 5x at equal or better accuracy."],
        out_dir=out_dir)


def main():
    interrupt_on_sigterm()  # a killed run removes its partial dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", default=["book-clean"])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--dataset", type=Path, nargs="+", help="existing datasets instead")
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    rows, round_rows, stage_rows = [], [], []
    with tempfile.TemporaryDirectory() as tmp:
        paths = args.dataset
        if not paths:
            paths = []
            for name in args.scenario:
                spec, spec_path = load_scenario(name, [f"frames={args.frames}"])
                paths.append(generate(spec, Path(tmp) / name, base_dir=spec_path.parent))
        for path in paths:
            row, rr, sr = bench_dataset(Preloaded(open_dataset(path)), args.rounds)
            rows.append(row)
            round_rows += rr
            stage_rows += sr
    print("\nmedian ms per frame, ECC / seed ratio (median of rounds, min-max), accuracy "
          "(mean contour error px, failures per 100 processed frames); goals: seed <= 5 ms, ratio "
          ">= 5x at equal or better accuracy")
    print(f"{'dataset':<22} {'seed ms':>8} {'ecc ms':>8} {'ratio':>16}   "
          f"{'seed px / fail':>16} {'ecc px / fail':>16}")
    for r in rows:
        print(f"{r['dataset']:<22} {r['seed_ms']:8.2f} {r['ecc_ms']:8.2f} "
              f"{r['ratio']:6.2f}x ({r['ratio_min']:.1f}-{r['ratio_max']:.1f})   "
              f"{r['seed_err']:9.3f} / {r['seed_fail']:4.1f} {r['ecc_err']:9.3f} / "
              f"{r['ecc_fail']:4.1f}")
    md = write(rows, round_rows, stage_rows, args.rounds, args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
