"""Batched robot trials against the twin's one-by-one trials through Pinocchio.

:func:`vsreplay.servo.batch.run_batch` steps ``B`` trials with the chain kinematics of
:mod:`vsreplay.servo.chain`; :func:`vsreplay.servo.twin.run_servo` steps one with
Pinocchio. On random initial poses of the gantry and the arm they agree step for step (the
camera pose and the joint positions of every step to 1e-9) and in every figure of the
trial rows.
"""

import numpy as np
import pytest

from vsreplay.servo.batch import run_batch
from vsreplay.servo.domain import TrialRunner, batch_rows, trial_row
from vsreplay.servo.runs import run_loop
from vsreplay.servo.spec import load_servo_spec
from vsreplay.servo.twin import TruthSource
from vsreplay.sweeps.sampling import Sample, draw, initial_pose, trial_draws

_SAMPLES = [Sample(quantity="rotation_deg", uniform=(0.0, 90.0)),
            Sample(quantity="roll_deg", uniform=(-60.0, 60.0)),
            Sample(quantity="distance_m", uniform=(0.3, 0.9))]


def _reachable_starts(runner, n, seed):
    """``n`` sampled initial poses the robot reaches, as joint positions (B, dof)."""
    d = draw(_SAMPLES, 8 * n, seed)
    out = []
    for i in range(8 * n):
        T = initial_pose(runner.scene.desired_cam2world, runner.scene.target_centroid,
                         trial_draws(d, i)[0])
        try:
            q = runner.robot.inverse_kinematics(T, q0=runner.q_desired)
        except Exception:  # out of reach: not a start
            continue
        out.append(q)
        if len(out) == n:
            return np.array(out)
    raise AssertionError(f"only {len(out)} reachable starts of {8 * n}")


@pytest.fixture(scope="module", params=["gantry", "arm"])
def trials(request):
    spec, base = load_servo_spec("table2-ibvs", overrides=[
        f'robot="{request.param}"', "control.stall_time_s=2.0", "control.max_steps=700"])
    runner = TrialRunner(spec, base)
    Q0 = _reachable_starts(runner, 20, 5)
    res, trace_T, trace_q = run_batch(runner.scene, "ibvs", runner.cfg, Q0, runner.robot,
                                      trace=True)
    one = [run_loop(runner.scene, runner.law, TruthSource(runner.scene), runner.cfg, q,
                    runner.robot) for q in Q0]
    return runner, res, trace_T, trace_q, one


def test_batched_trials_equal_pinocchios_step_for_step(trials):
    _runner, res, trace_T, trace_q, one = trials
    for i, r in enumerate(one):
        assert res.stop_reason[i] == r.stop_reason and res.steps[i] == r.steps, i
        K = len(r.cam2world)
        np.testing.assert_allclose(trace_T[:K, i], r.cam2world, atol=1e-9, rtol=0)   # m
        np.testing.assert_allclose(trace_q[:K, i], r.q, atol=1e-9, rtol=0)       # rad, m
        assert np.isnan(trace_T[K:, i]).all()
    outcomes = {str(x) for x in res.stop_reason}
    assert "converged" in outcomes and len(outcomes) >= 2, outcomes   # not all one way


def test_batched_rows_equal_the_twins_rows(trials):
    runner, res, _, _, one = trials
    rows = batch_rows(res, runner.scene, runner.robot)
    for row, r in zip(rows, one, strict=True):
        want = {**trial_row(r, runner.scene, runner.robot), "message": ""}
        assert row.keys() == want.keys()
        for k, v in want.items():
            if isinstance(v, float):
                assert row[k] == pytest.approx(v, abs=1e-7), k     # mm, deg, px, ratios
            else:
                assert row[k] == v, k


def test_a_domain_unit_runs_ibvs_as_one_batch_and_the_rows_match_one_by_one(trials):
    runner = trials[0]
    assert runner.batchable()
    d = draw(_SAMPLES, 12, 9)
    initials = [initial_pose(runner.scene.desired_cam2world, runner.scene.target_centroid,
                             trial_draws(d, i)[0]) for i in range(12)]
    many = runner.run_many(initials, list(range(12)))
    one = [runner.run(T, i) for i, T in enumerate(initials)]
    assert [r["outcome"] for r in many] == [r["outcome"] for r in one]
    assert {"converged", "unreachable"} <= {r["outcome"] for r in one}  # both paths
    for a, b in zip(many, one, strict=True):
        assert a.keys() == b.keys()
        for k, v in b.items():
            if isinstance(v, float):
                assert a[k] == pytest.approx(v, abs=1e-7), k
            elif k != "message" or b["outcome"] != "unreachable":
                assert a[k] == v, k
