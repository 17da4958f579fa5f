"""The seed tracker's matching loop: Python (``ShapeTracker._match``) against the compiled
one (:func:`vsreplay.replay.match_loop.match_loop`), on the same frames and state.

For each scenario (rendered at 320x240 into a temporary folder, removed at the end) a
seed tracker runs over the frames; at every match both loops run ``--rounds`` times on
its inputs, alternating which goes first, after one untimed warm-up call each (the
first compiles), and the tracker then continues with ``_match``'s own result. "loop" is
``_match`` without the completion (``H_prev=None``: set-up and iterations) against
``match_loop``; "match" is ``_match`` with it against the drop-in
:func:`~vsreplay.replay.match_loop.match` (compiled loop, completion in Python). Prints
the median over frames of each frame's median time (ms) and the ratio; writes nothing.

Usage: .venv/bin/python bench/bench_match_loop.py [--scenario NAME ...] [--frames N]
                                                  [--rounds R]
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from vsreplay.dataset import open_dataset
from vsreplay.replay import match_loop as ml
from vsreplay.replay.shape_tracker import seed_tracker
from vsreplay.synth.generate import generate, with_image_size
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.spec import parse_spec

SCENARIOS = ("book-clean", "card-plain-occlusion", "disc-on-box")


def dataset(name, frames, root):
    """Scenario ``name`` at 320x240 with ``frames`` frames, rendered under ``root``."""
    spec, path = load_scenario(name)
    spec = with_image_size(spec, 320, 240)
    spec = parse_spec({**spec.resolved(), "frames": frames}, spec.name)
    return open_dataset(generate(spec, Path(root) / name, base_dir=path.parent))


def _seconds(fn):
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def time_pair(a, b, rounds):
    """Median seconds of ``a()`` and of ``b()`` over ``rounds`` rounds, the order
    alternating from round to round."""
    ta, tb = [], []
    for r in range(rounds):
        if r % 2:
            tb.append(_seconds(b))
            ta.append(_seconds(a))
        else:
            ta.append(_seconds(a))
            tb.append(_seconds(b))
    return float(np.median(ta)), float(np.median(tb))


def run(ds, rounds):
    """Per matched frame: (python loop, compiled loop, python match, drop-in match) s,
    and the iterations ``_match`` ran; (F, 4) and (F,)."""
    uv, _ = ds.contours()
    tracker = seed_tracker(ds.fps)
    orig = tracker._match
    times, iterations = [], []

    def timed(gray, H0, edges=None, H_prev=None):
        def py_loop():
            orig(gray, H0, edges, None)

        def nb_loop():
            ml.match_loop(tracker, gray, H0, edges)

        def py_match():
            orig(gray, H0, edges, H_prev)

        def nb_match():
            ml.match(tracker, gray, H0, edges, H_prev)

        for fn in (py_loop, nb_loop, py_match, nb_match):  # warm-up (and compilation)
            fn()
        times.append(time_pair(py_loop, nb_loop, rounds) + time_pair(py_match, nb_match,
                                                                     rounds))
        out = orig(gray, H0, edges, H_prev)  # last: its side effects on the tracker stand
        iterations.append(out[1])
        return out

    tracker._match_compiled = timed  # the tracker's call; the reference runs inside
    for frame in ds.frames():
        if frame.index == 0:
            tracker.init(frame.image, uv[0])
        else:
            tracker.track(frame.image)
    return np.array(times), np.array(iterations)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    print(f"{'scenario':22s} {'frames':>6s} {'iter':>5s} {'py loop':>8s} {'nb loop':>8s} "
          f"{'ratio':>6s} {'py match':>9s} {'nb match':>9s} {'ratio':>6s}  (ms, median)")
    with tempfile.TemporaryDirectory(prefix="bench_match_loop_") as root:
        for name in args.scenario:
            times, its = run(dataset(name, args.frames, root), args.rounds)
            ms = 1e3 * np.median(times, axis=0)
            print(f"{name:22s} {len(times):6d} {np.mean(its):5.2f} {ms[0]:8.3f} {ms[1]:8.3f} "
                  f"{ms[0] / ms[1]:6.2f} {ms[2]:9.3f} {ms[3]:9.3f} {ms[2] / ms[3]:6.2f}")


if __name__ == "__main__":
    main()
