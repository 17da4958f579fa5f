"""Reading a dataset: the manifest, the truth table, contours and frames, streamed.

Everything read is checked where it is read: the manifest's structure (every field
the package uses, its type and its limits, :mod:`vsreplay.dataset.format`) when the
dataset is opened; a ``.npy`` array's header (dtype, shape, order, size; never
unpickled) before it is memory-mapped; an image's header (size, bit depth, colour
type) before it is decoded; the truth table's row count and column types when it is
read. A file name taken from the manifest must stay inside the dataset folder. The
meaning of the data (the truth agreeing with itself) is checked by
:func:`vsreplay.dataset.validate_dataset`.

The manifest is read by :mod:`~vsreplay.dataset.manifest`, ``.npy`` arrays by
:mod:`~vsreplay.dataset.npy` and image files by :mod:`~vsreplay.dataset.imagefile`;
this module opens a dataset and streams it.
"""

import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vsreplay.dataset.format import CONTOUR_DTYPES, frame_name
from vsreplay.dataset.imagefile import (
    PNG_SIGNATURE,
    ImageHeader,
    check_image_header,
    max_png_bytes,
    read_image,
    read_image_header,
)
from vsreplay.dataset.manifest import (
    check_relative,
    read_manifest,
    resolves_inside,
    truth_columns,
)
from vsreplay.dataset.npy import npy_header, open_npy, release_pages
from vsreplay.errors import DatasetError
from vsreplay.geometry.camera import PinholeCamera, StereoRig

__all__ = [
    "PNG_SIGNATURE",
    "Dataset",
    "Frame",
    "ImageHeader",
    "check_image_header",
    "check_relative",
    "dataset_summary",
    "max_png_bytes",
    "npy_header",
    "open_dataset",
    "open_npy",
    "read_image",
    "read_image_header",
    "read_manifest",
    "release_pages",
    "resolves_inside",
    "truth_columns",
]


@dataclass
class Frame:
    """One frame of a dataset or image folder.

    Attributes
    ----------
    index : int
    time_s : float
    image : ndarray, (H, W, 3) RGB or (H, W) gray, uint8
    image_right : ndarray or None
        The right image of a stereo pair.
    truth : dict
        The frame's truth row (empty where none is known).
    contour_uv : ndarray, shape (N, 2), float64, px, or None
    contour_flags : ndarray, shape (N,), uint8, or None
    """

    index: int
    time_s: float
    image: np.ndarray
    image_right: np.ndarray | None
    truth: dict
    contour_uv: np.ndarray | None
    contour_flags: np.ndarray | None


# ------------------------------------------------------------------------------ dataset


