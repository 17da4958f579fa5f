"""Servo steps per second on truth features, against a baseline measured in the same run.

    .venv/bin/python bench/bench_servo.py [--rounds 5] [--batch 256] [--out DIR]

Cases (ViSP's tutorial task: IBVS on 4 points at (±0.1, ±0.1, 0) m, cdMo (0, 0, 0.75) m,
cMo (0.15, -0.1, 1) m with θu (10, -10, 50) deg, λ 0.5, dt 40 ms, L at the current value):

- baseline: the task written as a bare NumPy loop (closed-form L, SVD pseudo-inverse,
  Rodrigues exponential; the exponential and the inverse as vsreplay's NumPy ones were
  before they were compiled, so that the baseline stays the same across versions);
- twin, free camera: :func:`vsreplay.servo.twin.run_servo` (measurement, stop rules,
  per-step records);
- twin, gantry: the same law on the gantry robot (Pinocchio Jacobian, damped
  pseudo-inverse, joint-space integration), the task placed in its workspace;
- batch: :func:`vsreplay.servo.batch.run_batch`, ``--batch`` trials from perturbed starts.

Rounds alternate the cases (the load of this shared machine drifts within a run); each
line prints steps/s and the ratio to the baseline of the same round. Writes
docs/benchmarks/servo.md and servo.json (or into ``--out``).
"""

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
from provenance import write_tables

from vsreplay.geometry import _check, se3
from vsreplay.geometry.camera import PinholeCamera
from vsreplay.servo import laws, twin
from vsreplay.servo.batch import run_batch
from vsreplay.servo.scene import ServoScene

SQUARE = np.array([[-0.1, -0.1, 0.0], [0.1, -0.1, 0.0], [0.1, 0.1, 0.0], [-0.1, 0.1, 0.0]])
CAM = PinholeCamera(800.0, 800.0, 320.0, 240.0, 640, 480)
CDMO = se3.pose_from_thetau([0.0, 0.0, 0.75], [0.0, 0.0, 0.0])
CMO = se3.pose_from_thetau([0.15, -0.1, 1.0], np.deg2rad([10.0, -10.0, 50.0]))
CFG = twin.ServoConfig(gain=0.5, interaction="current", tolerance=1e-4, converge_steps=1,
                       max_steps=5000)


def _numpy_exp(xi):
    """SE(3) exponential in NumPy (Rodrigues), as ``se3.exp`` was before it was compiled."""
    xi = _check.matrix(xi, (6,), "xi")
    w = xi[3:]
    th2 = float(w @ w)
    W = se3.skew(w)
    W2 = W @ W
    if th2 < 1e-12:
        a, b, c = 1.0 - th2 / 6.0, 0.5 - th2 / 24.0, 1.0 / 6.0 - th2 / 120.0
    else:
        th = math.sqrt(th2)
        sin, cos = math.sin(th), math.cos(th)
        a, b, c = sin / th, (1.0 - cos) / th2, (th - sin) / (th2 * th)
    T = np.eye(4)
    T[:3, :3] += a * W + b * W2
    T[:3, 3] = xi[:3] + b * (W @ xi[:3]) + c * (W2 @ xi[:3])
    return T


def _numpy_invert(pose):
    """Rigid inverse in NumPy, as ``se3.invert`` was before it was compiled."""
    T = _check.matrix(pose, (4, 4), "pose")
    R, t = T[:3, :3], T[:3, 3]
    return se3.make_pose(R.T, -R.T @ t)


def baseline():
    """The bare loop; returns the steps it took."""
    sd = (SQUARE[:, :2] + CDMO[:2, 3]) / (SQUARE[:, 2:] + CDMO[2, 3])
    sd = sd.ravel()
    cMo = CMO.copy()
    for k in range(5000):
        p = SQUARE @ cMo[:3, :3].T + cMo[:3, 3]
        x, y, Z = p[:, 0] / p[:, 2], p[:, 1] / p[:, 2], p[:, 2]
        e = np.column_stack([x, y]).ravel() - sd
        if math.sqrt(e @ e) < 1e-4:
            return k
        Lx = np.zeros((8, 6))
        Lx[0::2] = np.column_stack([-1 / Z, 0 * Z, x / Z, x * y, -(1 + x * x), y])
        Lx[1::2] = np.column_stack([0 * Z, -1 / Z, y / Z, 1 + y * y, -x * y, -x])
        v = -0.5 * np.linalg.pinv(Lx) @ e
        cMo = _numpy_invert(_numpy_exp(v * 0.04)) @ cMo
    return 5000


def twin_free():
    scene = ServoScene("square", CAM, None, SQUARE, None, se3.invert(CDMO))
    r = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene), CFG,
                       se3.invert(CMO))
    return r.steps


