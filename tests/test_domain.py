"""Convergence domains: sampled initial poses, each trial's outcome, sampled sweeps.

The sampled poses are checked against what each perturbation must leave unchanged (hand
derived), the draws' distributions against their moments; every outcome class is produced
by a constructed trial and recognised as that class; a sampled sweep gives the same bytes
on the local pool and a Dask LocalCluster and reuses every unit on a rerun.
"""

import math

import numpy as np
import pandas as pd
import pytest

from vsreplay.errors import SpecError
from vsreplay.geometry import se3
from vsreplay.servo.domain import OUTCOMES, TrialRunner, outcome_of, trial_seed
from vsreplay.servo.spec import load_servo_spec
from vsreplay.sweeps.domainstats import binned_rates, law_pair, law_summary
from vsreplay.sweeps.sampling import Sample, draw, initial_pose, pose_offsets, trial_draws
from vsreplay.sweeps.spec import parse_sweep_spec

D = se3.look_at([0.1, -0.05, -0.6], [0.02, 0.01, 0.0], 0.3)  # a desired camera pose, m
C = np.array([0.02, 0.01, 0.0])                                # the target's centroid, m


def _in_camera(T, p):
    return (se3.invert(T) @ np.r_[p, 1.0])[:3]


# --------------------------------------------------------------------------- the poses


def test_a_rotation_about_the_target_keeps_the_centroid_where_the_camera_sees_it():
    axis = np.array([0.3, -0.8, 0.5]) / np.linalg.norm([0.3, -0.8, 0.5])
    T = initial_pose(D, C, {"rotation_deg": (40.0, (axis, "target"))})
    np.testing.assert_allclose(_in_camera(T, C), _in_camera(D, C), atol=1e-12)  # m
    angle, distance = pose_offsets(T, D, C)
    assert angle == pytest.approx(40.0, abs=1e-9)                                # deg
    assert distance == pytest.approx(np.linalg.norm(D[:3, 3] - C), abs=1e-12)    # m
    # the camera turned about the drawn axis (world frame): R_T R_D^T = R(axis, 40 deg)
    rel = T[:3, :3] @ D[:3, :3].T
    np.testing.assert_allclose(se3.thetau(rel), np.deg2rad(40.0) * axis, atol=1e-12)


def test_a_rotation_about_the_camera_keeps_its_centre():
    axis = np.array([0.0, 1.0, 0.0])
    T = initial_pose(D, C, {"rotation_deg": (25.0, (axis, "camera"))})
    np.testing.assert_allclose(T[:3, 3], D[:3, 3], atol=1e-15)
    np.testing.assert_allclose(se3.thetau((se3.invert(D) @ T)[:3, :3]),
                               [0.0, np.deg2rad(25.0), 0.0], atol=1e-12)


def test_distance_roll_and_translation_do_what_they_say():
    T = initial_pose(D, C, {"distance_m": (0.9, None)})
    assert _in_camera(T, C)[2] == pytest.approx(0.9, abs=1e-12)              # the depth, m
    np.testing.assert_allclose(_in_camera(T, C)[:2], _in_camera(D, C)[:2], atol=1e-12)
    np.testing.assert_allclose(T[:3, :3], D[:3, :3], atol=0)
    T = initial_pose(D, C, {"roll_deg": (30.0, None)})
    np.testing.assert_allclose(T[:3, 2], D[:3, 2], atol=1e-15)                # optical axis
    assert math.degrees(math.acos(T[:3, 0] @ D[:3, 0])) == pytest.approx(30.0, abs=1e-9)
    t = np.array([0.01, -0.02, 0.03])
    T = initial_pose(D, C, {"translation_m": (t, None)})
    np.testing.assert_allclose(se3.invert(D) @ T[:, 3], [*t, 1.0], atol=1e-15)


def test_the_draws_have_their_distributions_moments():
    n = 20000
    d = draw([Sample(quantity="rotation_deg", uniform=(10.0, 50.0)),
              Sample(quantity="translation_m", ball=0.05),
              Sample(quantity="roll_deg", normal=(5.0, 2.0))], n, 11)
    axes = d["rotation_deg"]["axis"]
    np.testing.assert_allclose(np.linalg.norm(axes, axis=1), 1.0, atol=1e-15)
    # uniform on the sphere: mean 0 (sd 1/sqrt(3n) per component), E[z^2] = 1/3
    assert np.abs(axes.mean(axis=0)).max() < 4 / math.sqrt(3 * n)
    assert np.mean(axes[:, 2] ** 2) == pytest.approx(1 / 3, abs=4 * math.sqrt(4 / 45 / n))
    ang = d["rotation_deg"]["values"]
    assert ang.min() >= 10.0 and ang.max() <= 50.0
    assert ang.mean() == pytest.approx(30.0, abs=4 * 40 / math.sqrt(12 * n))   # deg
    r = np.linalg.norm(d["translation_m"]["values"], axis=1)
    assert r.max() <= 0.05
    inner = np.mean(r < 0.025)                   # uniform in the ball: (1/2)^3 inside r/2
    assert inner == pytest.approx(1 / 8, abs=4 * math.sqrt(1 / 8 * 7 / 8 / n))
    roll = d["roll_deg"]["values"]
    assert roll.mean() == pytest.approx(5.0, abs=4 * 2 / math.sqrt(n))
    assert roll.std() == pytest.approx(2.0, rel=0.05)


