"""How long the command line takes to answer, as a whole process (a command, not a test).

``vsreplay --help``, ``vsreplay servo list`` and ``vsreplay trackers``: each run as a new
process, alternately, ``--rounds`` times; the median, minimum and maximum wall time. A
listing must not import the numerics (numba, Pinocchio, OpenCV): the goal is under 1 s on
an idle machine. Writes docs/benchmarks/cli.md and cli.json.

Usage: .venv/bin/python bench/bench_cli.py [--rounds 10]
"""

import argparse
import subprocess
import sys
import time

import numpy as np
from provenance import write_tables

COMMANDS = (["--help"], ["servo", "list"], ["trackers"], ["score", "--help"])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=10)
    ap.add_argument("--out", help="where to write the tables (default docs/benchmarks)")
    args = ap.parse_args()
    times = {tuple(c): [] for c in COMMANDS}
    for _ in range(args.rounds):
        for c in COMMANDS:
            t0 = time.perf_counter()
            subprocess.run([sys.executable, "-m", "vsreplay.cli", *c], check=True,
                           stdout=subprocess.DEVNULL)
            times[tuple(c)].append(time.perf_counter() - t0)
    rows = []
    for c, ts in times.items():
        rows.append({"command": "vsreplay " + " ".join(c), "median_s": float(np.median(ts)),
                     "min_s": min(ts), "max_s": max(ts)})
        print(f"{rows[-1]['command']:<26} median {rows[-1]['median_s']:.2f} s "
              f"(min {rows[-1]['min_s']:.2f}, max {rows[-1]['max_s']:.2f})")
    md = write_tables("cli", "The command line's start", [(
        f"Whole processes, {args.rounds} alternating rounds (goal: under 1 s idle)",
        [("command", "command"), ("median_s", "median (s)"), ("min_s", "min (s)"),
         ("max_s", "max (s)")], rows)], "python bench/bench_cli.py " + " ".join(sys.argv[1:]),
        out_dir=args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
