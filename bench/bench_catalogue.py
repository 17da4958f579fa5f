"""The catalogue at three image sizes: every tracker's failures and error, textureless
scenarios beside their textured twins (a command, not a test: it renders a lot).

For each scenario and each size (``--sizes``, default 320x240 640x480 1280x960, the
intrinsics scaled with the image) it renders the dataset into ``--cache`` (reused when
it is there: the folder name carries the spec's content hash), scores every tracker
with the replay protocol, and prints one line a tracker: failures per 100 frames,
mean contour error (px), and for the seed tracker the longest time its contour stayed
on an occluder's edge after the occluder had left (frames; see
:func:`stuck_after_occlusion`). A textureless scenario (one whose target has a flat
``color``) is also rendered as its **textured twin**: the same spec with the colour
removed (a B-spline, polygon or ellipse target then carries its pattern texture, a
leaf or book its own), and the line shows the seed tracker's error on the twin and the
difference. Writes docs/benchmarks/catalogue.md and catalogue.json (or into ``--out``):
every line, and per scenario and size the seed tracker beside the best baseline (the fewest
failures among the other trackers run).

Usage: .venv/bin/python bench/bench_catalogue.py [--scenario NAME ...] [--sizes WxH ...]
                                                 [--frames N] [--cache DIR]
                                                 [--trackers seed ecc ...] [--out DIR]
"""

import argparse
import copy
import hashlib
import json
import sys
from pathlib import Path

import numpy as np
from provenance import write_tables

from vsreplay.dataset import open_dataset
from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.replay.evaluation import frame_table, summarize
from vsreplay.replay.registry import make_tracker_factory
from vsreplay.replay.runner import run_tracker
from vsreplay.synth.generate import generate, with_image_size
from vsreplay.synth.scenarios import list_scenarios, load_scenario
from vsreplay.synth.spec import parse_spec

TRACKERS = ("seed", "ecc", "klt", "orb", "sift")
STEREO_OR_POINTS = ("tetrahedron", "square5")


def textured_twin(spec):
    """The same scenario with the target's flat colour removed (None if it has none)."""
    if getattr(spec.target, "color", None) is None:
        return None
    data = copy.deepcopy(spec.resolved())
    data["target"]["color"] = None
    data["name"] = f"{spec.name}-textured"
    return parse_spec(data, f"{spec.name} (textured twin)")


def stuck_after_occlusion(df, after=1):
    """Longest run of frames (after the true occluded fraction has dropped to 0 following
    an occlusion) in which the seed contour's error stays above 2 px: an edge left on
    the occluder's side. 0 when the scenario has no occlusion."""
    occ = df["occluded_fraction"].to_numpy()
    err = df["contour_error_px"].to_numpy()
    was = np.maximum.accumulate(occ > 0.02)
    longest = run = 0
    for k in range(len(df)):
        if was[k] and occ[k] <= 0.0 and df["event"].iloc[k] == "track":
            run = run + 1 if err[k] > 2.0 else 0
            longest = max(longest, run)
        else:
            run = 0
    return longest


def dataset_for(spec, spec_path, size, frames, cache):
    w, h = size
    spec = with_image_size(spec, w, h)
    if frames:
        spec = parse_spec({**spec.resolved(), "frames": frames}, spec.name)
    key = hashlib.sha256(json.dumps(spec.resolved(), sort_keys=True).encode()).hexdigest()
    out = cache / f"{spec.name}-{w}x{h}-{key[:12]}"
    if not (out / "manifest.json").is_file():
        generate(spec, out, base_dir=spec_path.parent, force=out.exists())
    return open_dataset(out)


def score(ds, tracker):
    rows, contours = run_tracker(make_tracker_factory(tracker, ds.fps), ds)
    df = frame_table(ds, rows, contours)
    return df, summarize(df, ds.fps)


def best_baselines(rows):
    """Per (scenario, size): the seed tracker's line beside the fewest failures among the
    other trackers (and which ones have that many)."""
    out = []
    keys = list(dict.fromkeys((r["scenario"], r["size"]) for r in rows))
    for key in keys:
        group = [r for r in rows if (r["scenario"], r["size"]) == key]
        seed = next((r for r in group if r["tracker"] == "seed"), None)
        others = [r for r in group if r["tracker"] != "seed"]
        if seed is None or not others:
            continue
        best = min(r["fail"] for r in others)
        which = ", ".join(r["tracker"].upper() for r in others if r["fail"] == best)
        out.append({"scenario": key[0], "size": key[1], "seed_fail": seed["fail"],
                    "seed_err": seed["err"], "stuck": seed.get("stuck"),
                    "twin_err": seed.get("twin_err"), "diff": seed.get("diff"),
                    "best_fail": best, "best": which})
    return out


