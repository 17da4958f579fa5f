"""The seed tracker's integrity tests over the catalogue: what they cost in false alarms and
what they catch (a command, not a test: it renders a lot).

For each planar catalogue scenario and size (``--sizes``, default 320x240 640x480
1280x960; the datasets cached as bench_catalogue.py caches them) the seed tracker runs
four ways: as before the tests (``integrity=false``), with them (the default), with them
reporting but not moving the contour (``integrity_relocate=false``, to see when the
appearance test fires on its own), and so with the windowed NIS test on as well. Per
run: failures per 100 frames, mean contour error, frames reported "lost" per 100 (and by
which test), the longest run of frames reported "tracking" while the corner RMS error is
above 5 px, the first frame above 5 px and the first frame the appearance test fired, the
frames it fired on while the truth says the contour was right, and the median cost of the
tests. Writes
docs/benchmarks/integrity.md and integrity.json (or into ``--out``).

Usage: .venv/bin/python bench/bench_integrity.py [--scenario NAME ...] [--sizes WxH ...]
                                                 [--frames N] [--cache DIR] [--out DIR]
"""

import argparse
import sys
from pathlib import Path

import numpy as np
from bench_catalogue import STEREO_OR_POINTS, dataset_for, score
from provenance import write_tables

from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.synth.scenarios import list_scenarios, load_scenario

WAYS = (("before", "seed?integrity=false"), ("with", "seed"),
        ("report only", "seed?integrity_relocate=false"),
        ("nis too", "seed?integrity_relocate=false&integrity_nis=true"))
BAD_PX = 5.0


def tracking_while_wrong(df, bad_px=BAD_PX):
    """Longest run of consecutive frames reported "tracking" with a corner RMS error above
    ``bad_px`` (px); a frame of any other status or error ends a run."""
    if "corner_rms_px" not in df:
        return None
    bad = (df["status"].to_numpy() == "tracking") & (df["corner_rms_px"].to_numpy() > bad_px)
    longest = run = 0
    for b in bad:
        run = run + 1 if b else 0
        longest = max(longest, run)
    return longest


def false_fires(df, n, good_px=2.0):
    """Frames per 100 where the appearance test fired while the truth says the contour was
    fine: corner RMS below ``good_px`` (or, without corners, a contour error below half
    of it). Meaningful on the report-only runs, whose contour the test does not move."""
    fired = df["lost_reason"].to_numpy() == "appearance"
    if "corner_rms_px" in df:
        fine = df["corner_rms_px"].to_numpy() < good_px
    else:
        fine = df["contour_error_px"].to_numpy() < 0.5 * good_px
    return round(100.0 * float(np.sum(fired & fine)) / n, 2)


def first_frame(mask):
    """Index of the first True of ``mask``, or None."""
    idx = np.flatnonzero(np.asarray(mask, dtype=bool))
    return int(idx[0]) if len(idx) else None


def _round(v, digits):
    return None if v is None else round(float(v), digits)


def run_line(name, size, way, df, summary):
    """One table row of a run."""
    track = df["event"] == "track"
    n = max(int(track.sum()), 1)
    reasons = df.loc[track & (df["status"] == "lost"), "lost_reason"].value_counts()
    cost = df.loc[track, "t_integrity_ms"] if "t_integrity_ms" in df else None
    return {
        "scenario": name, "size": size, "way": way,
        "fail": _round(summary["failures_per_100_frames"], 2),
        "err": _round(summary["contour_error_mean_px"], 3),
        "corner": _round(summary["corner_rms_mean_px"], 3),
        "lost": round(100.0 * float(reasons.sum()) / n, 2),
        "by": ", ".join(f"{k} {v}" for k, v in reasons.items() if k) or "",
        "wrong_run": tracking_while_wrong(df),
        "first_bad": first_frame(df["corner_rms_px"].to_numpy() > BAD_PX)
        if "corner_rms_px" in df else None,
        "first_fire": first_frame(df["lost_reason"].to_numpy() == "appearance"),
        "false_fire": false_fires(df, n) if way.startswith("report") else None,
        "ms": None if cost is None or cost.isna().all() else round(float(cost.median()), 3),
    }


def scenarios(names):
    """The planar scenarios to run: ``names`` or the whole catalogue."""
    out = []
    for name, _, _ in list_scenarios():
        if names and name not in names:
            continue
        spec, path = load_scenario(name)
        if spec.target.kind not in STEREO_OR_POINTS:
            out.append((spec, path))
    return out


def write(rows, frames, out_dir):
    """The tables (docs/benchmarks/integrity.md and .json, or into ``out_dir``)."""
    length = "each spec's own length" if not frames else f"{frames} frames"
    cols = [("scenario", "scenario"), ("size", "size (px)"), ("way", "integrity"),
            ("fail", "failures per 100 frames"), ("err", "contour error (px)"),
            ("corner", "corner RMS (px)"), ("lost", "reported lost per 100 frames"),
            ("by", "lost frames by test"),
            ("wrong_run", "longest run tracking above 5 px (frames)"),
            ("first_bad", "first frame above 5 px"),
            ("first_fire", "first appearance fire"),
            ("false_fire", "fired while right, per 100 frames"),
            ("ms", "tests' median cost (ms)")]
    return write_tables(
        "integrity", "The seed tracker's integrity tests over the catalogue",
        [(f"Every planar scenario and size, four ways ({length})", cols, rows)],
        "python bench/bench_integrity.py " + " ".join(sys.argv[1:]),
        notes=["before: integrity=false (the tracker as it was); with: the default; report "
               "only: integrity_relocate=false (the appearance test reports lost but does "
               "not move the contour); nis too: the same with integrity_nis=true (the "
               "windowed NIS test, off by default).",
               "Failures: the replay protocol's (alignment error above 10 px, then 5 frames "
               "skipped and a new start); lost: frames the tracker itself reported lost, by "
               "the test that said so (edges, inliers, appearance).",
               "Longest run tracking above 5 px: consecutive frames reported tracking with "
               "the corner RMS error above 5 px (the acceptance: at most 3).",
               "Fired while right: frames the appearance test fired although the truth's "
               "corner RMS was below 2 px (without corners: contour error below 1 px), on "
               "the report-only rows (whose contour is the one the test judged)."],
        out_dir=out_dir)


def main():
    interrupt_on_sigterm()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", help="default: every planar catalogue scenario")
    ap.add_argument("--sizes", nargs="+", default=["320x240", "640x480", "1280x960"])
    ap.add_argument("--frames", type=int, default=0, help="0: each spec's own")
    ap.add_argument("--cache", type=Path, default=Path("datasets/out/bench-catalogue"))
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    args.cache.mkdir(parents=True, exist_ok=True)
    rows = []
    for spec, path in scenarios(args.scenario):
        for size in args.sizes:
            w, h = (int(v) for v in size.lower().split("x"))
            ds = dataset_for(spec, path, (w, h), args.frames, args.cache)
            for way, tracker in WAYS:
                df, summary = score(ds, tracker)
                row = run_line(spec.name, size, way, df, summary)
                rows.append(row)
                print("  ".join(f"{k}={v}" for k, v in row.items()), flush=True)
    print(write(rows, args.frames, args.out))


if __name__ == "__main__":
    main()
