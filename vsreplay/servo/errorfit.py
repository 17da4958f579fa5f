"""Fitting an :class:`ErrorModel`: to per-frame contour errors, or to a replay run folder."""

from pathlib import Path

import numpy as np

from vsreplay.errors import DatasetError, InputError
from vsreplay.servo.errorbasis import project_frame
from vsreplay.servo.errorparams import ErrorModel

PHI_MAX = 0.999
"""Largest lag-1 autocorrelation kept: the AR(1) must be stationary (``|phi| < 1``)."""

MIN_TRACKED_FRAMES = 10
"""Fewest tracked frames (neither initialisation nor lost) a fit needs."""

MIN_PAIRS = 8
"""Fewest pairs of consecutive tracked frames (within one stretch) a fit needs."""


# --------------------------------------------------------------------------- fitting


def _frame_states(lost, init):
    """Per frame: tracked (bool), and paired (bool: tracked with a tracked predecessor)."""
    tracked = ~lost & ~init
    paired = np.zeros_like(tracked)
    paired[1:] = tracked[1:] & tracked[:-1]
    return tracked, paired


def _markov(lost):
    """``(p_lose, p_recover, spells)`` of a lost/tracked sequence by transition counts."""
    a, b = lost[:-1], lost[1:]
    n_t, n_l = int((~a).sum()), int(a.sum())
    to_lost, to_tracked = int((~a & b).sum()), int((a & ~b).sum())
    p_lose = to_lost / n_t if n_t else 0.0
    p_recover = to_tracked / n_l if n_l else 1.0
    spells = int(lost[0]) + to_lost
    return p_lose, p_recover, spells


def _dynamics(X, paired_prev, noise_var):
    """``(mu, P, phi, Q)`` of the states ``X`` (n, k) of the tracked frames in order.

    ``paired_prev[i]``: state ``i`` follows state ``i - 1`` within a stretch;
    ``noise_var`` (n, k): the variance the white residual adds to each projected state
    (``sigma^2 diag((B^T B)^-1)``), white in time: it is taken off the variances (it would
    inflate ``P`` and pull ``phi`` towards 0), not off the lag-1 products.
    """
    mu = X.mean(axis=0)
    D = X - mu
    P = D.T @ D / len(X)
    P = _psd(P - np.diag(noise_var.mean(axis=0)))
    pair = paired_prev[1:]
    cur, prev = D[1:][pair], D[:-1][pair]
    num = np.sum(cur * prev, axis=0)
    den2 = (np.sum(cur**2, axis=0) - noise_var[1:][pair].sum(axis=0)) \
        * (np.sum(prev**2, axis=0) - noise_var[:-1][pair].sum(axis=0))
    phi = np.divide(num, np.sqrt(np.maximum(den2, 0.0)), out=np.zeros_like(num),
                    where=den2 > 0)
    phi = np.clip(phi, -PHI_MAX, PHI_MAX)
    Q = P - phi[:, None] * P * phi[None, :]
    return mu, P, phi, _psd(Q)


def _psd(C):
    """The symmetric matrix ``C`` with its negative eigenvalues set to 0."""
    C = 0.5 * (C + C.T)
    w, V = np.linalg.eigh(C)
    if w.min(initial=0.0) >= 0:
        return C
    C = (V * np.maximum(w, 0.0)) @ V.T
    return 0.5 * (C + C.T)