def gantry_case():
    """The same task placed in the gantry's workspace: the target where the default
    placement's tasks are, the camera's motion relative to it as in ViSP's case."""
    from vsreplay.servo.robots import load_robot

    robot = load_robot("gantry")
    scene = ServoScene("square", CAM, None, SQUARE, None, se3.invert(CDMO))
    q0 = robot.inverse_kinematics(se3.invert(CMO))
    return robot, scene, q0


def twin_gantry(case):
    robot, scene, q0 = case
    r = twin.run_servo(scene, laws.get_law("ibvs"), twin.TruthSource(scene), CFG, q0, robot)
    return r.steps


def batch(n, rng):
    scene = ServoScene("square", CAM, None, SQUARE, None, se3.invert(CDMO))
    starts = []
    for _ in range(n):
        t = np.array([0.15, -0.1, 1.0]) + rng.uniform(-0.05, 0.05, 3)
        starts.append(se3.invert(se3.pose_from_thetau(t, np.deg2rad([10, -10, 50])
                                                      + rng.uniform(-0.1, 0.1, 3))))
    b = run_batch(scene, "ibvs", CFG, np.stack(starts))
    return int(b.steps.sum())


def timed(fn, *args):
    t = time.perf_counter()
    steps = fn(*args)
    return steps / (time.perf_counter() - t), steps


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rounds", type=int, default=5)
    ap.add_argument("--batch", type=int, default=256)
    ap.add_argument("--out", type=Path, help="where to write the tables (default "
                    "docs/benchmarks)")
    args = ap.parse_args()
    try:
        case = gantry_case()
    except Exception as e:  # the robot package may be missing: say so, measure the rest
        print(f"gantry: not measured ({e})")
        case = None
    twin_free(), baseline()  # warm up (the first call of a compiled kernel loads it)
    if case is not None:
        twin_gantry(case)
    rows = {"baseline": [], "twin free": [], "twin gantry": [], "batch": []}
    round_rows = []
    for k in range(args.rounds):
        rng = np.random.default_rng(k)
        line = []
        b, b_steps = timed(baseline)
        rows["baseline"].append(b)
        round_rows.append({"round": k + 1, "case": "baseline", "sps": b, "ratio": 1.0,
                           "steps": b_steps})
        for name, fn, a in (("twin free", twin_free, ()), ("twin gantry", twin_gantry, (case,)),
                            ("batch", batch, (args.batch, rng))):
            if name == "twin gantry" and case is None:
                continue
            sps, steps = timed(fn, *a)
            rows[name].append(sps / b)
            round_rows.append({"round": k + 1, "case": name, "sps": sps, "ratio": sps / b,
                               "steps": steps})
            line.append(f"{name} {sps:9.0f} steps/s ({sps / b:5.2f}x, {steps} steps)")
        print(f"round {k + 1}: baseline {b:8.0f} steps/s | " + " | ".join(line))
    print("median over rounds:")
    base = float(np.median(rows["baseline"]))
    print(f"  baseline     {base:9.0f} steps/s")
    medians = [{"case": "baseline", "sps": base, "ratio": 1.0}]
    for name in ("twin free", "twin gantry", "batch"):
        if rows[name]:
            r = float(np.median(rows[name]))
            medians.append({"case": name, "sps": r * base, "ratio": r,
                            "ratio_min": min(rows[name]), "ratio_max": max(rows[name])})
            print(f"  {name:<12} {r * base:9.0f} steps/s "
                  f"({r:.2f}x the baseline, min-max {min(rows[name]):.2f}-"
                  f"{max(rows[name]):.2f})")
    md = write_tables(
        "servo", "Servo steps per second on truth features",
        [(f"Median over {args.rounds} alternating rounds",
          [("case", "case"), ("sps", "steps/s"), ("ratio", "ratio to the baseline (median)"),
           ("ratio_min", "ratio, min"), ("ratio_max", "ratio, max")], medians),
         ("Each round",
          [("round", "round"), ("case", "case"), ("sps", "steps/s"),
           ("ratio", "ratio to the round's baseline"), ("steps", "steps run")], round_rows)],
        "python bench/bench_servo.py " + " ".join(sys.argv[1:]),
        notes=["The task: ViSP's tutorial, IBVS on 4 points, λ 0.5, dt 40 ms, L at the current "
               "value. The baseline is the task as a bare NumPy loop, measured in the same "
               "round as each case; the median steps/s of a case is its median ratio times "
               "the baseline's median.",
               f"batch: {args.batch} trials from perturbed starts in one NumPy loop (free "
               "camera, truth features); its steps/s counts the steps of all trials.",
               "Goal: 20,000 steps/s for one trial."] +
              ([] if case is not None else ["gantry: not measured (the robot could not be "
                                            "loaded)."]),
        out_dir=args.out)
    print(f"tables: {md}")


if __name__ == "__main__":
    main()
