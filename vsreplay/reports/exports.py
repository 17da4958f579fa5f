"""Trajectory exports in the TUM format, for evo and other SLAM tools.

A TUM trajectory file has one pose a line, ``t tx ty tz qx qy qz qw``: time (s), the
position of the camera in the world frame (m) and its orientation as a unit quaternion,
scalar last. This is the format evo reads as ``tum`` (MichaelGrupp/evo,
``evo/tools/file_interface.py``: ``read_tum_trajectory_file`` and ``csv_read_matrix``, as
of evo 1.38.1; the evo wiki page "Formats", section "tum"): lines starting with ``#`` are
skipped, the others are split by Python's ``csv.reader`` with a single space as
delimiter, every row must have exactly 8 entries ("and no trailing delimiter at the end
of the rows"), the entries are parsed as floats, and the quaternion columns are
``qx qy qz qw`` (evo rolls them to ``qw qx qy qz``). The writer here therefore puts
exactly one space between fields, none at the ends of lines, no blank lines, and the
header on a line of its own starting with ``#``. evo 1.38.1 reads an export back to the
written matrices within 1e-12 (``tests/test_exports.py``, where evo is installed).

The pose written is ``cam2world`` (camera -> world, the pose of the camera in the world
frame), the quaternion that of its rotation in the Hamilton convention (``q v q*`` rotates
camera-frame vectors into the world frame; a rotation of 90 deg about z is
``qz = qw = sqrt(1/2)``), normalised, with ``qw >= 0``. Numbers are written as Python's
``repr`` of the float (the shortest text that reads back to the same float): times and
translations come back exactly, rotations within 1e-15 rad.
"""

import csv
import io
import os
from pathlib import Path

import numpy as np
from scipy.spatial.transform import Rotation

from vsreplay.dataset.format import pose_columns
from vsreplay.dataset.reader import open_dataset
from vsreplay.errors import InputError
from vsreplay.fileio import read_bounded
from vsreplay.outputs import atomic_file, write_file_atomic
from vsreplay.servo.runs import read_servo_run

HEADER = ("# t tx ty tz qx qy qz qw  (s; m; unit quaternion, Hamilton, scalar last, qw >= 0)"
          " cam2world: the camera's pose in the world frame")
"""The comment line at the top of every file written (evo skips lines starting with '#')."""

ORTHONORMAL_TOL = 1e-6
"""Largest ``|R^T R - I|`` entry (and ``|det R - 1|``) accepted as a rotation."""


def _check_poses(t_s, cam2world, where):
    """``(t (K,), poses (K, 4, 4))`` as float64; InputError if not K >= 1 finite poses at
    strictly increasing times with rotation parts in SO(3)."""
    t = np.asarray(t_s, dtype=np.float64)
    P = np.asarray(cam2world, dtype=np.float64)
    if t.ndim != 1 or len(t) < 1 or P.shape != (len(t), 4, 4):
        raise InputError(f"{where}: expected times (K,) and poses (K, 4, 4) with K >= 1, found "
                         f"{t.shape} and {P.shape}")
    if not (np.all(np.isfinite(t)) and np.all(np.isfinite(P))):
        raise InputError(f"{where}: times and poses must be finite (NaN or inf found)")
    if np.any(np.diff(t) <= 0):
        k = int(np.argmax(np.diff(t) <= 0)) + 1
        raise InputError(f"{where}: times must increase strictly (pose {k + 1} of {len(t)}: "
                         f"{t[k]!r} s after {t[k - 1]!r} s)")
    R = P[:, :3, :3]
    dev = np.abs(np.swapaxes(R, 1, 2) @ R - np.eye(3)).max(axis=(1, 2))
    bad = (dev > ORTHONORMAL_TOL) | (np.abs(np.linalg.det(R) - 1.0) > ORTHONORMAL_TOL)
    if bad.any():
        k = int(np.argmax(bad))
        raise InputError(f"{where}: pose {k + 1} of {len(t)}: the rotation part is not a "
                         f"rotation (|R^T R - I| = {dev[k]:.3g})")
    return t, P


def quaternions_xyzw(rotations):
    """Unit quaternions ``(qx, qy, qz, qw)`` of rotation matrices, Hamilton, ``qw >= 0``.

    Parameters
    ----------
    rotations : array_like, shape (K, 3, 3)
        Rotation matrices (``A2B``: they rotate A-frame vectors into frame B).

    Returns
    -------
    ndarray, shape (K, 4), float64
    """
    q = Rotation.from_matrix(np.asarray(rotations, dtype=np.float64)).as_quat()
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[q[:, 3] < 0] *= -1.0  # q and -q are the same rotation: the one with qw >= 0
    return q


