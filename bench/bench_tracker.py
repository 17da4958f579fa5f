"""Benchmark of the seed tracker against OpenCV ECC on the same frames (a command, not a test).

Generates (or reuses, with --dataset) a 640x480 dataset, decodes its frames once into
memory, then runs the seed tracker and the ECC baseline over the same frames in
alternating rounds of the same run. Prints, per round, each tracker's median time per
frame and the ratio ECC / seed; then the per-stage times of the seed tracker (median
and p95, ms, over all rounds), the accuracy of both (mean contour error, px) and the
median ratio over the rounds, so that "faster at equal or better accuracy" can be
read off one table. (Alternating rounds: on a shared 2-core machine the load drifts
within a run; a ratio taken round by round sees both trackers under the same load.)

Usage: .venv/bin/python bench/bench_tracker.py [--scenario book-clean] [--frames 60]
                                               [--dataset DIR] [--rounds 3]
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np
import pandas as pd

from vsreplay.replay.runner import run_tracker
from vsreplay.replay.scoring import frame_table, make_tracker_factory, stage_timing
from vsreplay.synth.dataset import open_dataset
from vsreplay.synth.generate import generate
from vsreplay.synth.scenarios import load_scenario


class Preloaded:
    """A dataset whose frames are decoded once (PNG decoding is not the trackers' time)."""

    def __init__(self, ds):
        self._ds = ds
        self._frames = list(ds.frames())

    def frames(self, start=0, stop=None):
        return iter(self._frames[start:stop])

    def __getattr__(self, name):
        return getattr(self._ds, name)


def one(name, ds):
    rows, contours = run_tracker(make_tracker_factory(name, ds.fps), ds)
    df = frame_table(ds, rows, contours)
    return df


def summary(dfs):
    df = dfs[0]
    steps = np.concatenate([d[d["event"] == "track"]["step_ms"].to_numpy(float) for d in dfs])
    return {"median": float(np.median(steps)), "p95": float(np.percentile(steps, 95)),
            "error": float(np.nanmean(df[df["scored"]]["contour_error_px"])),
            "failures": int(df["failure"].sum())}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="book-clean")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--dataset", type=Path, help="an existing dataset instead")
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.dataset
        if path is None:
            spec, spec_path = load_scenario(args.scenario, [f"frames={args.frames}"])
            path = generate(spec, Path(tmp) / "ds", base_dir=spec_path.parent)
        ds = Preloaded(open_dataset(path))
        print(f"dataset {ds.manifest['scenario']}, {ds.camera.width}x{ds.camera.height}, "
              f"{ds.n_frames} frames; {args.rounds} alternating rounds")
        one("seed", ds)  # warm-up: compiled kernels, caches
        runs = {"seed": [], "ecc": []}
        ratios = []
        for k in range(args.rounds):
            for name in runs:
                runs[name].append(one(name, ds))
            med = {n: np.median(r[-1][r[-1]["event"] == "track"]["step_ms"]) for n, r in
                   runs.items()}
            ratios.append(med["ecc"] / med["seed"])
            print(f"round {k + 1}: seed {med['seed']:.2f} ms, ecc {med['ecc']:.2f} ms, "
                  f"ratio {ratios[-1]:.2f}x")
        for name, dfs in runs.items():
            r = summary(dfs)
            print(f"{name}: step median {r['median']:.2f} ms, p95 {r['p95']:.2f} ms; "
                  f"contour error {r['error']:.3f} px, failures {r['failures']}")
            for stage, t in stage_timing(pd.concat(dfs)).items():
                print(f"    {stage:<14} median {t['median_ms']:7.2f} ms"
                      f"   p95 {t['p95_ms']:7.2f} ms")
        print(f"ECC / seed time ratio: median {np.median(ratios):.2f}x over {args.rounds} "
              f"rounds (min {min(ratios):.2f}x, max {max(ratios):.2f}x; goal >= 5x)")


if __name__ == "__main__":
    main()
