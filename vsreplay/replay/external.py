"""Results of an external tracker (any language), imported from a per-frame file and
scored like the built-in trackers.

Accepted files, one record per frame of the dataset, frame 0 (the initialisation
frame) included:

- ``*.txt`` / ``*.csv`` with 8 numbers a line: the target's four corners
  ``x1 y1 x2 y2 x3 y3 x4 y4`` (px), in the order of the dataset's corners;
- ``*.txt`` / ``*.csv`` with 9 numbers a line: a homography ``h00 ... h22``
  (row-major) from frame 0 to that frame, px;
- ``*.npy``: an array (T, N, 2) of tracked contour samples (px), sample ``i``
  matching sample ``i`` of the dataset's contour;
- a VOT toolkit results file (:mod:`vsreplay.replay.vot`): one region a line,
  ``x,y,w,h`` or ``x1,y1,...,xn,yn`` in the toolkit's pixel convention, or a special
  code (1 initialisation, 2 failure, 0 skipped).

A line or record of NaN means "no estimate" (scored as a failure). There is no
re-initialisation: an external run is scored as it was made (a VOT file's
re-initialisations are its own: the frames it marks 0 are skipped, those it marks 1 are
initialisations, neither scored).
"""

from pathlib import Path

import numpy as np

from vsreplay.errors import InputError
from vsreplay.fileio import numeric_lines, read_bounded, sha256_file
from vsreplay.geometry.homography import apply_homography
from vsreplay.replay.api import LOST, TRACKING, TrackStep

#: ``--results-format`` values (``auto``: by the file, see :func:`detect_format`).
FORMATS = ("auto", "corners", "homography", "contours", "vot")


def detect_format(path):
    """The format of a results file: ``contours`` for ``.npy``; for text, ``vot`` when a
    record is a single number (a special code) or a region other than 8 or 9 numbers,
    ``corners`` for 8 numbers a line, ``homography`` for 9."""
    path = Path(path)
    if path.suffix == ".npy":
        return "contours"
    from vsreplay.dataset import vot

    counts = set()
    for line in _text_lines(path):
        body = line.split("#", 1)[0].strip()
        if body:
            counts.add(len(body.replace(",", " ").split()))
    if not counts:
        raise InputError(f"{path}: no records; expected one per frame, frame 0 included")
    if counts <= {8} or counts <= {9}:
        return "corners" if counts == {8} else "homography"
    if all(vot.region_count_ok(n) for n in counts):
        return "vot"
    raise InputError(f"{path}: expected 8 numbers a line (corners x1 y1 ... x4 y4), 9 "
                     f"(homography h00 ... h22) or VOT regions, found records of "
                     f"{sorted(counts)} numbers")


def _text_lines(path):
    try:
        return read_bounded(path, "tracker results").decode("utf-8").splitlines()
    except UnicodeDecodeError:
        raise InputError(f"{path}: cannot read tracker results: not UTF-8 text") from None


def _npy_contours(path, n_frames, n_samples):
    from vsreplay.dataset.reader import npy_header

    shape, dtype = npy_header(path, "tracked contours")
    if dtype.kind != "f":
        raise InputError(f"{path}: expected a float array (T, N, 2) of contours, found "
                         f"dtype {dtype}")
    if len(shape) != 3 or shape[2] != 2:
        raise InputError(f"{path}: expected an array (T, N, 2) of contours, found shape "
                         f"{shape}")
    if shape[:2] != (n_frames, n_samples):
        raise InputError(f"{path}: shape {shape}: expected ({n_frames}, {n_samples}, 2), one "
                         f"contour of the dataset's {n_samples} samples per frame, frame 0 "
                         f"included")
    try:
        return np.load(path, allow_pickle=False).astype(np.float64)
    except (OSError, ValueError) as e:
        raise InputError(f"{path}: cannot read tracked contours: {e}") from None


