"""Benchmark of the seed tracker against OpenCV ECC on the same frames (a command, not a test).

Generates (or reuses, with --dataset) 640x480 datasets, decodes their frames once into
memory, then runs the seed tracker and the ECC baseline over the same frames in
alternating rounds of the same run. Prints, per dataset and round, each tracker's
median time per frame and the ratio ECC / seed; the seed tracker's per-stage times
(median and p95, ms, over all rounds); and a closing table with the median ratio
over the rounds beside both trackers' accuracy (mean contour error, px; failures per
100 frames), so that "faster at equal or better accuracy" can be read off one line.
(Alternating rounds: on a shared 2-core machine the load drifts within a run; a
ratio taken round by round sees both trackers under the same load.)

Usage: .venv/bin/python bench/bench_tracker.py [--scenario NAME ...] [--frames 60]
                                               [--dataset DIR ...] [--rounds 5]
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from vsreplay.dataset import open_dataset
from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.replay.registry import make_tracker_factory
from vsreplay.replay.runner import run_tracker
from vsreplay.replay.scoring import frame_table, stage_timing, summarize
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
    """Alternating rounds on one dataset; prints them and returns the closing-table row."""
    print(f"\n{ds.manifest['scenario']}: {ds.camera.width}x{ds.camera.height}, "
          f"{ds.n_frames} frames, {rounds} alternating rounds")
    run("seed", ds)  # warm-up: compiled kernels, caches
    runs = {name: [] for name in TRACKERS}
    ratios = []
    for k in range(rounds):
        for name in TRACKERS:
            runs[name].append(run(name, ds))
        med = {name: step_median(r[-1]) for name, r in runs.items()}
        ratios.append(med["ecc"] / med["seed"])
        print(f"  round {k + 1}: seed {med['seed']:.2f} ms, ecc {med['ecc']:.2f} ms, "
              f"ratio {ratios[-1]:.2f}x")
    print("  seed stages (all rounds):")
    for stage, t in stage_timing(pd.concat(runs["seed"])).items():
        print(f"    {stage:<12} median {t['median_ms']:6.2f} ms   p95 {t['p95_ms']:6.2f} ms")
    row = {"dataset": ds.manifest["scenario"], "ratio": float(np.median(ratios)),
           "ratio_min": min(ratios), "ratio_max": max(ratios)}
    for name in TRACKERS:
        row[f"{name}_ms"] = step_median(pd.concat(runs[name]))
        row[f"{name}_err"], row[f"{name}_fail"] = accuracy(runs[name][0], ds.fps)
    return row


def main():
    interrupt_on_sigterm()  # a killed run removes its partial dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", default=["book-clean"])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--dataset", type=Path, nargs="+", help="existing datasets instead")
    ap.add_argument("--rounds", type=int, default=5)
    args = ap.parse_args()
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = args.dataset
        if not paths:
            paths = []
            for name in args.scenario:
                spec, spec_path = load_scenario(name, [f"frames={args.frames}"])
                paths.append(generate(spec, Path(tmp) / name, base_dir=spec_path.parent))
        for path in paths:
            rows.append(bench_dataset(Preloaded(open_dataset(path)), args.rounds))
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


if __name__ == "__main__":
    main()