def _fit(frames, lost, init, basis, where, **meta):
    """Fit from ``frames``: an iterable of ``(true_px (N, 2), error_px (N, 2))`` for the
    tracked frames only (in order); ``lost``, ``init`` (T,) bool over all frames."""
    lost, init = np.asarray(lost, dtype=bool), np.asarray(init, dtype=bool) & ~np.asarray(
        lost, dtype=bool)
    tracked, paired = _frame_states(lost, init)
    n_tracked, n_pairs = int(tracked.sum()), int(paired.sum())
    for n, need, what in ((n_tracked, MIN_TRACKED_FRAMES, "tracked frames (neither an "
                           "initialisation nor lost)"),
                          (n_pairs, MIN_PAIRS, "pairs of consecutive tracked frames")):
        if n < need:
            raise InputError(f"{where}: {n} {what}; fitting an error model needs at least "
                             f"{need}")
    X, gains, res, dof, energy, radii = [], [], 0.0, 0, 0.0, []
    for true_px, error_px in frames:
        x, r, d, e, rad, gain = project_frame(true_px, error_px, basis)
        X.append(x)
        gains.append(gain)
        res, dof, energy = res + r, dof + d, energy + e
        radii.append(rad)
    X = np.array(X)
    if len(X) != n_tracked:
        raise ValueError(f"{len(X)} projected frames for {n_tracked} tracked ones")
    sigma = float(np.sqrt(res / dof)) if dof else 0.0
    mu, P, phi, Q = _dynamics(X, paired[tracked], sigma**2 * np.array(gains))
    p_lose, p_recover, spells = _markov(lost)
    counts = {"frames": len(lost), "tracked_frames": n_tracked, "pairs": n_pairs,
              "init_frames": int(init.sum()), "lost_frames": int(lost.sum()),
              "lost_spells": spells}
    return ErrorModel(basis, mu, phi, Q, P, sigma,
                      p_lose, p_recover, radius_px=float(np.mean(radii)),
                      explained_fraction=1.0 - res / energy if energy > 0 else 1.0,
                      counts=counts, **meta)


def fit_from_errors(true_contours, errors, lost, init=None, *, basis="projective",
                    where="errors", **meta):
    """Fit an :class:`ErrorModel` to per-frame contour errors (the pure fitting function).

    Parameters
    ----------
    true_contours : ndarray, shape (T, N, 2), px
        The true contour samples of each frame.
    errors : ndarray, shape (T, N, 2), px
        Tracked minus true contour per sample and frame (read on tracked frames only; NaN
        elsewhere is fine).
    lost : array_like of bool, shape (T,)
        Frames without a measurement (failed, lost or skipped).
    init : array_like of bool, shape (T,), optional
        Frames where the tracker was (re)initialised on the true contour: left out of the
        error series, they start a new stretch. None: none.
    basis : {"projective", "affine"}
    where : str
        Names the data in error messages.
    **meta
        ``reinit``, ``target_kind``, ``source``, ``tracker``, ``dataset``, ``scenario``:
        stored in the model.

    Returns
    -------
    ErrorModel

    Raises
    ------
    InputError
        Fewer than :data:`MIN_TRACKED_FRAMES` tracked frames or :data:`MIN_PAIRS` pairs.
    """
    lost = np.asarray(lost, dtype=bool)
    init = np.zeros_like(lost) if init is None else np.asarray(init, dtype=bool)
    if lost.shape != (len(true_contours),) or init.shape != lost.shape \
            or np.shape(errors) != np.shape(true_contours):
        raise ValueError(f"expected true_contours and errors of one shape (T, N, 2) and "
                         f"lost, init (T,); found {np.shape(true_contours)}, "
                         f"{np.shape(errors)}, {lost.shape}, {init.shape}")
    tracked, _ = _frame_states(lost, init & ~lost)
    frames = ((true_contours[k], errors[k]) for k in np.flatnonzero(tracked))
    return _fit(frames, lost, init, basis, where, **meta)


# --------------------------------------------------------------------------- run folders


def _read_run_folder(run_dir):
    from vsreplay.replay.runfolder import is_run_folder, read_run

    if not is_run_folder(run_dir):
        raise InputError(f"{run_dir}: not a vsreplay replay run folder (run.json with a "
                         f"metric_spec_version, beside frames.parquet)")
    run, df = read_run(run_dir)
    for col in ("event", "status", "failure"):
        if col not in df:
            raise InputError(f"{Path(run_dir) / 'frames.parquet'}: column '{col}' missing")
    return run, df


