"""TUM trajectory exports: the quaternion convention by hand, the file format as evo reads
it, round trips to 1e-9, and the dataset and servo exports against their tables."""

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from vsreplay.errors import InputError
from vsreplay.reports import exports as X
from vsreplay.servo import runs
from vsreplay.servo import spec as S
from vsreplay.synth.trajectory import read_tum

H = np.sqrt(0.5)


def rotation_angle(R):
    """Angle (rad) of rotation matrices (K, 3, 3), accurate near 0 (atan2 of the
    antisymmetric part's norm and the trace)."""
    s = np.stack([R[:, 2, 1] - R[:, 1, 2], R[:, 0, 2] - R[:, 2, 0], R[:, 1, 0] - R[:, 0, 1]], -1)
    return np.arctan2(np.linalg.norm(s, axis=1), np.trace(R, axis1=1, axis2=2) - 1.0)


def poses(rotations, translations):
    P = np.tile(np.eye(4), (len(rotations), 1, 1))
    P[:, :3, :3], P[:, :3, 3] = rotations, translations
    return P


def data_lines(path):
    return [line for line in path.read_text().splitlines() if not line.startswith("#")]


def test_quaternion_convention_by_hand(tmp_path):
    # 90 deg about z takes x to y: columns are the images of the axes
    Rz90 = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    # Hamilton: q = (sin(45°) z, cos(45°)); qw last; the JPL convention would give qz = -qw
    np.testing.assert_allclose(X.quaternions_xyzw(Rz90[None]), [[0, 0, H, H]], atol=1e-15)
    # 270 deg about z: q = (0, 0, sin 135°, cos 135°) = (0, 0, H, -H), written with qw >= 0
    np.testing.assert_allclose(X.quaternions_xyzw(Rz90.T[None]), [[0, 0, -H, H]], atol=1e-15)
    # 180 deg about x: (1, 0, 0, 0)
    np.testing.assert_allclose(X.quaternions_xyzw(np.diag([1.0, -1.0, -1.0])[None]),
                               [[1, 0, 0, 0]], atol=1e-15)
    path = X.write_tum(tmp_path / "z.tum", [0.5], poses([Rz90], [[1.0, 2.0, 3.0]]))
    (line,) = data_lines(path)
    t, tx, ty, tz, qx, qy, qz, qw = map(float, line.split(" "))
    assert (t, tx, ty, tz) == (0.5, 1.0, 2.0, 3.0)
    assert qx == 0.0 and qy == 0.0
    assert qz == pytest.approx(H, abs=1e-15) and qw == pytest.approx(H, abs=1e-15)
    # the term-by-term reader's matrix of that line is the hand matrix again
    np.testing.assert_allclose(X.read_tum_like_evo(path)[1][0, :3, :3], Rz90, atol=1e-15)


@pytest.fixture
def random_poses():
    rng = np.random.default_rng(7)
    K = 200
    Rs = Rotation.random(K, random_state=rng).as_matrix()
    Rs[:3] = [np.eye(3), np.diag([1.0, -1.0, -1.0]), np.diag([-1.0, -1.0, 1.0])]  # qw = 0 too
    t = np.cumsum(rng.uniform(1e-3, 0.1, K))
    return t, poses(Rs, rng.normal(0.0, 2.0, (K, 3)))


def test_round_trip_to_1e9(random_poses, tmp_path):
    t, P = random_poses
    path = X.write_tum(tmp_path / "r.tum", t, P)
    t2, P2, q = X.read_tum_like_evo(path)
    assert np.array_equal(t2, t)  # repr of floats: the same float back
    assert np.abs(P2[:, :3, 3] - P[:, :3, 3]).max() <= 1e-9  # m
    rel = np.swapaxes(P2[:, :3, :3], 1, 2) @ P[:, :3, :3]
    assert rotation_angle(rel).max() <= 1e-9  # rad
    assert np.all(q[:, 3] >= 0)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-15)
    # the project's own TUM reader (scipy) agrees
    t3, P3 = read_tum(path)
    assert np.array_equal(t3, t)
    assert rotation_angle(np.swapaxes(P3[:, :3, :3], 1, 2) @ P[:, :3, :3]).max() <= 1e-9


