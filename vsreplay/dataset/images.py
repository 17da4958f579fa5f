"""Plain image folders (a real recording) read like a dataset, and corner files."""

import math
from pathlib import Path

import numpy as np

from vsreplay import limits
from vsreplay.dataset.reader import Frame, check_image_header, read_image, read_image_header
from vsreplay.errors import DatasetError, InputError
from vsreplay.fileio import numeric_lines

MIN_SIDE = 16  # px: a tracker's windows need at least this much image


class ImageFolder:
    """A plain folder of frames: ``frames/*.png`` or ``*.pgm`` (or those files at the top),
    sorted by name, with an optional corner file of one ``x1 y1 x2 y2 x3 y3 x4 y4`` line
    per frame (px, pixel-centre convention).

    Parameters
    ----------
    path : str or Path
    corners : str or Path, optional
        The corner file; by default ``corners.txt`` in the folder when it exists.
    fps : float
        Frame rate used for the frames' times.
    """

    def __init__(self, path, corners=None, fps=25.0):
        self.path = Path(path)
        if not self.path.is_dir():
            raise InputError(f"{self.path}: not a folder")
        root = self.path / "frames" if (self.path / "frames").is_dir() else self.path
        self.files = sorted([*root.glob("*.png"), *root.glob("*.pgm")])
        if not self.files:
            raise InputError(f"{root}: no *.png or *.pgm frames found")
        if len(self.files) > limits.READ_MAX_FRAMES:
            raise InputError(f"{root}: {len(self.files)} frames; the limit is "
                             f"{limits.READ_MAX_FRAMES}")
        self.fps = float(fps)
        if not (math.isfinite(self.fps) and self.fps > 0):
            raise InputError(f"--fps {fps}: expected a finite frame rate > 0 (frames/s)")
        self.size = self._check_sizes()
        if corners is None and (self.path / "corners.txt").is_file():
            corners = self.path / "corners.txt"
        self.corners_path = None if corners is None else Path(corners)
        self.corners = None if corners is None else read_corner_file(corners, len(self.files))

    def _check_sizes(self):
        """(width, height) shared by every frame, from the headers (nothing decoded);
        InputError naming the first frame that differs or is smaller than 16 px."""
        first = None
        for i, f in enumerate(self.files):
            where = f"{f} (frame {i})"
            try:
                h = read_image_header(f, where)
                check_image_header(h, None, where)
            except DatasetError as e:
                raise InputError(str(e)) from None
            if h.channels not in (1, 3) or h.bit_depth != 8:
                raise InputError(f"{where}: expected an 8-bit gray or RGB frame, found "
                                 f"{h.describe()}")
            if h.width < MIN_SIDE or h.height < MIN_SIDE:
                raise InputError(f"{f} (frame {i}): expected frames of at least {MIN_SIDE}x"
                                 f"{MIN_SIDE} px, found {h.width}x{h.height}")
            if first is None:
                first = (h.width, h.height, h.channels)
            elif (h.width, h.height, h.channels) != first:
                raise InputError(f"{f} (frame {i}): expected {first[0]}x{first[1]} with "
                                 f"{first[2]} channel(s) like frame 0, found {h.width}x"
                                 f"{h.height} with {h.channels}")
        return first[:2]

    def __len__(self):
        return len(self.files)

    def frames(self, start=0, stop=None):
        """Iterate over frames (one image in memory at a time); yields :class:`Frame`."""
        stop = len(self.files) if stop is None else min(stop, len(self.files))
        for i in range(start, stop):
            try:
                img = read_image(self.files[i])
            except DatasetError as e:
                raise InputError(f"{e} (frame {i})") from None
            truth = {}
            if self.corners is not None:
                for k in range(4):
                    truth[f"corner{k}_u"] = float(self.corners[i, k, 0])
                    truth[f"corner{k}_v"] = float(self.corners[i, k, 1])
            yield Frame(i, i / self.fps, img, None, truth, None, None)


def read_corner_file(path, n_frames=None):
    """Read a corner file: one line ``x1 y1 x2 y2 x3 y3 x4 y4`` (px) per frame.

    Returns
    -------
    corners : ndarray, shape (T, 4, 2), float64, px

    Raises
    ------
    InputError
        Naming the file and line, or a count that differs from ``n_frames``.
    """
    path = Path(path)
    rows = [v for _, v in numeric_lines(path, "corner file", 8, "x1 y1 x2 y2 x3 y3 x4 y4")]
    if n_frames is not None and len(rows) != n_frames:
        raise InputError(f"{path}: {len(rows)} corner lines for {n_frames} frames; expected "
                         f"one line per frame")
    return np.asarray(rows, dtype=np.float64).reshape(-1, 4, 2)
