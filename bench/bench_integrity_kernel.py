"""The appearance test's cell search: Python (``integrity._shift``) against the compiled
drop-in (:func:`vsreplay.replay.integrity_kernel.shift`), on the seed tracker's own
frames and homographies.

A textured book at 640x480 (book-clean, rendered into a temporary folder and removed at
the end, or ``--dataset DIR``) is tracked over ``--frames`` frames by the seed tracker;
every ``(gray, H)`` its appearance test was asked about is kept. Then, per call, both
forms run ``--rounds`` times, alternating which goes first, after one untimed warm-up
call each (the first compiles). Prints the median over calls of each call's median time
(ms) and the ratio, the compiled form's parts (its geometry, OpenCV's warp, the one
compiled call) and the agreement of the two (found cells, largest shift difference);
writes nothing.

Usage: .venv/bin/python bench/bench_integrity_kernel.py [--dataset DIR] [--frames N]
                                                        [--rounds R]
"""

import argparse
import tempfile
from pathlib import Path

import cv2
import numpy as np
from bench_match_loop import time_pair

from vsreplay.dataset import open_dataset
from vsreplay.replay import integrity
from vsreplay.replay import integrity_kernel as ik
from vsreplay.replay.shape_tracker import seed_tracker
from vsreplay.synth.generate import generate, with_image_size
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.spec import parse_spec

SCENARIO, SIZE = "book-clean", (640, 480)
MIN_NCC = 0.7


def dataset(frames, root):
    """SCENARIO at SIZE with ``frames`` frames, rendered under ``root``."""
    spec, path = load_scenario(SCENARIO)
    spec = with_image_size(spec, *SIZE)
    spec = parse_spec({**spec.resolved(), "frames": frames}, spec.name)
    return open_dataset(generate(spec, Path(root) / SCENARIO, base_dir=path.parent))


def integrity_calls(ds, frames):
    """The seed tracker over the first ``frames`` + 1 frames of ``ds``: its appearance
    template and the ``(gray, H)`` of every appearance test it ran."""
    uv, _ = ds.contours()
    tracker = seed_tracker(ds.fps)
    calls = []
    check = tracker._integrity

    def recording(gray, nis, dof):
        calls.append((gray.copy(), tracker.H.copy()))
        return check(gray, nis, dof)

    tracker._integrity = recording
    for frame in ds.frames():
        if frame.index > frames:
            break
        if frame.index == 0:
            tracker.init(frame.image, uv[0])
        else:
            tracker.track(frame.image)
    return tracker._appearance, calls


def parts(ctmpl, tmpl, gray, H):
    """The compiled form's three steps as calls: geometry, OpenCV's pyramid and warp,
    the compiled cells (their inputs computed once here)."""
    h, w = tmpl.ref.shape
    H = np.ascontiguousarray(H, np.float64)
    gw, gh = gray.shape[1], gray.shape[0]
    to_image, x0, y0, x1, y1, halvings, Mi, _ = ik._geometry(H, ctmpl.T_inv, w, h, gw, gh)

    def warp():
        src = gray[y0:y1, x0:x1]
        for _ in range(halvings):
            src = cv2.pyrDown(src)
        return cv2.warpPerspective(src, Mi, (w, h),
                                   flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
                                   borderMode=cv2.BORDER_REPLICATE)

    cur = warp()
    return (lambda: ik._geometry(H, ctmpl.T_inv, w, h, gw, gh), warp,
            lambda: ik._cells(cur, ctmpl.mask01, tmpl.ref, tmpl.centres, ctmpl.ref_sums,
                              ctmpl.windows, ctmpl.hessian, ctmpl.usable, to_image, gw, gh,
                              MIN_NCC))


def run(tmpl, calls, rounds):
    """Per call: (python, compiled) s (C, 2), the compiled parts' s (C, 3), and the
    agreement: cells found alike, cells compared, the largest shift difference where
    both found (reference px)."""
    ctmpl = ik.prepare(tmpl)
    times, part_times = [], []
    alike = total = 0
    worst = 0.0
    for gray, H in calls:
        def py(gray=gray, H=H):
            return integrity._shift(tmpl, gray, H, MIN_NCC)

        def nb(gray=gray, H=H):
            return ik.shift(ctmpl, tmpl, gray, H, MIN_NCC)

        (s0, f0, _), (s1, f1, _) = py(), nb()  # warm-up (and compilation)
        alike += int(np.sum(f0 == f1))
        total += len(f0)
        if (f0 & f1).any():
            worst = max(worst, float(np.max(np.abs(s0 - s1)[f0 & f1])))
        times.append(time_pair(py, nb, rounds))
        steps = parts(ctmpl, tmpl, gray, H)
        for fn in steps:
            fn()
        part_times.append([time_pair(fn, fn, rounds)[0] for fn in steps])
    return np.array(times), np.array(part_times), alike, total, worst


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", type=Path, help="a rendered dataset (default: book-clean "
                    "at 640x480, rendered into a temporary folder)")
    ap.add_argument("--frames", type=int, default=20, help="frames tracked")
    ap.add_argument("--rounds", type=int, default=21)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="bench_integrity_kernel_") as root:
        ds = open_dataset(args.dataset) if args.dataset else dataset(args.frames + 1, root)
        tmpl, calls = integrity_calls(ds, args.frames)
    if tmpl is None or not calls:
        raise SystemExit("no appearance template or no appearance test: nothing to time")
    times, part_times, alike, total, worst = run(tmpl, calls, args.rounds)
    ms = 1e3 * np.median(times, axis=0)
    geo, warp, cells = 1e3 * np.median(part_times, axis=0)
    h, w = tmpl.ref.shape
    print(f"reference {w}x{h} px, {len(tmpl.centres)} cells, {len(calls)} calls, "
          f"{args.rounds} rounds each (ms per call, median)")
    print(f"{'_shift':>10s} {'shift':>8s} {'ratio':>6s}   {'geometry':>8s} {'warp':>8s} "
          f"{'_cells':>8s}   {'found alike':>11s} {'max dshift px':>13s}")
    print(f"{ms[0]:10.3f} {ms[1]:8.3f} {ms[0] / ms[1]:6.2f}   {geo:8.3f} {warp:8.3f} "
          f"{cells:8.3f}   {100.0 * alike / total:10.1f}% {worst:13.2e}")


if __name__ == "__main__":
    main()
