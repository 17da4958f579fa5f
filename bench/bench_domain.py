"""A convergence domain's wall time: a sampled sweep (default: 1000 initial poses x 6 laws on
the gantry, on truth) on the local pool, a rerun that must reuse every unit, and with
``--dask`` the same sweep on a loopback Dask cluster, whose results must be the same bytes
(a command, not a test).

    .venv/bin/python bench/bench_domain.py [--spec datasets/sweeps/domain-table2-gantry.toml]
        [--workers 2] [--dask] [--keep DIR] [--batch-trials 200]

Also measured in the same run: the batched IBVS trials (one NumPy loop over the trials,
the chain kinematics) against the same trials one by one through Pinocchio, trials per
second (``--batch-trials`` of the spec's robot). Writes docs/benchmarks/domain.md.
"""

import argparse
import shutil
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
from provenance import write_tables

from vsreplay.sweeps.run import run_sweep
from vsreplay.sweeps.spec import load_sweep_spec

ROOT = Path(__file__).resolve().parents[1]
GOAL_S = 600.0


def timed_sweep(spec, base, out, **kw):
    t0 = time.perf_counter()
    doc = run_sweep(spec, base, out, **kw)
    return time.perf_counter() - t0, doc


def batch_against_one_by_one(spec, base, n):
    """Trials per second of IBVS on the spec's task: batched, and one by one."""
    from vsreplay.servo.domain import TrialRunner
    from vsreplay.servo.spec import parse_servo_spec
    from vsreplay.sweeps.sampling import draw, initial_pose, trial_draws
    from vsreplay.sweeps.spec import servo_spec_data
    from vsreplay.synth.scenarios import resolve

    data = servo_spec_data(spec, resolve(spec.scenario), {}, spec.seeds[0], "ibvs")
    runner = TrialRunner(parse_servo_spec(data), base)
    d = draw(spec.sample, n, spec.sample_seed)
    poses = [initial_pose(runner.scene.desired_cam2world, runner.scene.target_centroid,
                          trial_draws(d, i)[0]) for i in range(n)]
    t0 = time.perf_counter()
    many = runner.run_many(poses, list(range(n)))
    t_batch = time.perf_counter() - t0
    t0 = time.perf_counter()
    one = [runner.run(T, i) for i, T in enumerate(poses)]
    t_one = time.perf_counter() - t0
    same = [a["outcome"] for a in many] == [b["outcome"] for b in one]
    return {"trials": n, "batched_per_s": n / t_batch, "one_by_one_per_s": n / t_one,
            "ratio": t_one / t_batch, "same_outcomes": same}


def law_rows(doc):
    rows = []
    for law, s in doc["domain_statistics"]["laws"].items():
        r = s["success"]
        rows.append({"law": law, "counted": s["counted"], "converged": r["successes"],
                     "rate": r["rate"], "low": r["low"], "high": r["high"],
                     **{o: n for o, n in s["outcomes"].items() if o != "converged"}})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spec", default=str(ROOT / "datasets/sweeps/domain-table2-gantry.toml"))
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--dask", action="store_true", help="also a loopback Dask cluster")
    ap.add_argument("--keep", help="copy the local sweep folder here (for a report)")
    ap.add_argument("--batch-trials", type=int, default=200)
    ap.add_argument("--out", help="where to write the tables (default docs/benchmarks)")
    args = ap.parse_args()
    spec, base = load_sweep_spec(args.spec)
    command = "python bench/bench_domain.py " + " ".join(sys.argv[1:])
    trials = spec.samples * len(spec.laws) * len(spec.servo.all_sources())
    with tempfile.TemporaryDirectory() as tmp:
        local = Path(tmp) / "local"
        wall, doc = timed_sweep(spec, base, local, workers=args.workers)
        print(f"local pool of {args.workers}: {trials} trials in {wall:.1f} s "
              f"({trials / wall:.1f} trials/s; goal <= {GOAL_S:.0f} s); {doc['counts']}")
        rerun, doc2 = timed_sweep(spec, base, local, workers=args.workers)
        reused = doc2["counts"] == {"reused": doc["plan"]["domain_units"]}
        print(f"rerun: {doc2['counts']} in {rerun:.1f} s (every unit reused: {reused})")
        runs = [{"run": f"local pool of {args.workers}", "wall_s": wall,
                 "trials_per_s": trials / wall, "counts": str(doc["counts"])},
                {"run": "rerun", "wall_s": rerun, "trials_per_s": None,
                 "counts": str(doc2["counts"])}]
        same = None
        if args.dask:
            sys.path.insert(0, str(Path(__file__).parent))
            from bench_sweep import start_cluster, stop

            address, procs = start_cluster(args.workers)
            try:
                dwall, ddoc = timed_sweep(spec, base, Path(tmp) / "dask", scheduler=address)
            finally:
                stop(procs)
            same = (Path(tmp) / "dask" / "domain_results.parquet").read_bytes() == \
                (local / "domain_results.parquet").read_bytes()
            print(f"loopback Dask cluster of {args.workers}: {dwall:.1f} s; results the same "
                  f"bytes as the local pool's: {same}")
            runs.append({"run": f"loopback Dask cluster of {args.workers}", "wall_s": dwall,
                         "trials_per_s": trials / dwall, "counts": str(ddoc["counts"])})
        if args.keep:
            shutil.copytree(local, args.keep, dirs_exist_ok=True)
        df = pd.read_parquet(local / "domain_results.parquet")
    batch = batch_against_one_by_one(spec, base, args.batch_trials)
    print(f"batched ibvs: {batch['batched_per_s']:.1f} trials/s, one by one "
          f"{batch['one_by_one_per_s']:.1f} trials/s: {batch['ratio']:.1f}x "
          f"(same outcomes: {batch['same_outcomes']})")
    steps = float(np.nansum(pd.to_numeric(df["steps"], errors="coerce")))
    notes = [f"{trials} trials ({spec.samples} sampled initial poses x "
             f"{len(spec.laws) * len(spec.servo.all_sources())} conditions), {steps:.0f} "
             f"servo steps in all; wall time {wall:.1f} s against the goal of "
             f"{GOAL_S:.0f} s on 2 cores.",
             f"The rerun reused every unit: {reused}."]
    if same is not None:
        notes.append(f"The loopback Dask cluster's domain_results.parquet is the local "
                     f"pool's byte for byte: {same}.")
    md = write_tables(
        "domain", f"Convergence domain: {spec.name}",
        [("The sweep's wall time", [("run", "run"), ("wall_s", "wall time (s)"),
                                    ("trials_per_s", "trials/s"), ("counts", "units")], runs),
         ("Each condition's outcomes (counted trials: valid starts)",
          [("law", "condition"), ("counted", "counted"), ("converged", "converged"),
           ("rate", "success rate"), ("low", "95 % low"), ("high", "95 % high"),
           *((o, o.replace("_", " ")) for o in ("out_of_view", "joint_limit", "singularity",
                                                "local_minimum", "diverged", "step_cap",
                                                "unreachable", "starts_out_of_view"))],
          law_rows(doc)),
         (f"Batched IBVS trials against one by one ({batch['trials']} trials of the task)",
          [("trials", "trials"), ("batched_per_s", "batched (trials/s)"),
           ("one_by_one_per_s", "one by one (trials/s)"), ("ratio", "ratio"),
           ("same_outcomes", "same outcomes")], [batch])],
        command, notes=notes, out_dir=args.out)
    print(f"wrote {md}")


if __name__ == "__main__":
    main()
