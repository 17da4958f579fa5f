"""Sweep throughput with N local workers against one worker, measured in the same run.

    .venv/bin/python bench/bench_sweep.py [--workers 2] [--sequences 12] [--frames 40]
        [--rounds 2]

The sweep: ``--sequences`` renderings of occlusion-sweep at 320x240 (the seed axis), each
scored by the seed tracker, into a fresh folder each time (nothing reused). Throughput is
sequences per second of the whole command, worker start-up included; rounds alternate one
worker and N workers (this machine's load drifts) and each prints both and the ratio (the
issue's goal: at least 0.8 N).
"""

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.sweeps.run import run_sweep
from vsreplay.sweeps.spec import parse_sweep_spec


def sweep_spec(sequences, frames):
    return parse_sweep_spec({
        "name": "bench", "scenario": "occlusion-sweep",
        "set": [f"frames={frames}", "camera.width=320", "camera.height=240",
                "camera.fx=300.0", "camera.fy=300.0"],
        "seeds": list(range(1, sequences + 1)), "trackers": ["seed"]})


def throughput(spec, workers, root):
    t0 = time.perf_counter()
    doc = run_sweep(spec, Path("."), Path(root) / f"w{workers}-{time.time_ns()}",
                    workers=workers)
    assert doc["counts"] == {"computed": len(spec.seeds)}, doc["counts"]
    return len(spec.seeds) / (time.perf_counter() - t0)


def main():
    interrupt_on_sigterm()  # a killed run removes its partial dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sequences", type=int, default=12)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=2)
    args = ap.parse_args()
    spec = sweep_spec(args.sequences, args.frames)
    ratios = []
    with tempfile.TemporaryDirectory() as root:
        for r in range(args.rounds):
            one = throughput(spec, 1, root)
            many = throughput(spec, args.workers, root)
            ratios.append(many / one)
            print(f"round {r + 1}: 1 worker {one:.3f} sequences/s | {args.workers} workers "
                  f"{many:.3f} sequences/s | ratio {many / one:.2f} (goal >= "
                  f"{0.8 * args.workers:.2f})")
    print(f"median ratio {np.median(ratios):.2f}")


if __name__ == "__main__":
    main()