def _open_run_dataset(run_dir, run):
    from vsreplay.dataset import open_dataset
    from vsreplay.fileio import sha256_file

    d = run.get("dataset") if isinstance(run.get("dataset"), dict) else {}
    if d.get("kind") == "image folder":
        raise InputError(f"replay run {run_dir}: scored on an image folder without truth "
                         f"({d.get('path')}); an error model needs a dataset's true contours")
    path = d.get("path")
    if not isinstance(path, str) or not (Path(path) / "manifest.json").is_file():
        raise InputError(f"replay run {run_dir}: its dataset {path} is missing (run.json "
                         f"field 'dataset.path')")
    try:
        ds = open_dataset(path)
    except DatasetError as e:
        raise InputError(f"replay run {run_dir}: its dataset cannot be read: {e}") from None
    want = d.get("manifest_sha256")
    if want is not None and sha256_file(Path(path) / "manifest.json") != want:
        raise InputError(f"replay run {run_dir}: its dataset {path} changed since the run "
                         f"(the sha256 of manifest.json differs from run.json's "
                         f"'dataset.manifest_sha256'): score it again")
    if not ds.manifest["target"]["planar"]:
        raise InputError(f"replay run {run_dir}: the dataset's target "
                         f"'{ds.manifest['target']['kind']}' has no contour")
    from vsreplay.dataset import validate_dataset

    try:
        validate_dataset(ds)  # its truth is what the errors are measured against
    except DatasetError as e:
        raise InputError(f"replay run {run_dir}: its dataset does not validate: {e}") \
            from None
    return ds


def run_frame_masks(df):
    """``(lost, init)`` (T,) bool of a run's frame table (see :class:`ErrorModel`, 1.)."""
    event = df["event"].to_numpy()
    lost = df["failure"].to_numpy(dtype=bool) | (df["status"].to_numpy() == "lost") \
        | (event == "skip")
    return lost, (event == "init") & ~lost


def fit_error_model(run_dir, basis="projective"):
    """Fit the :class:`ErrorModel` of a replay run folder against its dataset's truth.

    Parameters
    ----------
    run_dir : str or Path
        A replay run folder (``run.json``, ``frames.parquet``, ``contours.npy``).
    basis : {"projective", "affine"}

    Returns
    -------
    ErrorModel

    Raises
    ------
    InputError
        Naming the folder: not a replay run folder, a run without truth (an image folder),
        its dataset missing, changed since the run or without a contour, contours of
        another shape, or too few tracked frames to fit.
    """
    from vsreplay.dataset.reader import open_npy, release_pages

    run_dir = Path(run_dir)
    run, df = _read_run_folder(run_dir)
    ds = _open_run_dataset(run_dir, run)
    T, N = ds.n_frames, ds.n_samples
    if len(df) != T:
        raise InputError(f"{run_dir / 'frames.parquet'}: {len(df)} rows for the dataset's "
                         f"{T} frames")
    try:
        tracked_px = open_npy(run_dir / "contours.npy", "<f8", (T, N, 2))
    except DatasetError as e:
        raise InputError(f"replay run {run_dir}: {e}") from None
    uv, _ = ds.contours()
    lost, init = run_frame_masks(df)
    tracked, _ = _frame_states(lost, init)

    reach = 10.0 * float(np.hypot(ds.camera.width, ds.camera.height))  # px

    def frames():
        for i, k in enumerate(np.flatnonzero(tracked)):
            if i % 32 == 31:
                release_pages(uv, tracked_px)
            true_px, seen = np.array(uv[k]), np.array(tracked_px[k])
            if not np.all(np.abs(seen) <= reach):  # NaN, inf or absurd: not what was scored
                raise InputError(f"replay run {run_dir}: contours.npy: frame {k} is tracked "
                                 f"(frames.parquet) but its contour is not finite or lies "
                                 f"more than {reach:.0f} px from the image")
            yield true_px, seen - true_px

    reinit = not str(run.get("protocol", {}).get("reinit", "")).startswith("none")
    return _fit(frames(), lost, init, basis, f"replay run {run_dir}", reinit=reinit,
                target_kind=ds.manifest["target"]["kind"], source=str(run_dir.resolve()),
                tracker=str(run["tracker"]["name"]), dataset=str(ds.path.resolve()),
                scenario=str(ds.manifest["scenario"]))