def test_file_layout_is_what_evo_parses(random_poses, tmp_path):
    t, P = random_poses
    path = X.write_tum(tmp_path / "r.tum", t[:5], P[:5])
    text = path.read_text()
    lines = text.splitlines()
    assert lines[0].startswith("#") and text.endswith("\n") and "\t" not in text
    for line in lines[1:]:
        assert line == line.strip() and line.count(" ") == 7 and "  " not in line


@pytest.mark.parametrize("text, found", [
    ("0 1 2 3 0 0 0 1 \n", "9 entries"),  # trailing delimiter
    ("0 1 2  3 0 0 0 1\n", "9 entries"),  # two spaces
    ("0 1 2 3 0 0 1\n", "7 entries"),
    ("0 1 2 3 0 0 0 1\n\n1 1 2 3 0 0 0 1\n", "0 entries"),  # a blank line
    ("# only a comment\n", "no rows"),
])
def test_the_evo_like_reader_refuses_what_evo_refuses(tmp_path, text, found):
    path = tmp_path / "bad.tum"
    path.write_text(text)
    with pytest.raises(X.TumFormatError, match=found):
        X.read_tum_like_evo(path)


def test_evo_reads_the_export(random_poses, tmp_path):
    file_interface = pytest.importorskip("evo.tools.file_interface")
    t, P = random_poses
    path = X.write_tum(tmp_path / "r.tum", t, P)
    traj = file_interface.read_tum_trajectory_file(str(path))
    np.testing.assert_array_equal(traj.timestamps, t)
    np.testing.assert_allclose(np.array(traj.poses_se3), P, atol=1e-12)


def test_bad_poses_are_refused(tmp_path):
    P = np.tile(np.eye(4), (3, 1, 1))
    for t, Q, message in [([0.0, 1.0, 1.0], P, "increase strictly"),
                          ([0.0, np.nan, 2.0], P, "finite"),
                          ([0.0, 1.0], P, r"\(K, 4, 4\)"),
                          ([0.0, 1.0, 2.0], P * [[[2.0]]], "not a rotation")]:
        with pytest.raises(InputError, match=message):
            X.write_tum(tmp_path / "bad.tum", t, Q)
    assert not (tmp_path / "bad.tum").exists()


def test_dataset_export_is_the_truth(small_book, tmp_path):
    out = tmp_path / "book.tum"
    assert X.dataset_tum(small_book, out) == 5
    truth = pd.read_parquet(small_book / "truth.parquet")
    t, P, _ = X.read_tum_like_evo(out)
    assert np.array_equal(t, truth["t_s"].to_numpy())
    for k in range(5):
        want = np.array([[truth[f"cam2world_{i}{j}"][k] for j in range(4)] for i in range(3)])
        assert np.abs(P[k, :3, 3] - want[:, 3]).max() <= 1e-12
        assert rotation_angle((P[k, :3, :3].T @ want[:, :3])[None])[0] <= 1e-12
    with pytest.raises(InputError, match="inside the input"):
        X.dataset_tum(small_book, small_book / "t.tum")


def test_servo_export_is_the_steps_table(tmp_path):
    spec, base = S.load_servo_spec("table1-ibvs", ["control.max_steps=20"])
    result, summary, info = runs.run_spec(spec, base)
    run_dir = tmp_path / "run"
    runs.write_servo_run(run_dir, spec, result, summary, info)
    out = tmp_path / "servo.tum"
    assert X.servo_tum(run_dir, out) == 21
    steps = pd.read_parquet(run_dir / "steps.parquet")
    t, P, _ = X.read_tum_like_evo(out)
    np.testing.assert_array_equal(t, steps["t_s"])
    np.testing.assert_array_equal(P[0, :3, 3], [0.0, 0.0, -0.5])  # Table 1's initial pose, m
    np.testing.assert_allclose(P[:, :3, 3], steps[[f"cam2world_{i}3" for i in range(3)]],
                               rtol=0, atol=1e-12)
    R = np.stack([[[steps[f"cam2world_{i}{j}"][k] for j in range(3)] for i in range(3)]
                  for k in range(len(steps))])
    assert rotation_angle(np.swapaxes(P[:, :3, :3], 1, 2) @ R).max() <= 1e-12
    with pytest.raises(InputError, match="inside the input"):
        X.servo_tum(run_dir, run_dir / "x.tum")
    with pytest.raises(InputError, match="not a vsreplay servo run"):
        X.servo_tum(tmp_path, tmp_path / "y.tum")
