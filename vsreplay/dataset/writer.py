"""Writing a dataset: PNG encoding and the atomic, locked dataset writer."""

import json
from pathlib import Path

import cv2
import numpy as np

from vsreplay.dataset.format import frame_name
from vsreplay.errors import DatasetError, InputError
from vsreplay.fileio import folder_kind, sha256_bytes, sha256_file
from vsreplay.outputs import MARKER, AtomicDir, check_destination

_PNG_STRATEGIES = {"default": cv2.IMWRITE_PNG_STRATEGY_DEFAULT,
                   "huffman": cv2.IMWRITE_PNG_STRATEGY_HUFFMAN_ONLY,
                   "rle": cv2.IMWRITE_PNG_STRATEGY_RLE}


def encode_png(image, compression=1, strategy="huffman"):
    """PNG bytes of an RGB (H, W, 3) or gray (H, W) uint8 image.

    ``strategy`` is zlib's: ``"huffman"`` (no string matching, PNG's "sub"
    row filter) is both faster and smaller than the default on rendered frames
    with sensor noise (both measured on rendered 640x480 frames when it was chosen).
    """
    if image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise ValueError(f"image: expected uint8 (H, W) or (H, W, 3), got {image.dtype} "
                         f"{image.shape}")
    bgr = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_RGB2BGR)
    params = [cv2.IMWRITE_PNG_COMPRESSION, int(compression),
              cv2.IMWRITE_PNG_STRATEGY, _PNG_STRATEGIES[strategy]]
    if strategy == "huffman":
        params += [cv2.IMWRITE_PNG_FILTER, cv2.IMWRITE_PNG_FILTER_SUB]
    ok, buf = cv2.imencode(".png", bgr, params)
    if not ok:
        raise RuntimeError("PNG encoding failed")
    return buf.tobytes()


def is_dataset(path):
    """Whether ``path`` is a complete vsreplay dataset folder (a manifest of this format,
    written last: :func:`vsreplay.fileio.folder_kind`)."""
    return folder_kind(path) == "dataset"


def check_dataset_destination(out_dir, force=False, inputs=()):
    """Raise now (before any rendering) if a dataset could not be written to ``out_dir``:
    see :func:`vsreplay.outputs.check_destination`; an existing folder without ``force``,
    or one that is not a vsreplay dataset."""
    check_destination(out_dir, inputs, "dataset folder")
    if Path(out_dir).exists() or Path(out_dir).is_symlink():
        if not force:
            raise InputError(f"dataset folder {out_dir}: already exists; choose another "
                             f"--out or use --force to replace it")
        if not is_dataset(out_dir):
            raise DatasetError(f"{out_dir}: exists and is not a vsreplay dataset; refusing "
                               f"to replace it, even with --force")


