"""Fingerprint what vsreplay writes, for a refactor's "behaviour unchanged" check.

Usage::

    .venv/bin/python scripts/fingerprint_outputs.py OUT [--frames N] [--steps N]

generates every catalogue scenario (``--frames`` each), scores every built-in contour
tracker on those with an outline, runs every servo scenario (the rendered ones capped at
``--steps``) and writes ``OUT/fingerprint.txt``: one line per file written, its SHA-256
with what differs from run to run taken out (timings, wall-clock dates, absolute paths,
digests of files that hold them). Run it before and after a change, from each tree, and
``diff`` the two files.
"""

import argparse
import hashlib
import io
import json
import re
import subprocess
import sys
from pathlib import Path

import pandas as pd

#: JSON keys and Parquet columns that hold a timing, a date or a path (not behaviour).
VOLATILE = re.compile(r"(_ms$|_ms_|^time|_time|wall|date|created|^path$|_path$|"
                      r"^dataset_dir$|^run_dir$|^host|^machine|seconds|_s_per_|_per_s$|"
                      r"digest|sha256|^t_(?!s$)|^fps$|realtime)")  # t_STAGE: a stage's ms


def _strip(value):
    """``value`` with every volatile key dropped, recursively."""
    if isinstance(value, dict):
        return {k: _strip(v) for k, v in value.items() if not VOLATILE.search(str(k))}
    if isinstance(value, list):
        return [_strip(v) for v in value]
    return value


def file_digest(path):
    """SHA-256 of ``path``'s behaviour: JSON without volatile keys, Parquet without
    volatile columns (as CSV), anything else byte for byte; None for files that only
    hold digests or timings."""
    name = path.name
    if name in {"digest.json", ".vsreplay-digest"} or name.endswith(".rrd") or \
            name.endswith(".html"):
        return None
    if name.endswith(".json"):
        data = json.dumps(_strip(json.loads(path.read_text())), sort_keys=True)
        return hashlib.sha256(data.encode()).hexdigest()
    if name.endswith(".parquet"):
        df = pd.read_parquet(path)
        df = df[[c for c in df.columns if not VOLATILE.search(str(c))]]
        buf = io.StringIO()
        df.to_csv(buf, index=False, float_format="%.17g")
        return hashlib.sha256(buf.getvalue().encode()).hexdigest()
    return hashlib.sha256(path.read_bytes()).hexdigest()


def _vsreplay(*argv, check=True):
    return subprocess.run([sys.executable, "-m", "vsreplay.cli", *argv], check=check,
                          stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL).returncode


def generate_all(out, frames, steps):
    """Every catalogue dataset, every built-in contour tracker's run on them, every servo
    scenario's run, under ``out``."""
    from vsreplay.replay.registry import BUILTINS
    from vsreplay.servo.catalogue import list_servo_scenarios
    from vsreplay.synth.scenarios import list_scenarios

    trackers = [f"--tracker={n}" for n, e in BUILTINS.items()
                if e.capabilities.output != "points"]
    for name, _, _ in list_scenarios():
        ds = out / "ds" / name
        if not ds.is_dir():  # (a run cut short: the datasets it wrote are kept)
            _vsreplay("synth", "generate", name, "--frames", str(frames), "--quiet",
                      "--out", str(ds))
        # a point target (no outline) is refused with exit 2: the servo runs cover it
        if _vsreplay("score", str(ds), *trackers, "--out", str(out / "runs"),
                     check=False) not in (0, 2):
            raise RuntimeError(f"score {ds}: failed")
    servo = [n for n, _, _ in list_servo_scenarios()]
    _vsreplay("servo", *[n for n in servo if not n.endswith("-rendered")],
              "--out", str(out / "servo"))
    _vsreplay("servo", *[n for n in servo if n.endswith("-rendered")], "--steps", str(steps),
              "--quiet", "--out", str(out / "servo-rendered"))


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("out", type=Path)
    p.add_argument("--frames", type=int, default=12)
    p.add_argument("--steps", type=int, default=25)
    p.add_argument("--hash-only", action="store_true", help="fingerprint OUT as it is")
    args = p.parse_args(argv)
    if not args.hash_only:
        generate_all(args.out, args.frames, args.steps)
    lines = []
    for path in sorted(p for p in args.out.rglob("*") if p.is_file()):
        if path.name == "fingerprint.txt":
            continue
        digest = file_digest(path)
        if digest is not None:
            lines.append(f"{digest}  {path.relative_to(args.out)}")
    (args.out / "fingerprint.txt").write_text("\n".join(lines) + "\n")
    print(f"{len(lines)} files -> {args.out / 'fingerprint.txt'}")


if __name__ == "__main__":
    main()