def tum_text(t_s, cam2world, where="TUM trajectory"):
    """The text of a TUM file (see the module docstring) of poses at times.

    Parameters
    ----------
    t_s : array_like, shape (K,), s
        Strictly increasing times.
    cam2world : array_like, shape (K, 4, 4)
        Camera poses in the world frame (m).
    where : str
        What the poses are, for messages.

    Returns
    -------
    str
        The header line, then K lines ``t tx ty tz qx qy qz qw``.

    Raises
    ------
    InputError
        See :func:`_check_poses`.
    """
    t, P = _check_poses(t_s, cam2world, where)
    q = quaternions_xyzw(P[:, :3, :3])
    rows = np.column_stack([t, P[:, :3, 3], q])
    lines = [" ".join(repr(float(x)) for x in row) for row in rows]
    return "\n".join([HEADER, *lines]) + "\n"


def write_tum(path, t_s, cam2world, *, inputs=(), check=True):
    """Write poses at times as a TUM trajectory file, atomically.

    Parameters
    ----------
    path : str or Path
        The file to write (an existing file there is replaced; never one of ``inputs``).
    t_s : array_like, shape (K,), s
        Strictly increasing times.
    cam2world : array_like, shape (K, 4, 4)
        Camera -> world poses (m).
    inputs : iterable of paths
        What the poses were read from (``path`` must not be or lie inside one).

    Returns
    -------
    Path
        ``path``.
    """
    text = tum_text(t_s, cam2world, where=str(path))
    if not check:  # the caller writes into the partial folder of the run it is creating
        with atomic_file(path, "TUM trajectory") as tmp:
            tmp.write_text(text)
        return Path(path)
    return write_file_atomic(path, text, inputs=inputs, what="TUM trajectory")


def dataset_tum(dataset_dir, out_path):
    """The true camera trajectory of a dataset (``truth.parquet``: ``t_s`` and
    ``cam2world_ij``, of the left camera for a stereo rig) as a TUM file.

    Returns
    -------
    int
        Poses written (one per frame).
    """
    ds = open_dataset(dataset_dir)
    truth = ds.truth()
    write_tum(out_path, truth["t_s"], pose_columns(truth), inputs=[ds.path])
    return len(truth)


def servo_tum(run_dir, out_path, *, into_run=False):
    """The camera trajectory of a servo run folder (``steps.parquet``: ``t_s`` and
    ``cam2world_ij``, one pose a step) as a TUM file.

    ``into_run``: ``out_path`` is inside the partial run folder being written (the run
    folder is then not an input to protect).

    Returns
    -------
    int
        Poses written (one per step).
    """
    _, steps = read_servo_run(run_dir)
    try:
        poses = pose_columns(steps)
    except KeyError as e:
        raise InputError(f"{Path(run_dir) / 'steps.parquet'}: no column {e.args[0]}") from None
    write_tum(out_path, steps["t_s"], poses, inputs=[] if into_run else [run_dir],
              check=not into_run)
    return len(steps)


# ------------------------------------------------------------------------------ reading


class TumFormatError(InputError):
    """A file that evo's TUM reader would refuse."""


def _rows_like_evo(text):
    """The rows evo's ``csv_read_matrix(path, delim=" ", comment_str="#")`` makes."""
    lines = (line for line in io.StringIO(text) if not line.startswith("#"))
    return list(csv.reader(lines, delimiter=" "))


def quaternion_matrix_xyzw(q):
    """Rotation matrices of unit quaternions ``(qx, qy, qz, qw)``, Hamilton convention,
    written out term by term (independent of scipy).

    Parameters
    ----------
    q : array_like, shape (K, 4)

    Returns
    -------
    ndarray, shape (K, 3, 3)
    """
    q = np.asarray(q, dtype=np.float64)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    x, y, z, w = q.T
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)], -1),
        np.stack([2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)], -1),
        np.stack([2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)], -1),
    ], axis=1)


def read_tum_like_evo(path):
    """Read a TUM file the way evo's ``read_tum_trajectory_file`` does (see the module
    docstring), for checking exports where evo is not installed.

    Stricter than a whitespace split, as evo is: two spaces between fields, a trailing
    space, a tab or a blank line make a row of the wrong length, which evo refuses.

    Returns
    -------
    t_s : ndarray, shape (K,), s
    cam2world : ndarray, shape (K, 4, 4)
    quaternions : ndarray, shape (K, 4)
        As written, ``(qx, qy, qz, qw)``.

    Raises
    ------
    TumFormatError
        Where evo raises ``FileInterfaceException``: no rows, a row without exactly 8
        entries, an entry that is not a float.
    """
    path = Path(path)
    data = read_bounded(path, "TUM trajectory", error=TumFormatError)
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError:
        raise TumFormatError(f"{path}: not UTF-8 text") from None
    rows = _rows_like_evo(text)
    bad = next((i for i, r in enumerate(rows) if len(r) != 8), None)
    if not rows or bad is not None:
        found = "no rows" if not rows else f"row {bad + 1} has {len(rows[bad])} entries"
        raise TumFormatError(f"{path}: TUM trajectory files must have 8 entries per row and "
                             f"no trailing delimiter (space); {found}")
    try:
        mat = np.array(rows).astype(float)
    except ValueError:
        raise TumFormatError(f"{path}: an entry is not a number") from None
    P = np.tile(np.eye(4), (len(mat), 1, 1))
    P[:, :3, :3] = quaternion_matrix_xyzw(mat[:, 4:])
    P[:, :3, 3] = mat[:, 1:4]
    return mat[:, 0], P, mat[:, 4:]