class DatasetWriter:
    """Writes one dataset into a hidden sibling folder and renames it when complete.

    Parameters
    ----------
    out_dir : Path
        Final folder; must not exist unless ``force``.
    n_frames, n_samples : int
        Frame count T and contour sample count N.
    stereo : bool
    force : bool
        Replace an existing dataset (only once the new one is complete, and only if it
        is a vsreplay dataset).
    inputs : iterable of Path
        Files the generation reads (spec, TUM file): never written or replaced.
    png_compression : int
        zlib level 0-9 of the PNG files.
    png_strategy : {"huffman", "default", "rle"}
        zlib strategy of the PNG files (see :func:`encode_png`).

    Notes
    -----
    :meth:`write_frame` may be called from several threads for different
    frames. Use as a context manager: the destination is locked from entry to
    exit (see :mod:`vsreplay.outputs`), and leaving it without :meth:`finish`
    deletes the partial folder.
    """

    def __init__(self, out_dir, n_frames, n_samples, *, stereo=False, force=False,
                 png_compression=1, png_strategy="huffman", masks=False, inputs=()):
        self.out_dir = Path(out_dir)
        self.force = force
        self.n_frames, self.n_samples = n_frames, n_samples
        self.stereo, self.masks = stereo, masks
        self.compression = png_compression
        self.strategy = png_strategy
        self._inputs = list(inputs)
        self._hashes = {}

    def _replaceable(self, path):
        if not self.force:
            return False
        if not is_dataset(path):
            raise DatasetError(f"{path}: exists and is not a vsreplay dataset; refusing to "
                               f"replace it, even with --force")
        return True

    def __enter__(self):
        self._out = AtomicDir(self.out_dir, inputs=self._inputs, replace=self._replaceable,
                              what="dataset folder",
                              exists_hint="choose another --out or use --force to replace it")
        self._out.__enter__()
        try:
            self._create_layout()
        except BaseException as e:
            self._release()
            self._out.__exit__(type(e), e, None)
            raise
        return self

    def _create_layout(self):
        n_frames, n_samples = self.n_frames, self.n_samples
        self.tmp = self._out.tmp
        self._rows = [None] * n_frames
        for sub in self._frame_dirs():
            (self.tmp / sub).mkdir(parents=True)
        if self.masks:
            (self.tmp / "masks").mkdir()
        (self.tmp / "contours").mkdir()
        self._uv = np.lib.format.open_memmap(self.tmp / "contours/uv.npy", "w+", np.float64,
                                             (n_frames, n_samples, 2))
        self._flags = np.lib.format.open_memmap(self.tmp / "contours/flags.npy", "w+",
                                                np.uint8, (n_frames, n_samples))

    def _frame_dirs(self):
        return ["frames/left", "frames/right"] if self.stereo else ["frames"]

    def _put(self, rel, data):
        (self.tmp / rel).write_bytes(data)
        self._hashes[rel] = {"sha256": sha256_bytes(data), "bytes": len(data)}

    def write_image(self, rel, image):
        """Encode and write one PNG at ``rel`` (relative path)."""
        self._put(rel, encode_png(image, self.compression, self.strategy))

    def write_frame(self, index, images, truth, mask=None):
        """Write frame ``index``: its images (one, or left and right), truth and mask
        (``truth`` None: given later, by :meth:`write_truth`, before :meth:`finish`)."""
        for sub, img in zip(self._frame_dirs(), images, strict=True):
            self.write_image(f"{sub}/{frame_name(index)}", img)
        if self.masks and mask is not None:
            self.write_image(f"masks/{frame_name(index)}", mask)
        if truth is not None:
            self.write_truth(index, truth)

    def write_truth(self, index, truth):
        """Keep the truth of frame ``index`` (a :class:`~vsreplay.synth.truth.FrameTruth`:
        its contour (N, 2) px, flags (N,) and row) for the truth table and contour arrays."""
        self._uv[index] = truth.contour_uv
        self._flags[index] = truth.contour_flags
        self._rows[index] = truth.row

    def write_array(self, rel, array):
        """Write a small ``.npy`` array at ``rel``."""
        np.save(self.tmp / rel, np.ascontiguousarray(array), allow_pickle=False)

    def finish(self, manifest, n_frames=None):
        """Write the truth table and the manifest, then move the folder into place.

        Parameters
        ----------
        manifest : dict
            The manifest without its file list.
        n_frames : int, optional
            Frames actually written (0..n_frames-1), when fewer than the writer was opened
            for (a servo run that stopped before its step cap): the contour arrays are cut
            to that length.

        Returns
        -------
        Path
            The final dataset folder.
        """
        if n_frames is not None and n_frames < self.n_frames:
            self._truncate(n_frames)
        missing = [i for i, r in enumerate(self._rows) if r is None]
        if missing:
            raise RuntimeError(f"frames never written: {missing[:5]}")
        _write_truth(self.tmp / "truth.parquet", self._rows, manifest["truth"]["units"])
        for a in (self._uv, self._flags):
            if isinstance(a, np.memmap):
                a.flush()
        del self._uv, self._flags
        files = dict(self._hashes)
        for p in sorted(self.tmp.rglob("*")):
            rel = p.relative_to(self.tmp).as_posix()
            if p.is_file() and rel not in files and rel != MARKER:
                files[rel] = {"sha256": sha256_file(p), "bytes": p.stat().st_size}
        manifest = dict(manifest, files=dict(sorted(files.items())))
        text = json.dumps(manifest, indent=1, sort_keys=False, allow_nan=False) + "\n"
        (self.tmp / "manifest.json").write_text(text)
        return self._out.commit()

    def _truncate(self, n):
        uv, flags = np.array(self._uv[:n]), np.array(self._flags[:n])
        self._release()
        np.save(self.tmp / "contours/uv.npy", uv, allow_pickle=False)
        np.save(self.tmp / "contours/flags.npy", flags, allow_pickle=False)
        self._uv, self._flags = uv, flags
        self._rows, self.n_frames = self._rows[:n], n

    def _release(self):
        for name in ("_uv", "_flags"):
            if hasattr(self, name):
                delattr(self, name)

    def __exit__(self, exc_type, exc, tb):
        self._release()
        return self._out.__exit__(exc_type, exc, tb)


def _write_truth(path, rows, units):
    import pyarrow as pa
    import pyarrow.parquet as pq

    columns = list(rows[0].keys())
    arrays, fields = [], []
    for c in columns:
        values = [r[c] for r in rows]
        if c == "frame":
            arr = pa.array(values, pa.int64())
        elif isinstance(values[0], bool):
            arr = pa.array(values, pa.bool_())
        else:
            arr = pa.array(np.asarray(values, dtype=np.float64), pa.float64())
        arrays.append(arr)
        fields.append(pa.field(c, arr.type, metadata={"unit": units.get(c, "")}))
    table = pa.Table.from_arrays(arrays, schema=pa.schema(fields))
    pq.write_table(table, path, compression="zstd", row_group_size=4096)
