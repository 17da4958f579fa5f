"""Memory at the image read limit: two frames of READ_MAX_PIXELS scored by each built-in
tracker, the process's peak RSS (a command, not a test).

Writes two RGB frames of 4096 x 4096 (the limit, vsreplay.limits.READ_MAX_PIXELS: a
textured square moving 10 px) into a temporary image folder, runs ``vsreplay score --images``
once per tracker as a new process and reads its peak resident memory from the kernel
(``wait4`` in a small launcher, so that the benchmark's own memory is not counted).
Writes docs/benchmarks/read-limit.md and read-limit.json.

Usage: .venv/bin/python bench/bench_read_limit.py [--trackers seed ecc klt orb sift]
"""

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np
from provenance import write_tables

from vsreplay import limits


def frames(folder, side):
    (folder / "frames").mkdir(parents=True)
    rng = np.random.default_rng(0)
    img = np.full((side, side, 3), 120, np.uint8)
    a, b = side // 4, 3 * side // 4
    img[a:b, a:b] = rng.integers(0, 256, (b - a, b - a, 3), dtype=np.uint8)
    img[a:b, a:b] = cv2.GaussianBlur(img[a:b, a:b], (0, 0), 3)
    for i in range(2):
        cv2.imwrite(str(folder / "frames" / f"{i}.png"), np.roll(img, 10 * i, axis=1))
    (folder / "init.txt").write_text(f"{a} {a}\n{b} {a}\n{b} {b}\n{a} {b}\n")


# A child forked from this process would inherit its memory high-water mark (Linux folds
# the old mm's peak into ru_maxrss at exec; this process holds the frames it wrote), so
# the CLI is forked from a small launcher that reports its child's own peak (kB).
LAUNCHER = """
import os, sys
pid = os.fork()
if pid == 0:
    os.execv(sys.argv[1], sys.argv[1:])
_, status, usage = os.wait4(pid, 0)
print(usage.ru_maxrss)
sys.exit(os.waitstatus_to_exitcode(status))
"""


def peak(tracker, folder):
    """``(exit status, seconds, peak RSS MB)`` of scoring ``folder`` with ``tracker``."""
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-c", LAUNCHER, sys.executable, "-m",
                           "vsreplay.cli", "score", "--images", str(folder), "--init",
                           str(folder / "init.txt"), "--tracker", tracker, "--out",
                           str(folder.parent / "runs" / tracker)],
                          capture_output=True, text=True)
    kb = int(proc.stdout.split()[-1])  # the launcher's line comes last
    return proc.returncode, time.monotonic() - t0, kb / 1024


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trackers", nargs="+", default=["seed", "ecc", "klt", "orb", "sift"])
    ap.add_argument("--out", help="where to write the tables (default docs/benchmarks)")
    args = ap.parse_args()
    side = int(np.sqrt(limits.READ_MAX_PIXELS))
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp) / "limit"
        frames(folder, side)
        for t in args.trackers:
            rc, seconds, mb = peak(t, folder)
            rows.append({"tracker": t, "exit": rc, "seconds": seconds, "peak_rss_mb": mb})
            print(f"{t:<6} exit {rc}  {seconds:6.1f} s  peak RSS {mb:7.0f} MB")
    worst = max(r["peak_rss_mb"] for r in rows)
    md = write_tables(
        "read-limit", "Memory at the image read limit",
        [(f"Two {side} x {side} RGB frames ({limits.READ_MAX_PIXELS} px each, the limit) "
          f"scored by each tracker: the whole process",
          [("tracker", "tracker"), ("exit", "exit status"), ("seconds", "wall time (s)"),
           ("peak_rss_mb", "peak RSS (MB)")], rows)],
        "python bench/bench_read_limit.py " + " ".join(sys.argv[1:]),
        notes=[f"The largest peak: {worst:.0f} MB."], out_dir=args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