def test_each_entry_has_its_own_stream_and_the_same_seed_the_same_draws():
    a = [Sample(quantity="rotation_deg", uniform=(0.0, 90.0))]
    b = [*a, Sample(path="control.gain", values=[0.2, 0.5, 1.0])]
    da, db = draw(a, 50, 3), draw(b, 50, 3)
    np.testing.assert_array_equal(da["rotation_deg"]["values"], db["rotation_deg"]["values"])
    np.testing.assert_array_equal(da["rotation_deg"]["axis"], db["rotation_deg"]["axis"])
    assert set(db["control.gain"]["values"]) == {0.2, 0.5, 1.0}
    assert draw(b, 50, 3)["control.gain"]["values"] == db["control.gain"]["values"]
    assert not np.array_equal(draw(a, 50, 4)["rotation_deg"]["values"],
                              da["rotation_deg"]["values"])
    _picks, paths, cols = trial_draws(db, 7)
    assert paths == {"control.gain": db["control.gain"]["values"][7]}
    assert cols["sample:rotation_deg"] == da["rotation_deg"]["values"][7]
    assert {f"sample:rotation_deg_axis_{c}" for c in "xyz"} <= set(cols)


def test_trial_seeds_differ_per_trial_and_not_per_law():
    seeds = {trial_seed(0, i) for i in range(1000)}
    assert len(seeds) == 1000 and all(0 <= s < 2**63 for s in seeds)
    assert trial_seed(5, 3) == trial_seed(5, 3) != trial_seed(6, 3)


# --------------------------------------------------------------------------- the spec


BASE = {"name": "d", "scenario": "tetrahedron-table2", "laws": ["ibvs"], "samples": 10,
        "sample": [{"quantity": "rotation_deg", "uniform": [0, 30]}]}


@pytest.mark.parametrize("change, message", [
    ({"samples": None}, "give 'samples' (how many trials) and [[sample]] entries together"),
    ({"sample": []}, "give 'samples' (how many trials) and [[sample]] entries together"),
    ({"laws": []}, "'samples' draws initial poses of servo trials: give 'laws'"),
    ({"trackers": ["seed"]}, "'samples' draws servo trials, which score no tracker"),
    ({"sample": [{"quantity": "rotation_deg", "ball": 0.1}]}, "'ball' draws translation_m only"),
    ({"sample": [{"quantity": "translation_m", "uniform": [0, 1]}]},
     "translation_m: give 'ball' (radius, m) or 'box' (half-sides, m)"),
    ({"sample": [{"quantity": "distance_m", "normal": [0.5, 0.1]}]},
     "distance_m: give 'uniform' or 'values'"),
    ({"sample": [{"quantity": "distance_m", "uniform": [0.0, 1.0]}]},
     "distance_m: expected distances > 0, got 0.0"),
    ({"sample": [{"quantity": "roll_deg", "uniform": [5, 1]}]},
     "uniform: expected [low, high] with low <= high, got [5.0, 1.0]"),
    ({"sample": [{"quantity": "roll_deg", "uniform": [0, 1]},
                 {"quantity": "roll_deg", "uniform": [0, 2], "name": "r2"}]},
     "a pose quantity is sampled twice"),
    ({"sample": [{"quantity": "roll_deg", "uniform": [0, 1], "pivot": "camera"}]},
     "'pivot' applies to rotation_deg only"),
    ({"sample": [{"path": "control.gain"}]}, "give exactly one distribution"),
    ({"sample": [{"quantity": "roll_deg", "path": "control.gain", "uniform": [0, 1]}]},
     "give exactly one of 'quantity' and 'path'"),
    ({"servo": {"source": "truth", "sources": ["truth"]}}, "give 'source' or 'sources'"),
    ({"servo": {"sources": ["truth", "truth"]}}, "'sources': expected distinct source names"),
    ({"samples": None, "sample": None, "servo": {"sources": ["truth", "noise:gaussian"]}},
     "'servo.sources' compares sources over sampled initial poses"),
    ({"samples": 600_000, "laws": ["ibvs", "pbvs"]},
     "1200000 servo trials (1 sequences x 600000 samples x 2 laws), more than the limit"),
])
def test_bad_sample_parts_are_refused_naming_what_is_wrong(change, message):
    from vsreplay.sweeps.spec import combinations

    data = {k: v for k, v in {**BASE, **change}.items() if v is not None}
    with pytest.raises(SpecError) as err:
        combinations(parse_sweep_spec(data, "d.toml"))
    assert message in str(err.value)
    assert str(err.value).startswith("d.toml") or "sweep 'd'" in str(err.value)


