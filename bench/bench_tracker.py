"""Benchmark of the seed tracker against OpenCV ECC on the same frames (a command, not a test).

Generates (or reuses, with --dataset) a 640x480 dataset, runs the seed tracker and
the ECC baseline over the same frames in the same run, and prints the per-frame
time by stage (median and p95, ms), the whole-step medians, their ratio, and the
accuracy of both (mean contour error, px), so that "faster at equal or better
accuracy" can be read off one table.

Usage: .venv/bin/python bench/bench_tracker.py [--scenario book-clean] [--frames 60]
                                               [--dataset DIR]
"""

import argparse
import tempfile
from pathlib import Path

import numpy as np

from vsreplay.replay.runner import run_tracker
from vsreplay.replay.scoring import frame_table, make_tracker_factory, stage_timing
from vsreplay.synth.dataset import open_dataset
from vsreplay.synth.generate import generate
from vsreplay.synth.scenarios import load_scenario


def one(name, ds):
    rows, contours = run_tracker(make_tracker_factory(name, ds.fps), ds)
    df = frame_table(ds, rows, contours)
    tracked = df[df["event"] == "track"]
    steps = tracked["step_ms"].to_numpy(float)
    return {"stages": stage_timing(df), "median": float(np.median(steps)),
            "p95": float(np.percentile(steps, 95)),
            "error": float(np.nanmean(df[df["scored"]]["contour_error_px"])),
            "failures": int(df["failure"].sum())}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="book-clean")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--dataset", type=Path, help="an existing dataset instead")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        path = args.dataset
        if path is None:
            spec, spec_path = load_scenario(args.scenario, [f"frames={args.frames}"])
            path = generate(spec, Path(tmp) / "ds", base_dir=spec_path.parent)
        ds = open_dataset(path)
        print(f"dataset {ds.manifest['scenario']}, {ds.camera.width}x{ds.camera.height}, "
              f"{ds.n_frames} frames")
        seed = one("seed", ds)
        ecc = one("ecc", ds)
        for name, r in (("seed", seed), ("ecc", ecc)):
            print(f"{name}: step median {r['median']:.2f} ms, p95 {r['p95']:.2f} ms; "
                  f"contour error {r['error']:.3f} px, failures {r['failures']}")
            for stage, t in r["stages"].items():
                print(f"    {stage:<14} median {t['median_ms']:7.2f} ms"
                      f"   p95 {t['p95_ms']:7.2f} ms")
        print(f"ECC / seed time ratio: {ecc['median'] / seed['median']:.2f}x   (goal >= 5x)")


if __name__ == "__main__":
    main()
