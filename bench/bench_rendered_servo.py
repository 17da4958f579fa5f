"""Rendered servo steps per second against the renderer's own frames per second, same run.

    .venv/bin/python bench/bench_rendered_servo.py [--scenario book-hybrid-rendered]
        [--steps 80] [--rounds 6] [--no-frames] [--out DIR]

- renderer: :meth:`RenderSession.render` alone at the camera poses of the servo run (warm
  renderer, same scene; no noise, tracking, control or writing): the most a rendered
  servo loop can reach;
- rendered servo: :func:`vsreplay.servo.runs.run_to_folder` with the scenario's
  ``rendered`` source (render, sensor noise, tracker, control law, per-step records, the
  frames written as a dataset by a second thread; ``--no-frames``: not written).

Both are medians of per-frame (per-step) wall times, so a spike of this shared machine's
load moves them little; the servo's step time is the interval between two renders (the
source's ``step_ms``), the first steps (the tracker's start) left out. A first servo run,
not counted, warms the caches and gives the poses (the run is deterministic: every round
takes the same ones); then the renderer alone and the servo alternate, and each servo run
is compared with the mean of the renderer's medians just before and just after it, so that
the machine's drift over a round (it is shared: its speed moves by tens of per cent within
minutes) cancels to first order. Each round prints both rates and their ratio (the issue's
goal: >= 0.8) and the step's parts; at the end, the median ratio over the rounds and the
ratio of the pooled medians. Writes docs/benchmarks/rendered-servo.md and
rendered-servo.json (or into ``--out``).
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from provenance import write_tables

from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.servo import runs
from vsreplay.servo import spec as servo_spec
from vsreplay.servo.spec import load_servo_spec
from vsreplay.synth.session import RenderSession


def servo_step_ms(name, steps, root, frames=True):
    """Median wall time of a rendered servo step (ms), the run's median render and track
    times (ms) and its camera poses."""
    spec, base = load_servo_spec(name, [f"control.max_steps={steps}", "control.tolerance=1e-12"])
    if frames:
        result, _, _ = runs.run_to_folder(spec, base, Path(root) / "run", replace=True)
    else:
        result, _, _ = runs.run_spec(spec, base)
    info = result.source_info
    return (float(np.nanmedian(info["step_ms"][2:])), float(np.median(info["render_ms"][1:])),
            float(np.median(info["track_ms"][1:])), result.cam2world)


def render_ms(name, poses):
    """Median wall time (ms) of the session's render call alone at ``poses`` (N, 4, 4)."""
    spec, base = load_servo_spec(name)
    synth, _ = servo_spec.synth_scenario(spec, base)
    with RenderSession(synth) as session:
        plans = [session.plan(k, P) for k, P in enumerate(poses)]
        for p in plans[:3]:
            session.render(p)
        times = []
        for p in plans:
            t0 = time.perf_counter()
            session.render(p)
            times.append(time.perf_counter() - t0)
        return 1e3 * float(np.median(times))


def main():
    interrupt_on_sigterm()  # a killed run removes its partial frames dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="book-hybrid-rendered")
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--rounds", type=int, default=6)
    ap.add_argument("--no-frames", action="store_true", help="do not write the frames")
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    rows = []
    frames = not args.no_frames
    with tempfile.TemporaryDirectory() as root:
        *_, poses = servo_step_ms(args.scenario, args.steps, root, frames)  # warm-up
        ratios, steps, alones = [], [], []
        before = render_ms(args.scenario, poses)
        for r in range(args.rounds):
            step, rend_noise, track, poses_r = servo_step_ms(args.scenario, args.steps, root,
                                                             frames)
            if not np.array_equal(poses_r, poses):
                raise RuntimeError("the servo run took other poses than the warm-up's")
            after = render_ms(args.scenario, poses)
            alone = 0.5 * (before + after)  # the renderer just before and just after
            ratios.append(alone / step)
            steps.append(step)
            alones.append(alone)
            rows.append({"round": r + 1, "renderer_fps": 1e3 / alone, "servo_sps": 1e3 / step,
                         "ratio": alone / step, "step_ms": step, "render_noise_ms": rend_noise,
                         "track_ms": track, "rest_ms": step - rend_noise - track,
                         "alone_ms": alone, "before_ms": before, "after_ms": after})
            print(f"round {r + 1}: renderer {1e3 / alone:5.1f} frames/s | rendered servo "
                  f"{1e3 / step:5.1f} steps/s | ratio {alone / step:.2f} (per step "
                  f"{step:.1f} ms: render + noise {rend_noise:.1f}, track {track:.1f}, the "
                  f"rest {step - rend_noise - track:.1f}; render alone {alone:.1f}: "
                  f"{before:.1f} before, {after:.1f} after)", flush=True)
            before = after
        print(f"median ratio {np.median(ratios):.2f} over {args.rounds} rounds (range "
              f"{min(ratios):.2f}-{max(ratios):.2f}); median step {np.median(steps):.1f} ms, "
              f"render alone {np.median(alones):.1f} ms, their ratio "
              f"{np.median(alones) / np.median(steps):.2f} (goal >= 0.8)")
    summary = [{"what": f"median ratio over {args.rounds} rounds (goal >= 0.8)",
                "value": float(np.median(ratios))},
               {"what": "lowest round's ratio", "value": min(ratios)},
               {"what": "highest round's ratio", "value": max(ratios)},
               {"what": "median step (ms)", "value": float(np.median(steps))},
               {"what": "median render alone (ms)", "value": float(np.median(alones))},
               {"what": "ratio of the pooled medians",
                "value": float(np.median(alones) / np.median(steps))}]
    md = write_tables(
        "rendered-servo", "The rendered servo loop against the renderer alone",
        [(f"Each round: {args.scenario}, {args.steps} steps, frames "
          + ("written" if frames else "not written"),
          [("round", "round"), ("renderer_fps", "renderer alone (frames/s)"),
           ("servo_sps", "rendered servo (steps/s)"), ("ratio", "servo / renderer"),
           ("step_ms", "step (ms)"), ("render_noise_ms", "render + noise (ms)"),
           ("track_ms", "track (ms)"), ("rest_ms", "the rest (ms)"),
           ("alone_ms", "render alone, mean (ms)"), ("before_ms", "render alone before (ms)"),
           ("after_ms", "render alone after (ms)")], rows),
         ("Summary", [("what", "what"), ("value", "value")], summary)],
        "python bench/bench_rendered_servo.py " + " ".join(sys.argv[1:]),
        notes=["Medians of per-step (servo) and per-frame (renderer alone) wall times; a "
               "servo step is the interval between two renders, its first steps left out.",
               "Each servo run is compared with the mean of the renderer-alone medians just "
               "before and just after it; a warm-up servo run first, not counted."],
        out_dir=args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