def test_a_sampled_sweep_renders_nothing_by_default():
    spec = parse_sweep_spec(BASE)
    assert spec.trackers == () and spec.samples == 10
    assert "samples" not in parse_sweep_spec({**{k: v for k, v in BASE.items()
                                                 if k not in ("samples", "sample")},
                                              "trackers": ["seed"]}).resolved()


# --------------------------------------------------------------------------- outcomes


@pytest.fixture(scope="module")
def runners():
    out = {}

    def get(name, *overrides):
        key = (name, overrides)
        if key not in out:
            spec, base = load_servo_spec(name, overrides=list(overrides))
            out[key] = TrialRunner(spec, base)
        return out[key]
    return get


def _trial(runner, picks, index=0):
    T = initial_pose(runner.scene.desired_cam2world, runner.scene.target_centroid, picks)
    return runner.run(T, index)


def test_every_outcome_class_is_known_and_the_rank_deficient_matrix_is_a_singularity():
    from vsreplay.servo.twin import STOP_REASONS

    assert {outcome_of(r) for r in STOP_REASONS} <= set(OUTCOMES)
    assert outcome_of("degenerate") == "singularity"
    with pytest.raises(ValueError, match="stop_reason: expected one of"):
        outcome_of("tired")


def test_converged(runners):
    row = _trial(runners("table2-ibvs"), {"rotation_deg": (20.0, ([0, 1.0, 0], "target"))})
    assert row["outcome"] == "converged" and row["final_position_error_mm"] < 1.0
    assert row["time_to_converge_s"] == pytest.approx(0.04 * (row["steps"] - 4), abs=1e-9)
    assert row["closest_joint"] in runners("table2-ibvs").robot.joint_names


def test_a_translated_view_leaves_the_image_at_once_on_the_left(runners):
    r = runners("table1-ibvs")
    T = r.scene.desired_cam2world @ se3.make_pose(np.eye(3), [1.0, 0.0, 0.0])
    row = r.run(T, 0)
    # the camera moved 1 m along its x: every point moves left, the leftmost leaves first
    obj2cam = se3.invert(T)
    u = r.scene.camera.fx * (obj2cam[:3, :3] @ r.scene.points_obj.T + obj2cam[:3, 3:])
    u = u[0] / (obj2cam[2, :3] @ r.scene.points_obj.T + obj2cam[2, 3]) + r.scene.camera.cx
    assert u.min() < -0.5
    assert (row["outcome"], row["out_of_view_step"], row["out_of_view_side"],
            row["out_of_view_feature"]) == ("starts_out_of_view", 0, "left", int(np.argmin(u)))


def test_a_feature_leaving_the_image_on_the_way(runners):
    # ibvs with L* on a 150 deg roll: the points swing out (the top border, step 16)
    row = _trial(runners("table1-ibvs", 'control.interaction="desired"'),
                 {"roll_deg": (150.0, None)})
    assert (row["outcome"], row["out_of_view_side"]) == ("out_of_view", "top")
    assert row["out_of_view_step"] == row["steps"] > 0 and row["min_border_margin_px"] < 0


def test_diverged(runners):
    row = _trial(runners("table1-ibvs", 'control.interaction="desired"',
                         "control.diverge_factor=1.5"), {"roll_deg": (150.0, None)})
    assert row["outcome"] == "diverged"