def write(rows, frames, out_dir):
    """The tables (docs/benchmarks/catalogue.md and .json, or into ``out_dir``)."""
    length = "each spec's own length" if not frames else f"{frames} frames"
    sections = [(f"Every tracker on every planar scenario and size ({length})",
                 [("scenario", "scenario"), ("size", "size (px)"), ("tracker", "tracker"),
                  ("fail", "failures per 100 frames"), ("err", "contour error (px)"),
                  ("stuck", "stuck after occlusion (frames)"),
                  ("twin_err", "textured twin's error (px)"),
                  ("diff", "error minus twin's (px)")], rows)]
    best = best_baselines(rows)
    if best:
        sections.append(("The seed tracker against the best baseline",
                         [("scenario", "scenario"), ("size", "size (px)"),
                          ("seed_fail", "seed failures per 100 frames"),
                          ("seed_err", "seed contour error (px)"),
                          ("stuck", "stuck (frames)"), ("twin_err", "twin's error (px)"),
                          ("diff", "minus twin's (px)"),
                          ("best_fail", "best baseline failures per 100 frames"),
                          ("best", "which")], best))
    return write_tables(
        "catalogue", "The catalogue at several image sizes", sections,
        "python bench/bench_catalogue.py " + " ".join(sys.argv[1:]),
        notes=["Contour error: the mean over scored frames (px); failures per 100 processed "
               "frames, as the scorecard has them.",
               "Stuck: the longest run of frames with more than 2 px of error after an "
               "occluder had left (seed tracker only).",
               "Twin: the same scenario with the target's flat colour removed (textureless "
               "scenarios only), scored by the seed tracker.",
               "Goals: a textureless scenario has no failure and is at most 0.3 px worse than "
               "its textured twin; no scenario has more failures than the best baseline."],
        out_dir=out_dir)


def main():
    interrupt_on_sigterm()  # a killed run removes its partial dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", help="default: every planar catalogue scenario")
    ap.add_argument("--sizes", nargs="+", default=["320x240", "640x480", "1280x960"])
    ap.add_argument("--frames", type=int, default=0, help="0: each spec's own")
    ap.add_argument("--cache", type=Path, default=Path("datasets/out/bench-catalogue"))
    ap.add_argument("--trackers", nargs="+", default=list(TRACKERS))
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    rows = []
    names = args.scenario or [n for n, _d, _p in list_scenarios()]
    args.cache.mkdir(parents=True, exist_ok=True)
    print(f"{'scenario':<24} {'size':>9} {'tracker':<6} {'fail/100':>8} {'err px':>8} "
          f"{'stuck':>5} {'twin px':>8} {'diff':>7}")
    for name in names:
        spec, spec_path = load_scenario(name)
        if not spec.is_planar:
            continue
        twin = textured_twin(spec)
        for size in args.sizes:
            w, h = (int(x) for x in size.split("x"))
            ds = dataset_for(spec, spec_path, (w, h), args.frames, args.cache)
            twin_err = None
            if twin is not None:
                tds = dataset_for(twin, spec_path, (w, h), args.frames, args.cache)
                twin_err = score(tds, "seed")[1]["contour_error_mean_px"]
            for tracker in args.trackers:
                df, s = score(ds, tracker)
                err, fail = s["contour_error_mean_px"], s["failures_per_100_frames"]
                row = {"scenario": name, "size": size, "tracker": tracker, "fail": fail,
                       "err": err}
                line = (f"{name:<24} {size:>9} {tracker:<6} {fail:8.2f} "
                        f"{np.nan if err is None else err:8.3f}")
                if tracker == "seed":
                    row["stuck"] = stuck_after_occlusion(df)
                    line += f" {row['stuck']:5d}"
                    if twin_err is not None and err is not None:
                        row["twin_err"], row["diff"] = twin_err, err - twin_err
                        line += f" {twin_err:8.3f} {err - twin_err:+7.3f}"
                rows.append(row)
                print(line, flush=True)
    md = write(rows, args.frames, args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