class Dataset:
    """A dataset folder opened for reading (frames stream from disk).

    Parameters
    ----------
    path : str or Path

    Raises
    ------
    DatasetError
        If the manifest is missing, of an unknown format version or malformed.
    """

    def __init__(self, path):
        self.path = Path(path)
        self.manifest = read_manifest(self.path)
        cam = self.manifest["camera"]
        try:
            self.camera = PinholeCamera.from_K(cam["K"], cam["width"], cam["height"])
            st = self.manifest["stereo"]
            self.stereo = None if st is None else StereoRig(self.camera, st["baseline_m"])
        except (KeyError, TypeError, ValueError) as e:
            raise DatasetError(f"{self.path / 'manifest.json'}: field 'camera' or 'stereo': "
                               f"{e}") from None
        self.color = cam["color"]
        self._truth = None

    @property
    def n_frames(self):
        return int(self.manifest["frames"])

    @property
    def n_samples(self):
        """Contour samples N per frame."""
        return int(self.manifest["target"]["contour_samples"])

    @property
    def fps(self):
        return float(self.manifest["fps"])

    @property
    def image_spec(self):
        """What every frame and the reference view must be: ``(width, height, color)``."""
        return (self.camera.width, self.camera.height, self.color)

    def __len__(self):
        return self.n_frames

    def file(self, rel):
        """``path / rel``, refused (DatasetError) if it resolves outside the dataset."""
        if not resolves_inside(self.path, rel):
            raise DatasetError(f"{self.path / rel}: resolves to "
                               f"{os.path.realpath(self.path / rel)}, outside the dataset "
                               f"folder {self.path}")
        return self.path / rel

    def frame_path(self, index, right=False):
        sub = ("frames/right" if right else "frames/left") if self.stereo else "frames"
        return self.path / sub / frame_name(index)

    def truth(self):
        """The truth table as a pandas DataFrame (one row per frame).

        Its row count and the type of every column the manifest calls for are checked
        (see :func:`truth_columns`); the values by ``validate_dataset``.
        """
        if self._truth is None:
            import pyarrow.parquet as pq

            path = self.file("truth.parquet")
            try:
                pf = pq.ParquetFile(path)
                rows, schema = pf.metadata.num_rows, pf.schema_arrow
            except Exception as e:  # pyarrow raises many types for a damaged file
                raise DatasetError(f"{path}: cannot read: {e}") from None
            if rows != self.n_frames:
                raise DatasetError(f"{path}: {rows} rows, expected {self.n_frames} (one per "
                                   f"frame)")
            _check_truth_schema(path, schema, truth_columns(self.manifest),
                                self.manifest["target"]["kind"])
            try:
                self._truth = pf.read().to_pandas()
            except Exception as e:
                raise DatasetError(f"{path}: cannot read: {e}") from None
        return self._truth

    def npy(self, rel, shape):
        """A memory-mapped contour array (see :func:`open_npy`; dtype from the format)."""
        return open_npy(self.file(rel), CONTOUR_DTYPES[rel], shape)

    def contours(self):
        """Memory-mapped contour arrays ``(uv (T, N, 2) px, flags (T, N) uint8)``."""
        T, N = self.n_frames, self.n_samples
        return (self.npy("contours/uv.npy", (T, N, 2)),
                self.npy("contours/flags.npy", (T, N)))

    def contour_obj(self):
        """Contour samples in the object frame, shape (N, 3), m."""
        return np.array(self.npy("contours/samples_obj.npy", (self.n_samples, 3)))

    def reference_image(self):
        """The desired (reference) view, uint8 RGB (H, W, 3) or gray (H, W)."""
        return read_image(self.file(self.manifest["reference"]["image"]), self.image_spec)

    def reference_contour(self):
        """The contour samples in the reference view, shape (N, 2), px."""
        return np.array(self.npy("contours/reference_uv.npy", (self.n_samples, 2)))

    def frames(self, start=0, stop=None):
        """Iterate over frames, reading one image at a time (memory flat in T).

        Yields
        ------
        Frame
        """
        stop = self.n_frames if stop is None else min(stop, self.n_frames)
        table = self.truth()
        uv, flags = self.contours()
        for i in range(start, stop):
            if i % 32 == 31:
                release_pages(uv, flags)
            right = self._frame_image(i, True) if self.stereo else None
            row = table.iloc[i].to_dict()
            yield Frame(i, float(row["t_s"]), self._frame_image(i), right, row,
                        np.array(uv[i]), np.array(flags[i]))

    def _frame_image(self, i, right=False):
        path = self.frame_path(i, right)
        return read_image(self.file(path.relative_to(self.path).as_posix()), self.image_spec,
                          where=f"{path} (frame {i})")


_ARROW_TYPES = {"int64": "int64", "float64": "double", "bool": "bool"}


def _check_truth_schema(path, schema, expected, kind):
    names = set(schema.names)
    missing = [c for c in expected if c not in names]
    if missing:
        raise DatasetError(f"{path}: missing columns {missing} (expected for a {kind} "
                           f"target)")
    for c, dtype in expected.items():
        found = str(schema.field(c).type)
        if found != _ARROW_TYPES[dtype]:
            raise DatasetError(f"{path}: column '{c}': expected {_ARROW_TYPES[dtype]} "
                               f"({dtype}), found {found}")
    for c in schema.names:
        found = str(schema.field(c).type)
        if c not in expected and found not in _ARROW_TYPES.values():
            raise DatasetError(f"{path}: column '{c}': expected double, bool or int64, "
                               f"found {found}")


def open_dataset(path):
    """Open a dataset folder for reading (checks the manifest, not the hashes: see
    :func:`vsreplay.dataset.validate_dataset`)."""
    return Dataset(path)


def dataset_summary(ds):
    """Key figures of a dataset, for ``synth info`` and the end of ``synth generate``.

    Returns
    -------
    dict
        Scenario, frames, fps, image size, seed, target kind, disk size (bytes)
        and, from the truth, the largest occluded and smallest in-view fractions.
    """
    m = ds.manifest
    table = ds.truth()
    out = {
        "path": str(ds.path), "scenario": m["scenario"], "frames": m["frames"],
        "fps": m["fps"], "size": f"{m['camera']['width']}x{m['camera']['height']}",
        "color": m["camera"]["color"], "stereo": m["stereo"] is not None, "seed": m["seed"],
        "target": m["target"]["kind"], "duration_s": m["frames"] / m["fps"],
        "bytes": sum(int(f["bytes"]) for f in m["files"].values()),
    }
    if m["target"]["planar"]:
        out["max_occluded_fraction"] = float(table["occluded_fraction"].max())
        out["min_inview_fraction"] = float(table["inview_fraction"].min())
        out["frames_occluded_half"] = int(table["flag_occluded_half"].sum())
        out["frames_out_of_view_half"] = int(table["flag_out_of_view_half"].sum())
    return out