class ExternalResults:
    """A :class:`~vsreplay.replay.api.Tracker` that plays back a results file.

    Parameters
    ----------
    path : str or Path
    n_frames : int
        Frames of the dataset; the file must have as many records.
    n_samples : int
        Contour samples of the dataset (a contour file must have as many).
    corners0 : ndarray (4, 2) or None
        The dataset's true corners in frame 0 (needed for a corner file).
    name : str
    fmt : str
        One of :data:`FORMATS`.
    """

    def __init__(self, path, n_frames, n_samples, corners0=None, name="external",
                 fmt="auto"):
        from vsreplay.geometry.homography import homography_from_points

        self.name = name
        path = Path(path)
        if fmt not in FORMATS:
            raise InputError(f"--results-format {fmt!r}: expected one of {', '.join(FORMATS)}")
        self.format = detect_format(path) if fmt == "auto" else fmt
        self.H = self.contours = self.codes = None
        if self.format == "contours":
            self.contours = _npy_contours(path, n_frames, n_samples)
        elif self.format == "vot":
            from vsreplay.dataset import vot

            self.codes, self.contours, self.H = vot.read_results(path, n_frames, n_samples,
                                                                 corners0)
        else:
            n = 8 if self.format == "corners" else 9
            hint = "x1 y1 x2 y2 x3 y3 x4 y4" if n == 8 else "h00 h01 ... h22"
            rows = np.array([v for _, v in numeric_lines(path, "tracker results", n, hint,
                                                         allow_nan=True)]).reshape(-1, n)
            if len(rows) != n_frames:
                raise InputError(f"{path}: {len(rows)} records for {n_frames} frames; "
                                 f"expected one per frame, frame 0 included")
            if n == 9:
                self.H = rows.reshape(-1, 3, 3)
            else:
                if corners0 is None:
                    raise InputError(f"{path}: a corner file needs a dataset with corners "
                                     f"(a quadrilateral target)")
                self.H = np.array([homography_from_points(corners0, c)
                                   if np.all(np.isfinite(c)) else np.full((3, 3), np.nan)
                                   for c in rows.reshape(-1, 4, 2)])
        self.k = 0

    def init(self, image, contour_px):
        self.contour0 = np.asarray(contour_px, dtype=np.float64)

    def track(self, image):
        self.k += 1
        code = None if self.codes is None else self.codes[self.k]
        if code is not None:  # a VOT file's initialisation, skip or failure
            return TrackStep(None, None, code)
        by_contour = self.contours is not None and (
            self.H is None or not np.all(np.isfinite(self.H[self.k])))
        if by_contour:
            c = self.contours[self.k]
            ok = np.all(np.isfinite(c))
            return TrackStep(c if ok else None, None, TRACKING if ok else LOST)
        H = self.H[self.k]
        if not np.all(np.isfinite(H)) or abs(H[2, 2]) < 1e-12:
            return TrackStep(None, None, LOST)
        H = H / H[2, 2]
        return TrackStep(apply_homography(H, self.contour0), H, TRACKING)


def results_entry(path, ds, name, fmt="auto"):
    """The registry entry that plays back results file ``path`` on dataset ``ds`` (read
    and checked now: a bad file fails before any work). Untimed: its step times are not
    the tracker's."""
    from vsreplay.replay.evaluation import true_corners
    from vsreplay.replay.registry import Capabilities, TrackerEntry

    corners0 = true_corners(ds.truth().iloc[0].to_dict())
    results = ExternalResults(path, ds.n_frames, ds.n_samples, corners0, name, fmt)

    def replay():
        results.k = 0
        return results

    config = {"results_file": str(Path(path).resolve()), "sha256": sha256_file(path),
              "format": results.format}
    return TrackerEntry(name, replay, f"results file {Path(path).name}",
                        Capabilities(homography=results.H is not None, timed=False),
                        origin=f"results file {Path(path).resolve()}", config=config)