def test_a_joint_limit(runners):
    # a draw of a sampled domain (seed 5, trial 9): 49 deg about the target, rolled -44
    # deg, 0.83 m away; the gantry's z carriage reaches its limit on the way
    from vsreplay.servo.runs import run_loop
    from vsreplay.servo.twin import TruthSource

    r = runners("table2-ibvs")
    picks = {"distance_m": (0.8267683830218908, None), "roll_deg": (-43.62687002503454, None),
             "rotation_deg": (49.13715310295182, ([0.29388618, -0.07688073, -0.95274355],
                                                  "target"))}
    row = _trial(r, picks)
    assert row["outcome"] == "joint_limit" and row["steps"] > 0
    T = initial_pose(r.scene.desired_cam2world, r.scene.target_centroid, picks)
    q0 = r.robot.inverse_kinematics(T, q0=r.q_desired)
    result = run_loop(r.scene, r.law, TruthSource(r.scene), r.cfg, q0, r.robot)
    # the last step again by hand: its screw, by the damped pseudo-inverse, would take a
    # joint past its limit (kinematics.joint_step says HIT, and of the carriage z)
    from vsreplay.servo import kinematics as K
    from vsreplay.servo import measure, twin

    ctrl, q = twin.Controller(r.scene, r.law, r.cfg), result.q[-1]
    meas = measure.truth(r.scene, r.robot.cam2world(q))
    s, e, en = ctrl.error(meas)
    v = twin._saturate(ctrl.screw(meas, s, e, en)[0], r.cfg)
    dq = K.damped_least_squares(r.robot.jacobian(q), v, r.cfg.damping)
    _q_next, _, outcome = K.joint_step(q, dq, r.robot.dq_max, r.robot.q_min, r.robot.q_max,
                                      r.cfg.dt_s, False)
    assert outcome == K.STEP_HIT
    past = np.flatnonzero((q + dq * r.cfg.dt_s < r.robot.q_min) |
                          (q + dq * r.cfg.dt_s > r.robot.q_max))
    assert [r.robot.joint_names[j] for j in past] == ["q3_z"]
    margins = np.min(np.minimum(result.q - r.robot.q_min, r.robot.q_max - result.q) /
                     (r.robot.q_max - r.robot.q_min), axis=0)
    assert row["min_joint_margin"] == pytest.approx(margins.min(), abs=1e-12)
    assert row["closest_joint"] == r.robot.joint_names[int(np.argmin(margins))]


def test_a_robot_singularity_and_an_unreachable_pose(runners):
    r = runners("table2-ibvs", "control.min_manipulability=10.0")
    row = _trial(r, {})
    assert (row["outcome"], row["steps"]) == ("singularity", 0)
    assert row["min_manipulability"] < 10.0
    row = _trial(runners("table2-ibvs"), {"distance_m": (5.0, None)})
    assert row["outcome"] == "unreachable" and row["steps"] is None
    assert "out of reach inside the joint limits" in row["message"]


def test_a_rank_deficient_interaction_matrix_is_a_singularity():
    # the square seen from its desired view rolled by 180 deg: every point's straight line
    # to its goal passes through the principal point, IBVS backs off without bound and L
    # loses its rank (tests/test_servo.py: "degenerate"); the trial row says singularity
    from tests.test_servo import CDMO, visp_scene
    from vsreplay.servo import domain, laws, twin

    start = se3.invert(se3.pose_from_thetau([0.0, 0.0, CDMO[2, 3]], [0.0, 0.0, np.pi]))
    cfg = twin.ServoConfig(gain=1.0, dt_s=0.01, tolerance=1e-6, converge_steps=1,
                           max_steps=1500, stop_out_of_view=False)
    result = twin.run_servo(visp_scene(), laws.get_law("ibvs"),
                            twin.TruthSource(visp_scene()), cfg, start)
    row = domain.trial_row(result, visp_scene())
    assert (row["stop_reason"], row["outcome"]) == ("degenerate", "singularity")


def test_a_stall_is_a_local_minimum_recognised_by_its_rule(runners):
    # a gain so low (0.001/s) that the camera creeps below the stall speeds (1 mm/s, 0.1
    # deg/s) and the error falls by 0.2 % in 2 s: the rule's case, built on purpose
    r = runners("table1-ibvs", "control.gain=0.001", "control.stall_time_s=2.0")
    T = initial_pose(r.scene.desired_cam2world, r.scene.target_centroid,
                     {"roll_deg": (30.0, None)})
    from vsreplay.servo.runs import run_loop
    from vsreplay.servo.twin import TruthSource

    result = run_loop(r.scene, r.law, TruthSource(r.scene), r.cfg, T, None)
    assert result.stop_reason == "local_minimum"
    en, w = result.error_norm, 50                     # 2 s at 0.04 s a step
    stalled = [k for k in range(w, len(en)) if en[k] >= 0.99 * en[k - w]]
    assert stalled[0] == result.steps == w            # the first step the rule holds
    assert en[-1] > r.cfg.tolerance
    assert _trial(r, {"roll_deg": (30.0, None)})["outcome"] == "local_minimum"


