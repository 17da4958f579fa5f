"""Benchmark of dataset generation (a command, not a test).

Prints, for one scenario at its size (default book-clutter-shadows, 640x480):

- the bare render loop of the same scene and camera poses (frames/s): the
  warm renderer alone, colour only, measured before and after the generation
  in the same run (the baseline of the ratio); and pyrender's stock
  colour + depth render of the same frames, for reference;
- ``synth generate`` steady-state throughput (frames/s from the first to the
  last frame, i.e. planning, ground truth, noise, PNG encoding and writing
  included) and its ratio to the bare loop (goal >= 0.85);
- end to end (start-up, textures and the final hashing included);
- with ``--memory``: peak resident memory of whole ``vsreplay synth generate``
  runs of 100 and 1000 frames (goal: within 10 %).

Writes docs/benchmarks/synth.md and synth.json (or into ``--out``).

Usage: .venv/bin/python bench/bench_synth.py [--scenario NAME] [--frames N] [--repeat 3]
                                             [--memory] [--out DIR]
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from provenance import write_tables

from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.synth.generate import generate
from vsreplay.synth.scenarios import load_scenario
from vsreplay.synth.session import RenderSession


def bare_loop(spec, frames, depth=False):
    """Frames/s of rendering the scenario's frames and nothing else (warm renderer)."""
    with RenderSession(spec) as seq:
        plans = [seq.plan(k, seq.trajectory_pose(k)) for k in range(frames)]
        r = seq.renderer
        if depth:  # pyrender's own readback: colour and linearised depth
            def one(p):
                return r.render(p.cam2world, p.occluder_poses, depth=True)
        else:
            def one(p):
                return seq.render(p)
        for p in plans[:3]:
            one(p)
        t0 = time.perf_counter()
        for p in plans:
            one(p)
        return frames / (time.perf_counter() - t0)


def generation(spec, frames, root):
    """(steady-state frames/s, end-to-end s) of a whole generation."""
    stamps = []
    t0 = time.perf_counter()
    generate(spec, root / "ds", force=True, progress=lambda n: stamps.append(time.perf_counter()))
    total = time.perf_counter() - t0
    steady = (frames - 1) / (stamps[-1] - stamps[0])
    return steady, total


def peak_rss_mib(scenario, frames, root):
    """Peak RSS (MiB) of one ``vsreplay synth generate`` process."""
    code = ("import resource, subprocess, sys; "
            "subprocess.run(sys.argv[1:], check=True, stdout=subprocess.DEVNULL); "
            "print(resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss)")
    vs = Path(sys.executable).parent / "vsreplay"
    out = subprocess.run([sys.executable, "-c", code, str(vs), "synth", "generate", scenario,
                          "--frames", str(frames), "--out", str(root / f"m{frames}"),
                          "--force", "--quiet"], check=True, capture_output=True, text=True)
    return int(out.stdout.strip()) / 1024.0


def main():
    interrupt_on_sigterm()  # a killed run removes its partial dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="book-clutter-shadows")
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--memory", action="store_true", help="also peak memory, 100 vs 1000 frames")
    ap.add_argument("--repeat", type=int, default=3, help="rounds of bare loop + generation")
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    rounds, memory = [], []
    spec, _ = load_scenario(args.scenario, [f"frames={args.frames}"])
    print(f"scenario {spec.name}, {spec.camera.width}x{spec.camera.height}, "
          f"{args.frames} frames, shadows {spec.lighting.shadows}")
    with tempfile.TemporaryDirectory() as tmp:
        root = Path(tmp)
        ratios = []
        for r in range(args.repeat):  # alternate, so that load changes hit both alike
            before = bare_loop(spec, args.frames)
            steady, total = generation(spec, args.frames, root)
            after = bare_loop(spec, args.frames)
            bare = float(np.mean([before, after]))
            ratios.append(steady / bare)
            rounds.append({"round": r + 1, "bare_before": before, "bare_after": after,
                           "steady": steady, "end_to_end": args.frames / total,
                           "ratio": steady / bare})
            print(f"round {r + 1}: bare {before:6.2f} / {after:6.2f} frames/s (before / after), "
                  f"generate {steady:6.2f} frames/s steady, {args.frames / total:6.2f} end to "
                  f"end; ratio {steady / bare:.3f}")
        stock = bare_loop(spec, args.frames, depth=True)
        print(f"pyrender colour+depth  {stock:6.2f} frames/s (stock readback, for reference)")
        print(f"ratio generate / bare  median {np.median(ratios):.3f} of {len(ratios)} rounds "
              f"(goal >= 0.85)")
        if args.memory:
            m100 = peak_rss_mib(spec.name, 100, root)
            m1000 = peak_rss_mib(spec.name, 1000, root)
            print(f"peak RSS, 100 frames   {m100:7.1f} MiB")
            print(f"peak RSS, 1000 frames  {m1000:7.1f} MiB   ratio {m1000 / m100:.3f} "
                  f"(goal <= 1.10)")
            memory = [{"frames": 100, "rss": m100, "ratio": 1.0},
                      {"frames": 1000, "rss": m1000, "ratio": m1000 / m100}]
    where = (f"{spec.name}, {spec.camera.width}x{spec.camera.height}, {args.frames} frames, "
             f"shadows {spec.lighting.shadows}")
    sections = [
        (f"Each round: the bare render loop and the generation ({where})",
         [("round", "round"), ("bare_before", "bare loop before (frames/s)"),
          ("bare_after", "bare loop after (frames/s)"),
          ("steady", "generate, steady state (frames/s)"),
          ("end_to_end", "generate, end to end (frames/s)"),
          ("ratio", "steady / mean bare")], rounds),
        ("Summary",
         [("what", "what"), ("value", "value")],
         [{"what": f"generate / bare, median of {len(ratios)} rounds (goal >= 0.85)",
           "value": float(np.median(ratios))},
          {"what": "pyrender's stock colour + depth loop (frames/s, for reference)",
           "value": stock}])]
    if memory:
        sections.append(("Peak resident memory of whole `vsreplay synth generate` runs "
                         "(goal: 1000 frames within 10 % of 100)",
                         [("frames", "frames"), ("rss", "peak RSS (MiB)"),
                          ("ratio", "ratio to 100 frames")], memory))
    md = write_tables(
        "synth", "Dataset generation against the bare render loop", sections,
        "python bench/bench_synth.py " + " ".join(sys.argv[1:]),
        notes=["The bare loop: the warm renderer alone, colour only, at the same poses, "
               "measured before and after each generation; the ratio uses their mean.",
               "Steady state: from the first to the last frame written (planning, ground "
               "truth, noise, PNG encoding and writing included); end to end adds start-up, "
               "textures and the final hashing."],
        out_dir=args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
