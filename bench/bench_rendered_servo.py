"""Rendered servo steps per second against the renderer's own frames per second, same run.

    .venv/bin/python bench/bench_rendered_servo.py [--scenario book-hybrid-rendered]
        [--steps 80] [--rounds 3]

- renderer: :meth:`RenderSession.render` alone at the camera poses of the servo run (warm
  renderer, same scene, no tracking, no noise, no writing): the most a rendered servo loop
  can reach;
- rendered servo: :func:`vsreplay.servo.runs.run_to_folder` with the scenario's
  ``rendered`` source (render, sensor noise, tracker, control law, per-step records, the
  frames written as a dataset in a thread). Its steady rate is measured as the difference
  of two runs, of ``steps`` and ``steps / 4`` steps, which cancels what a run pays once
  (building the scene and its textures, opening EGL, the tracker's start).

Rounds alternate the two (the load of this shared machine drifts); each prints both rates
and their ratio (the issue's goal: >= 0.8).
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from vsreplay.servo import runs
from vsreplay.servo import spec as servo_spec
from vsreplay.servo.spec import load_servo_spec
from vsreplay.synth.session import RenderSession


def servo_run(name, steps, root):
    """Wall time (s) of a rendered servo run of exactly ``steps`` steps, and its result."""
    spec, base = load_servo_spec(name, [f"control.max_steps={steps}", "control.tolerance=1e-12"])
    t0 = time.perf_counter()
    result, _, _ = runs.run_to_folder(spec, base, Path(root) / f"run-{steps}", replace=True)
    return time.perf_counter() - t0, result


def renderer_fps(name, poses):
    """Frames/s of the session's render call alone at ``poses`` (N, 4, 4)."""
    spec, base = load_servo_spec(name)
    synth, _ = servo_spec.synth_scenario(spec, base)
    with RenderSession(synth) as session:
        plans = [session.plan(k, P) for k, P in enumerate(poses)]
        for p in plans[:3]:
            session.render(p)
        t0 = time.perf_counter()
        for p in plans:
            session.render(p)
        return len(plans) / (time.perf_counter() - t0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="book-hybrid-rendered")
    ap.add_argument("--steps", type=int, default=80)
    ap.add_argument("--rounds", type=int, default=3)
    args = ap.parse_args()
    short = max(args.steps // 4, 2)
    with tempfile.TemporaryDirectory() as root:
        ratios = []
        for r in range(args.rounds):
            t_long, result = servo_run(args.scenario, args.steps, root)
            t_short, _ = servo_run(args.scenario, short, root)
            servo = (args.steps - short) / (t_long - t_short)
            fps = renderer_fps(args.scenario, result.cam2world[:args.steps])
            ratios.append(servo / fps)
            render_ms = np.median(result.source_info["render_ms"][1:])
            track_ms = np.median(result.source_info["track_ms"][1:])
            print(f"round {r + 1}: renderer {fps:6.1f} frames/s | rendered servo {servo:6.1f} "
                  f"steps/s | ratio {servo / fps:.2f} (per step: render+noise "
                  f"{render_ms:.1f} ms, track {track_ms:.1f} ms)")
        print(f"median ratio {np.median(ratios):.2f} (goal >= 0.8)")


if __name__ == "__main__":
    main()