# --------------------------------------------------------------------------- export command

#: What each kind of input is exported as.
EXPORTS = {"replay": (".rrd",), "servo": (".rrd", ".tum"), "dataset": (".tum",)}


def _kind_of(path):
    from vsreplay.dataset import is_dataset
    from vsreplay.replay.runfolder import is_run_folder
    from vsreplay.servo.runs import is_servo_run

    return ("replay" if is_run_folder(path) else "servo" if is_servo_run(path)
            else "dataset" if is_dataset(path) else None)


def export_name(kind, path):
    """The file name (without suffix) of an input's export: a replay run folder
    ``RUNS/<dataset>/<tracker>`` is ``<dataset>-<tracker>`` (two trackers' runs are told
    apart, and two datasets' runs of one tracker), the others their folder's name."""
    path = Path(path).resolve()
    return f"{path.parent.name}-{path.name}" if kind == "replay" else path.name


def _ours(target):
    """Whether ``target`` is a file an export wrote (a rerun recording, a TUM file with
    vsreplay's header): the only kind ``--force`` replaces."""
    try:
        with open(target, "rb") as f:
            head = f.read(len(HEADER))
    except OSError:
        return False
    return head.startswith(b"RRF2") if target.suffix == ".rrd" else head == HEADER.encode()


def plan_exports(paths, out_dir, replace=False):
    """``[(kind, path, target)]`` of the export command, every input and target checked
    before anything is written: InputError for an input of no known kind, two inputs whose
    files would collide (naming both), an existing file without ``replace``, or one that
    is not an export's."""
    from vsreplay.outputs import check_destination

    out_dir = Path(out_dir)
    check_destination(out_dir, paths, "--out")
    if out_dir.exists() and not out_dir.is_dir():
        raise InputError(f"--out {out_dir}: is a file; expected a folder to write into")
    jobs, seen = [], {}
    for p in map(Path, paths):
        kind = _kind_of(p)
        if kind is None and (p / "manifest.json").is_file():
            from vsreplay.dataset.reader import read_manifest

            read_manifest(p)  # a dataset's manifest it cannot read: say what is wrong
        if kind is None:
            raise InputError(f"{p}: not a replay run folder, a servo run folder or a dataset")
        for ext in EXPORTS[kind]:
            target = out_dir / f"{export_name(kind, p)}{ext}"
            if target in seen:
                raise InputError(f"export: {seen[target]} and {p} would both be written to "
                                 f"{target}; export them into different --out folders")
            seen[target] = p
            if os.path.lexists(target):
                if not replace:
                    raise InputError(f"{target}: already exists; use --force to replace it")
                if not target.is_file() or not _ours(target):
                    raise InputError(f"{target}: exists and is not a recording or TUM file "
                                     f"an export wrote; refusing to replace it, even with "
                                     f"--force")
            jobs.append((kind, p, target))
    return jobs


def _validate_input(kind, path):
    """Validate what an export of ``path`` reads: a dataset (every file); a replay run
    folder (its tables) and its dataset; a servo run folder (its tables) and its rendered
    frames."""
    from vsreplay.dataset import open_dataset, validate_dataset

    if kind == "dataset":
        validate_dataset(open_dataset(path))
    elif kind == "replay":
        from vsreplay.replay.runfolder import read_run
        from vsreplay.reports.recording import run_dataset

        run, _ = read_run(path)
        validate_dataset(run_dataset(run, path))
    else:
        frames = Path(path) / "frames"
        read_servo_run(path)
        if (frames / "manifest.json").is_file():
            validate_dataset(open_dataset(frames))


def export_files(paths, out_dir, replace=False):
    """Write the rerun recordings and TUM trajectories of replay runs, servo runs and
    datasets into ``out_dir`` (each input read through its own validation first); yields
    ``(kind, path, target)`` as each file is written."""
    from vsreplay.reports import recording

    jobs = plan_exports(paths, out_dir, replace)
    for kind, p, _ in dict.fromkeys((k, q, None) for k, q, _ in jobs):
        _validate_input(kind, p)  # every input checked before the first file is written
    try:
        Path(out_dir).mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise InputError(f"--out {out_dir}: cannot create the folder: {e.strerror or e}") \
            from None
    for kind, p, target in jobs:
        if target.suffix == ".rrd" and kind == "replay":
            recording.record_replay_run(p, target, validate=False)
        elif target.suffix == ".rrd":
            frames = p / "frames" if (p / "frames" / "manifest.json").is_file() else None
            recording.record_servo_run(p, target, frames, validate=False)
        elif kind == "servo":
            servo_tum(p, target)
        else:
            dataset_tum(p, target)
        yield kind, p, target
