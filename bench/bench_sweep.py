"""Sweep throughput: N local workers against one, and a loopback Dask cluster of N workers
against the local pool of N, measured in the same run (a command, not a test).

    .venv/bin/python bench/bench_sweep.py [--workers 2] [--sequences 12] [--frames 40]
        [--rounds 2] [--scheduler]

The sweep: ``--sequences`` renderings of occlusion-sweep at 320x240 (the seed axis), each
scored by the seed tracker, into a fresh folder each time (nothing reused). Throughput is
sequences per second of the whole sweep, worker start-up included; rounds alternate the
configurations (this machine's load drifts) and each prints them and their ratios. With
``--scheduler``, a ``dask scheduler`` and N ``dask worker`` processes (one thread each) are
started on loopback for the run, the cluster's throughput is compared with the local pool
of N (the goal: at least 0.9 of it), the scheduler's overhead per unit is measured (a
no-op task's round trip through the scheduler), and an estimate of a 10,000-sequence sweep
on 100 workers is written from the measured figures. Writes docs/benchmarks/sweep.md (and
sweep-dask.md with ``--scheduler``).
"""

import argparse
import os
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from provenance import write_tables

from vsreplay.outputs import interrupt_on_sigterm
from vsreplay.sweeps.run import run_sweep
from vsreplay.sweeps.spec import parse_sweep_spec

#: The environment of a one-core Dask worker (docs/dask.md).
WORKER_ENV = {"OMP_NUM_THREADS": "1", "OPENBLAS_NUM_THREADS": "1", "MKL_NUM_THREADS": "1"}


def sweep_spec(sequences, frames):
    return parse_sweep_spec({
        "name": "bench", "scenario": "occlusion-sweep",
        "set": [f"frames={frames}", "camera.width=320", "camera.height=240",
                "camera.fx=300.0", "camera.fy=300.0"],
        "seeds": list(range(1, sequences + 1)), "trackers": ["seed"]})


def run_once(spec, root, workers=1, scheduler=None):
    """``(sequences per second, MB written per sequence)`` of one fresh run."""
    out = Path(root) / f"run-{time.time_ns()}"
    t0 = time.perf_counter()
    doc = run_sweep(spec, Path("."), out, workers=workers, scheduler=scheduler)
    rate = len(spec.seeds) / (time.perf_counter() - t0)
    assert doc["counts"] == {"computed": len(spec.seeds)}, doc["counts"]
    written = sum(f.stat().st_size for f in (out / "units").rglob("*") if f.is_file())
    return rate, written / 1e6 / len(spec.seeds)


def _free_port():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def start_cluster(workers):
    """A loopback scheduler and ``workers`` single-threaded workers: ``(address, procs)``."""
    from distributed import Client

    port = _free_port()
    address = f"tcp://127.0.0.1:{port}"
    procs = [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                               "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    # one core a worker, as docs/dask.md says to start them (BLAS and OpenMP on one thread;
    # the units set llvmpipe and OpenCV to one thread themselves)
    env = {**os.environ, **WORKER_ENV}
    procs += [subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_worker", address,
                                "--nthreads", "1", "--no-dashboard"], env=env,
                               stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
              for _ in range(workers)]
    deadline = time.monotonic() + 90
    while time.monotonic() < deadline:
        try:
            with Client(address, timeout="5s") as c:
                if len(c.scheduler_info()["workers"]) == workers:
                    return address, procs
        except OSError:
            pass
        time.sleep(0.5)
    stop(procs)
    raise RuntimeError("the loopback cluster did not start in 90 s")


def stop(procs):
    for p in procs:
        p.terminate()
    for p in procs:
        try:
            p.wait(15)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def scheduler_overhead(address, n=200):
    """Median round trip of a no-op task through the scheduler, ms."""
    from distributed import Client

    with Client(address, timeout="10s") as c:
        ts = []
        for i in range(n):
            t0 = time.perf_counter()
            c.submit(int, i, pure=False).result()
            ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts))


def local_rounds(spec, workers, rounds, root):
    rows = []
    for r in range(rounds):
        one, _ = run_once(spec, root, 1)
        many, _ = run_once(spec, root, workers)
        rows.append({"round": r + 1, "one_worker": one, "n_workers": many,
                     "ratio": many / one})
        print(f"round {r + 1}: 1 worker {one:.3f} sequences/s | {workers} workers "
              f"{many:.3f} sequences/s | ratio {many / one:.2f} (goal >= "
              f"{0.8 * workers:.2f})")
    return rows


