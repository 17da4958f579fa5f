"""How far the seed tracker's catalogue scores move when its start moves by 1e-7 px (a
command, not a test: it renders a lot).

A change of the tracker's arithmetic at the last bits (a compiled kernel summing in
another order, float32 rounding in a Lucas-Kanade) is a perturbation of that size. On a
well-conditioned sequence the scores do not move; on one where the tracker is near a
decision (a relocation, a failure, an edge between two candidates) a 1e-7 px change grows
to px within a few frames and the mean error and failure count of the sequence take
another value. This benchmark measures that spread, per planar catalogue scenario and
size (the datasets cached as bench_catalogue.py caches them): the default seed tracker
started on the true first contour as given, then ``--starts`` times on it shifted by
k x 1e-7 px (k = 1, 2, ...). A change of the tracker whose scores fall inside a
scenario's spread is not distinguishable from that sequence's own sensitivity. Writes
docs/benchmarks/sensitivity.md and sensitivity.json (or into ``--out``).

Usage: .venv/bin/python bench/bench_sensitivity.py [--scenario NAME ...] [--sizes WxH ...]
                                                   [--starts 3] [--cache DIR] [--out DIR]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from bench_catalogue import dataset_for
from bench_integrity import scenarios
from provenance import write_tables

from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.replay.evaluation import frame_table, summarize
from vsreplay.replay.registry import make_tracker_factory
from vsreplay.replay.runner import run_tracker

JITTER_PX = 1e-7


class Shifted:
    """A tracker whose every start contour is shifted by ``shift_px`` (px, both axes)."""

    def __init__(self, tracker, shift_px):
        self._tracker, self._shift_px = tracker, shift_px

    def init(self, image, contour_px):
        return self._tracker.init(image, np.asarray(contour_px, np.float64) + self._shift_px)

    def __getattr__(self, name):
        return getattr(self._tracker, name)


def scores(ds, shift_px):
    """(mean contour error px, failures per 100 frames) of the default seed tracker on
    ``ds`` started ``shift_px`` px off the given contour."""
    factory = make_tracker_factory("seed", ds.fps)
    rows, contours = run_tracker(lambda: Shifted(factory(), shift_px), ds)
    s = summarize(frame_table(ds, rows, contours), ds.fps)
    err, fail = s["contour_error_mean_px"], s["failures_per_100_frames"]
    return (np.nan if err is None else float(err)), (np.nan if fail is None else float(fail))


def line(name, size, runs):
    """The table row of one scenario and size from its runs [(err, fail), ...], the
    first at the given start."""
    err, fail = np.array(runs).T
    spread = float(np.nanmax(err) - np.nanmin(err)) if np.isfinite(err).any() else None
    return {"scenario": name, "size": size, "err": f"{err[0]:.4f}",
            "err_range": f"{np.nanmin(err):.4f}-{np.nanmax(err):.4f}",
            "spread": None if spread is None else round(spread, 4),
            "fail": round(fail[0], 2), "fail_range": f"{np.nanmin(fail):.2f}-{np.nanmax(fail):.2f}",
            "sensitive": "yes" if (spread or 0.0) > 0.005 or np.ptp(fail) > 0 else ""}


def write(rows, starts, out_dir):
    """The tables (docs/benchmarks/sensitivity.md and .json, or into ``out_dir``)."""
    cols = [("scenario", "scenario"), ("size", "size (px)"), ("err", "contour error (px)"),
            ("err_range", f"over {starts + 1} starts (px)"), ("spread", "spread (px)"),
            ("fail", "failures per 100 frames"), ("fail_range", f"over {starts + 1} starts"),
            ("sensitive", "moves by > 0.005 px or a failure")]
    return write_tables(
        "sensitivity", "The catalogue's scores under a 1e-7 px change of the start",
        [(f"The default seed tracker, the start as given and {starts} shifted by k x 1e-7 "
          "px", cols, rows)],
        "python bench/bench_sensitivity.py " + " ".join(sys.argv[1:]),
        notes=["A change of the tracker whose error and failures fall inside a scenario's "
               "range is indistinguishable from the sequence's own sensitivity to the "
               "last bits of its arithmetic (compare before/after tables against it).",
               "Failures: the replay protocol's (alignment error above 10 px, then 5 frames "
               "skipped and a new start), per 100 frames."],
        out_dir=out_dir)


def main():
    interrupt_on_sigterm()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", help="default: every planar catalogue scenario")
    ap.add_argument("--sizes", nargs="+", default=["320x240", "640x480", "1280x960"])
    ap.add_argument("--starts", type=int, default=3, help="shifted starts besides the given")
    ap.add_argument("--cache", type=Path, default=Path("datasets/out/bench-catalogue"))
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for spec, path in scenarios(args.scenario):
        for size in args.sizes:
            w, h = (int(v) for v in size.lower().split("x"))
            ds = dataset_for(spec, path, (w, h), 0, args.cache)
            runs = [scores(ds, k * JITTER_PX) for k in range(args.starts + 1)]
            rows.append(line(spec.name, size, runs))
            print("  ".join(f"{k}={v}" for k, v in rows[-1].items()), flush=True)
    print(write(rows, args.starts, args.out))


if __name__ == "__main__":
    main()