def test_lost_and_step_cap(runners):
    row = _trial(runners("table1-ibvs", 'source="noise:dropout"', "noise.dropout=0.99"),
                 {"roll_deg": (10.0, None)})
    assert row["outcome"] == "lost"
    row = _trial(runners("table1-ibvs", "control.max_steps=10"), {"roll_deg": (10.0, None)})
    assert (row["outcome"], row["steps"]) == ("step_cap", 10)


# --------------------------------------------------------------------------- statistics


def _table(law, outcomes, ratios=None):
    return pd.DataFrame({"condition": law, "law": law, "sequence": "s",
                         "sample": range(len(outcomes)),
                         "outcome": outcomes,
                         "path_length_ratio": ratios or [1.0] * len(outcomes),
                         "time_to_converge_s": 1.0, "x": np.arange(len(outcomes), dtype=float)})


def test_the_success_rate_counts_valid_starts_only():
    g = _table("a", ["converged"] * 6 + ["out_of_view", "unreachable", "starts_out_of_view",
                                         "joint_limit"])
    s = law_summary(g)
    assert (s["trials"], s["counted"]) == (10, 8)
    assert (s["success"]["successes"], s["success"]["n"]) == (6, 8)
    from scipy.stats import beta

    assert s["success"]["low"] == pytest.approx(beta.ppf(0.025, 6, 3), abs=1e-12)
    assert s["rates"]["out_of_view"]["successes"] == 1
    assert s["outcomes"]["unreachable"] == 1 and s["outcomes"]["converged"] == 6


def test_binned_rates_and_paired_laws_by_hand():
    a = _table("a", ["converged", "converged", "diverged", "converged", "diverged", "converged"])
    b = _table("b", ["converged", "diverged", "diverged", "diverged", "converged", "converged"])
    df = pd.concat([a, b])
    bins = binned_rates(df, "x", ["a", "b"], bins=2)   # x = 0..5: bins [0, 2.5), [2.5, 5]
    assert bins["edges"] == [0.0, 2.5, 5.0]
    assert [r["successes"] for r in bins["laws"]["a"]] == [2, 2]
    assert [r["successes"] for r in bins["laws"]["b"]] == [1, 2]
    pair = law_pair(df, "a", "b")["success"]
    # discordant: a only on samples 1 and 3, b only on sample 4
    assert (pair["a_only"], pair["b_only"]) == (2, 1)
    assert pair["p"] == pytest.approx(1.0, abs=1e-12)   # 2 * P(X <= 1 | 3, 1/2) = 1


def test_a_tracker_lost_in_the_rendered_loop_is_a_lost_trial(runners):
    # the closed loop through the renderer with a plug-in tracker that raises after its
    # init (tests/test_rendered_servo.py): the trial's outcome is "lost" at its first step
    r = runners("book-hybrid-rendered", "source='rendered:test_rendered_servo:_Breaks'",
                "control.max_steps=6")
    row = _trial(r, {"roll_deg": (5.0, None)})
    assert (row["outcome"], row["stop_reason"], row["steps"]) == ("lost", "lost", 1)
    assert row["steps_lost"] == 1


def test_an_error_that_stops_falling_while_the_camera_moves_is_no_local_minimum(runners):
    # trial 12 of datasets/sweeps/domain-table2-arm.toml (its initial pose as the domain
    # unit records it): IBVS on the 6R arm near its elbow's stretched singularity; over
    # 2 s the image error does not fall by 1 % while the camera moves at more than 100
    # mm/s: a transient, not a stall (the rule asks both)
    from vsreplay.servo.runs import run_loop
    from vsreplay.servo.spec import pose_matrix
    from vsreplay.servo.twin import TruthSource
    from vsreplay.synth.spec import Pose

    r = runners("table2-ibvs", 'robot="arm"', "control.stall_time_s=2.0")
    T = pose_matrix(Pose(t_m=(-0.060871163252444675, -0.20623956930243484,
                              -0.7622094117013676),
                         thetau_deg=(-17.472151458242344, -32.259590517458086,
                                     -109.06332302513732)))
    q0 = r.robot.inverse_kinematics(T, q0=r.q_desired)
    res = run_loop(r.scene, r.law, TruthSource(r.scene), r.cfg, q0, r.robot)
    en, w = res.error_norm, r.cfg.stall_steps
    k = next(k for k in range(w, len(en)) if en[k] >= 0.99 * en[k - w])   # the error stalls
    assert np.linalg.norm(res.screw[k - w:k, :3], axis=1).max() > 0.1     # m/s: it moves
    assert res.stop_reason != "local_minimum"
    assert r.run(T, 12)["outcome"] == outcome_of(res.stop_reason)
