"""The seed tracker's edge measurement and edge support: Python (``ShapeTracker._measure``,
``_ImageMotion._edge_support``) against the compiled drop-ins
(:func:`vsreplay.replay.measure_kernel.measure`, :func:`~vsreplay.replay.measure_kernel.
edge_support`), on the same frames and state.

For each scenario (rendered at 320x240 into a temporary folder, removed at the end) a
seed tracker runs over the frames; at every ``_measure`` and ``_edge_support`` call both
forms run ``--rounds`` times on its inputs, alternating which goes first, after one
untimed warm-up call each (the first compiles); the gains a measurement re-estimates
are put back before each call, and the tracker then continues with the Python step's
own result. Prints the median over calls of each call's median time (ms) and the
ratio; writes nothing.

Usage: .venv/bin/python bench/bench_measure_kernel.py [--scenario NAME ...] [--frames N]
                                                      [--rounds R]
"""

import argparse
import tempfile

import numpy as np
from bench_match_loop import SCENARIOS, dataset, time_pair

from vsreplay.replay import measure_kernel as mk
from vsreplay.replay.shape_tracker import seed_tracker


def _keeping_gain(tracker, fn):
    """``fn`` as a call that leaves ``tracker._gain`` as it found it."""
    def call():
        gain = tracker._gain
        fn()
        tracker._gain = gain
    return call


def run(ds, rounds):
    """Per call: (python, compiled) s of the measurements (F, 2) and of the edge
    support calls (S, 2), and the number of shapes of each of the latter (S,)."""
    uv, _ = ds.contours()
    tracker = seed_tracker(ds.fps)
    measure, support = tracker._measure, tracker._edge_support
    measured, supported, shapes_n = [], [], []

    def timed_measure(gray, x_prev):
        py = _keeping_gain(tracker, lambda: measure(gray, x_prev))
        nb = _keeping_gain(tracker, lambda: mk.measure(tracker, gray, x_prev))
        py()  # warm-up (and compilation)
        nb()
        measured.append(time_pair(py, nb, rounds))
        return measure(gray, x_prev)  # last: its side effects on the tracker stand

    def timed_support(gray, x_prev, *shapes):
        def py():
            support(gray, x_prev, *shapes)

        def nb():
            mk.edge_support(tracker, gray, x_prev, *shapes)

        py()
        nb()
        supported.append(time_pair(py, nb, rounds))
        shapes_n.append(len(shapes))
        return support(gray, x_prev, *shapes)

    # the tracker's calls; the Python references run inside them
    tracker._measure_compiled = timed_measure
    tracker._edge_support_compiled = timed_support
    for frame in ds.frames():
        if frame.index == 0:
            tracker.init(frame.image, uv[0])
        else:
            tracker.track(frame.image)
    return (np.array(measured).reshape(-1, 2), np.array(supported).reshape(-1, 2),
            np.array(shapes_n))


def _cells(times):
    """``(python ms, compiled ms, ratio)`` columns of the medians of ``times`` (K, 2) s;
    dashes when there were no calls."""
    if not len(times):
        return f"{'-':>8s} {'-':>8s} {'-':>6s}"
    ms = 1e3 * np.median(times, axis=0)
    return f"{ms[0]:8.3f} {ms[1]:8.3f} {ms[0] / ms[1]:6.2f}"


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", nargs="+", default=list(SCENARIOS))
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--rounds", type=int, default=7)
    args = ap.parse_args()
    print(f"{'scenario':22s} {'calls':>5s} {'py meas':>8s} {'nb meas':>8s} {'ratio':>6s} "
          f"{'calls':>5s} {'shapes':>6s} {'py supp':>8s} {'nb supp':>8s} {'ratio':>6s}"
          "  (ms, median)")
    with tempfile.TemporaryDirectory(prefix="bench_measure_kernel_") as root:
        for name in args.scenario:
            meas, supp, shapes = run(dataset(name, args.frames, root), args.rounds)
            mean_shapes = f"{np.mean(shapes):6.2f}" if len(shapes) else f"{'-':>6s}"
            print(f"{name:22s} {len(meas):5d} {_cells(meas)} {len(supp):5d} {mean_shapes} "
                  f"{_cells(supp)}")


if __name__ == "__main__":
    main()