def dask_rounds(spec, workers, rounds, root):
    address, procs = start_cluster(workers)
    try:
        rows = []
        for r in range(rounds):
            local, _ = run_once(spec, root, workers)
            cluster, mb = run_once(spec, root, scheduler=address)
            rows.append({"round": r + 1, "local": local, "cluster": cluster,
                         "ratio": cluster / local, "mb_per_sequence": mb})
            print(f"round {r + 1}: local pool of {workers} {local:.3f} sequences/s | "
                  f"loopback cluster of {workers} {cluster:.3f} sequences/s | ratio "
                  f"{cluster / local:.2f} (goal >= 0.9)")
        overhead = scheduler_overhead(address)
        print(f"scheduler overhead: {overhead:.2f} ms a task (median of 200 no-op tasks)")
        return rows, overhead
    finally:
        stop(procs)


def estimate(rows, overhead_ms, workers, sequences=10_000, big_workers=100):
    """A paper estimate of ``sequences`` on ``big_workers`` from the measured figures."""
    per_sequence_s = workers / float(np.median([r["cluster"] for r in rows]))  # core-s
    mb = float(np.median([r["mb_per_sequence"] for r in rows]))
    hours = sequences * per_sequence_s / big_workers / 3600
    rate = big_workers / per_sequence_s  # sequences a second over the cluster
    return [
        f"A sequence (rendered, written, read back, scored, its run written) took "
        f"{per_sequence_s:.2f} core-seconds on the loopback cluster: {sequences} sequences on "
        f"{big_workers} one-core workers, about {hours:.2f} h of wall time.",
        f"The scheduler's own cost, {overhead_ms:.2f} ms a task, is "
        f"{overhead_ms / 1e3 / per_sequence_s:.1e} of a unit's time "
        f"({sequences * overhead_ms / 1e3:.0f} s in all on the scheduler): negligible.",
        f"The shared file system: {mb:.1f} MB written a sequence (its dataset and run "
        f"folder) and the dataset read back once; {big_workers} workers finish "
        f"{rate:.1f} sequences a second: about {2 * rate * mb:.0f} MB/s in all, "
        + ("within what one NFS server on 1 GbE carries (about 110 MB/s)"
           if 2 * rate * mb < 110 else "more than one NFS server on 1 GbE carries (about "
           "110 MB/s): NFS on 10 GbE or a parallel file system") + "."]


def main():
    interrupt_on_sigterm()  # a killed run removes its partial dataset
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--sequences", type=int, default=12)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--rounds", type=int, default=2)
    ap.add_argument("--scheduler", action="store_true", help="also a loopback Dask cluster")
    ap.add_argument("--out", help="where to write the tables (default docs/benchmarks)")
    args = ap.parse_args()
    spec = sweep_spec(args.sequences, args.frames)
    command = "python bench/bench_sweep.py " + " ".join(sys.argv[1:])
    with tempfile.TemporaryDirectory() as root:
        if args.scheduler:
            rows, overhead = dask_rounds(spec, args.workers, args.rounds, root)
            ratio = float(np.median([r["ratio"] for r in rows]))
            print(f"median ratio cluster / local pool: {ratio:.2f}")
            md = write_tables(
                "sweep-dask", "Sweeps: a loopback Dask cluster against the local pool",
                [(f"{args.sequences} sequences of occlusion-sweep, {args.frames} frames at "
                  f"320x240, seed tracker; {args.workers} workers each way (sequences/s)",
                  [("round", "round"), ("local", "local pool"),
                   ("cluster", "loopback cluster"), ("ratio", "cluster / pool"),
                   ("mb_per_sequence", "written (MB a sequence)")], rows)],
                command, notes=[f"Median ratio cluster / local pool: {ratio:.2f} (goal "
                                f">= 0.9).",
                                f"Scheduler overhead: {overhead:.2f} ms a task.",
                                *estimate(rows, overhead, args.workers)],
                out_dir=args.out)
        else:
            rows = local_rounds(spec, args.workers, args.rounds, root)
            ratio = float(np.median([r["ratio"] for r in rows]))
            print(f"median ratio {ratio:.2f}")
            md = write_tables(
                "sweep", "Sweeps: N local workers against one",
                [(f"{args.sequences} sequences of occlusion-sweep, {args.frames} frames at "
                  f"320x240, seed tracker (sequences/s)",
                  [("round", "round"), ("one_worker", "1 worker"),
                   ("n_workers", f"{args.workers} workers"), ("ratio", "ratio")], rows)],
                command, notes=[f"Median ratio: {ratio:.2f} (goal >= "
                                f"{0.8 * args.workers:.2f})."], out_dir=args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
