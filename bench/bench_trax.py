"""Benchmark of TraX's own cost per frame, beside the tracker's step (a command, not a test).

Two measurements at 640x480, in the same run:

1. the protocol alone: an echo tracker (it answers with the polygon it was given) served by
   ``vsreplay.replay.trax_server``, for polygons of 4 to 1024 vertices and both image
   transports (a BMP file per frame, or the pixels in the message): the median round trip
   and the client's image preparation, ms;
2. the seed tracker on the same book-clean frames, in-process and as a TraX process, in
   alternating rounds: its step in-process, the round trip, the tracker's own step inside
   the process (it reports it), and the ratio of the protocol's share (round trip minus
   own step) to the step.

Writes docs/benchmarks/trax.md and trax.json.

Usage: .venv/bin/python bench/bench_trax.py [--frames 60] [--rounds 3] [--dataset DIR]
"""

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from bench_tracker import Preloaded
from provenance import write_tables

from vsreplay.dataset import open_dataset
from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.replay.registry import resolve
from vsreplay.replay.runner import run_tracker
from vsreplay.synth.generate import generate
from vsreplay.synth.scenarios import load_scenario

SERVER = ["{python}", "-m", "vsreplay.replay.trax_server"]


def trackers_file(folder):
    path = Path(folder) / "trackers.toml"
    lines = []
    for name, tracker, image in (("echo-path", "vsreplay.replay.trax_server:Echo", "path"),
                                 ("echo-memory", "vsreplay.replay.trax_server:Echo", "memory"),
                                 ("seed", "seed", "path")):
        cmd = ", ".join(f'"{a}"' for a in [*SERVER, tracker])
        lines += [f"[trax.{name}]", f"command = [{cmd}]", f'image = "{image}"', ""]
    path.write_text("\n".join(lines))
    return path


def echo_row(entry, image, n_vertices, frames=100):
    phi = np.linspace(0.0, 2 * np.pi, n_vertices, endpoint=False)
    contour = np.column_stack([320 + 150 * np.cos(phi), 240 + 110 * np.sin(phi)])
    with entry.session(25.0, None) as session:
        tracker = session.new()
        tracker.init(image, contour)
        steps, prep, trip = [], [], []
        for _ in range(frames):
            t0 = time.perf_counter()
            step = tracker.track(image)
            steps.append(1e3 * (time.perf_counter() - t0))
            prep.append(step.timings_ms["image"])
            trip.append(step.timings_ms["roundtrip"])
    return {"transport": entry.config["image"], "vertices": n_vertices,
            "step_ms": float(np.median(steps)), "image_ms": float(np.median(prep)),
            "roundtrip_ms": float(np.median(trip))}


def seed_rounds(ds, tfile, rounds):
    inproc, viatrax = resolve("seed"), resolve("trax:seed", tfile)
    run_tracker(inproc, ds)  # warm-up: compiled kernels
    out = []
    for k in range(rounds):
        rows_a, _ = run_tracker(inproc, ds)
        rows_b, _ = run_tracker(viatrax, ds)
        a = pd.DataFrame(rows_a)
        b = pd.DataFrame(rows_b)
        a, b = a[a["event"] == "track"], b[b["event"] == "track"]
        own = float(b["t_tracker"].median())
        trip = float(b["step_ms"].median())
        out.append({"round": k + 1, "inprocess_ms": float(a["step_ms"].median()),
                    "trax_ms": trip, "own_step_ms": own, "overhead_ms": trip - own,
                    "overhead_ratio": (trip - own) / own})
        print(f"  round {k + 1}: in-process {out[-1]['inprocess_ms']:.2f} ms, TraX "
              f"{trip:.2f} ms (its own step {own:.2f} ms): overhead {trip - own:.2f} ms = "
              f"{(trip - own) / own:.2f} x the step")
    return out


def main():
    interrupt_on_sigterm()
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=60)
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--dataset", type=Path, help="an existing 640x480 dataset (default: "
                    "book-clean generated here)")
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        tfile = trackers_file(tmp)
        path = args.dataset
        if path is None:
            spec, spec_path = load_scenario("book-clean", [f"frames={args.frames}"])
            path = generate(spec, Path(tmp) / "book-clean", base_dir=spec_path.parent)
        ds = Preloaded(open_dataset(path))
        image = ds._frames[0].image
        print(f"the protocol alone (echo), {image.shape[1]}x{image.shape[0]} RGB:")
        echo = []
        for name in ("echo-path", "echo-memory"):
            entry = resolve(f"trax:{name}", tfile)
            for n in (4, 64, 256, 1024):
                echo.append(echo_row(entry, image, n))
                r = echo[-1]
                print(f"  {r['transport']:<7} {n:5d} vertices: round trip "
                      f"{r['roundtrip_ms']:.2f} ms, image {r['image_ms']:.2f} ms, step "
                      f"{r['step_ms']:.2f} ms")
        print(f"the seed tracker on {ds.manifest['scenario']} ({ds.n_frames} frames, "
              f"{ds.n_samples} contour samples):")
        seed = seed_rounds(ds, tfile, args.rounds)
    ratio = float(np.median([r["overhead_ratio"] for r in seed]))
    print(f"TraX overhead / the seed tracker's step: {ratio:.2f} (median of {args.rounds} "
          f"rounds)")
    md = write_tables(
        "trax", "TraX: the protocol's cost per frame",
        [("The protocol alone: an echo tracker, 640x480 RGB frames",
          [("transport", "image"), ("vertices", "polygon vertices"),
           ("roundtrip_ms", "round trip (ms)"), ("image_ms", "image preparation (ms)"),
           ("step_ms", "whole step (ms)")], echo),
         (f"The seed tracker on {ds.manifest['scenario']} ({ds.n_samples} contour samples), "
          f"in-process and over TraX, alternating rounds",
          [("round", "round"), ("inprocess_ms", "in-process step (ms)"),
           ("trax_ms", "TraX round trip (ms)"), ("own_step_ms", "its own step in the process (ms)"),
           ("overhead_ms", "protocol share (ms)"),
           ("overhead_ratio", "protocol share / own step")], seed)],
        "python bench/bench_trax.py " + " ".join(sys.argv[1:]),
        notes=[f"Median ratio of the protocol's share to the tracker's own step: {ratio:.2f}.",
               "libtrax reads and writes its messages a character at a time: the cost grows "
               "with the polygon's vertices (4 decimals each) and, for memory images, with "
               "the frame's base64 text; a BMP path costs the client a file write instead."],
        out_dir=args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
