"""Full validation of a dataset folder: its bytes and its meaning.

:func:`validate_dataset` stops at the first failure with a message that names the
file and the field, column, frame or sample, what was expected and what was found.
In order:

1. the manifest (when the dataset is opened:
   :func:`vsreplay.dataset.reader.read_manifest`): every field used, its type, its
   limits, file names inside the folder, a planar target with a plane and contour
   samples and a non-planar one with points; then ``target.obj2world``,
   ``reference.cam2world`` and ``stereo.right2left`` rigid (the right camera at
   ``+baseline_m`` on ``x``) and the reference camera off the target plane;
2. the file list: every frame (both cameras for stereo), masks for all frames or none,
   the truth table, the contour arrays and the reference view listed, no frame file
   beyond the frame count;
3. every listed file: inside the dataset folder (symbolic links followed), a regular
   file of the recorded size and sha256 (read in chunks); then no file or symbolic link
   the manifest does not list, and none pointing out of the folder;
4. the contour arrays' headers: dtype, shape, C order and size, never unpickled
   (:func:`vsreplay.dataset.reader.open_npy`); ``samples_obj.npy`` finite and, for a
   planar target, on its plane;
5. the reference view's truth row (``manifest.reference.truth``): its pose equal to
   ``reference.cam2world``, then checked as the table's rows are (next item);
6. the truth table (read once; checked :data:`ROW_BLOCK` rows at a time): row count and
   column types; every float finite; ``frame`` = 0..T-1, ``t_s`` = frame / fps;
   fractions in [0, 1] and the half flags equal to them; poses rigid with
   ``obj2cam = cam2world^-1 obj2world``; corners and points (depths too, and the right
   camera's) equal to the projection of ``target.corners_obj_m`` / ``points_obj_m``
   through ``obj2cam`` and ``camera.K``; a visible point inside the image; ``H`` equal
   to the plane homography of the reference and current poses (``H_22 = 1``); for point
   targets the fractions equal to the points' counts;
7. frame by frame (``uv.npy`` and ``flags.npy`` mapped :data:`WINDOW_BYTES` at a time,
   checked :data:`CHUNK_SAMPLES` samples at a time: memory flat in the frame and sample
   counts, resident pages included): ``reference_uv.npy`` and ``uv.npy`` equal to the
   projection of ``samples_obj.npy``; flags in their bit set; the "outside the image"
   bit set exactly where the sample is outside the image; the fractions equal to the
   flags' counts;
8. every image's header (PNG: size, bit depth 8, colour type) before any image is
   decoded; then every image decoded (masks 0 or 255).

Tolerances are below with their units. The truth is written with the same float64
arithmetic that is repeated here, so on the catalogue's datasets every residual is 0
or a few ulps (the report of :func:`validate_dataset` gives the largest of each kind).
Measured on the nine catalogue scenarios at 8 frames and 320x240, three of them also at
their own sizes, one with masks and gray frames: projections 6.4e-14 px, depths
1.1e-16 m, poses 8.9e-16; homographies, times, fractions and plane distances exactly 0.
The tolerances are 10^6 times or more above that, and far below anything a scorer
could notice.

Items 1 and 4 to 7 (the truth's meaning, and the tolerances) are in
:mod:`vsreplay.dataset.consistency`; the files (2, 3 and 8) are checked here.
"""

import os
import re
import stat
from pathlib import Path

import numpy as np

from vsreplay.dataset.consistency import (
    CHUNK_SAMPLES,
    DEPTH_TOL_M,
    FRACTION_TOL,
    HOMOGRAPHY_NORM_TOL,
    HOMOGRAPHY_POINTS,
    HOMOGRAPHY_TOL_PX,
    PLANE_TOL_M,
    POSE_TOL,
    PROJECTION_TOL_PX,
    ROW_BLOCK,
    TIME_TOL_S,
    WINDOW_BYTES,
    _TruthChecks,
)
from vsreplay.dataset.format import CONTOUR_DTYPES, frame_name
from vsreplay.dataset.reader import (
    check_image_header,
    max_png_bytes,
    read_image,
    read_image_header,
)
from vsreplay.fileio import sha256_file

__all__ = [
    "CHUNK_SAMPLES",
    "DEPTH_TOL_M",
    "FRACTION_TOL",
    "HASH_CHUNK_BYTES",
    "HOMOGRAPHY_NORM_TOL",
    "HOMOGRAPHY_POINTS",
    "HOMOGRAPHY_TOL_PX",
    "PLANE_TOL_M",
    "POSE_TOL",
    "PROJECTION_TOL_PX",
    "ROW_BLOCK",
    "TIME_TOL_S",
    "WINDOW_BYTES",
    "validate_dataset",
]

#: Bytes read at a time when hashing a file.
HASH_CHUNK_BYTES = 1 << 18

_FRAME_FILE = re.compile(r"^(frames|frames/left|frames/right|masks)/(\d{6})\.png$")


def _where(rel):
    m = _FRAME_FILE.match(rel)
    return f"{rel} (frame {int(m[2])})" if m else rel


def _frame_dirs(m):
    return ["frames/left", "frames/right"] if m["stereo"] is not None else ["frames"]


class _Validation(_TruthChecks):
    """The state of one validation (see the module docstring for the order): the checks of
    the files here (items 2, 3 and 8), those of their meaning in :class:`_TruthChecks`."""

    # ------------------------------------------------------------------ 2. file list

    def listing(self):
        m, files, T = self.m, self.m["files"], self.T
        for rel in ["truth.parquet", *CONTOUR_DTYPES, m["reference"]["image"]]:
            if rel not in files:
                self.fail(f"{self.mpath}: field 'files': {_where(rel)} not listed")
        dirs = _frame_dirs(m)
        for sub in dirs:
            for i in range(T):
                rel = f"{sub}/{frame_name(i)}"
                if rel not in files:
                    self.fail(f"{self.mpath}: field 'files': {_where(rel)} not listed")
        spec_out = m["spec"].get("output")
        self.masks = isinstance(spec_out, dict) and spec_out.get("masks") is True
        for rel in files:
            match = _FRAME_FILE.match(rel)
            if match is None:
                continue
            sub, index = match[1], int(match[2])
            self.masks = self.masks or sub == "masks"
            if index >= T or (sub != "masks" and sub not in dirs):
                self.fail(f"{self.mpath}: field 'files': {_where(rel)} is not a frame of "
                          f"this dataset ({T} frames, in {' and '.join(dirs)})")
        if self.masks:
            for i in range(T):
                rel = f"masks/{frame_name(i)}"
                if rel not in files:
                    self.fail(f"{self.mpath}: field 'files': {_where(rel)} not listed (masks "
                              f"are listed for every frame or none)")

    # ------------------------------------------------------------------ 3. files

    def files(self):
        root, files = self.root, self.m["files"]
        top = os.path.realpath(root)
        prefix = top.rstrip(os.sep) + os.sep
        for rel, entry in files.items():
            p = root / rel
            real = os.path.realpath(p)
            if not real.startswith(prefix):
                self.fail(f"{root}: {_where(rel)}: resolves to {real}, outside the dataset "
                          f"folder; expected a file inside it")
            try:
                st = os.stat(p)
            except FileNotFoundError:
                self.fail(f"{root}: {_where(rel)}: missing")
            except OSError as e:
                self.fail(f"{root}: {_where(rel)}: cannot read: {e.strerror}")
            if not stat.S_ISREG(st.st_mode):
                self.fail(f"{root}: {_where(rel)}: expected a regular file, found "
                          f"{'a folder' if stat.S_ISDIR(st.st_mode) else 'a special file'}")
            size = st.st_size
            if size != entry["bytes"]:
                what = "truncated" if size < entry["bytes"] else "longer than recorded"
                self.fail(f"{root}: {_where(rel)}: {what}: {size} bytes, expected "
                          f"{entry['bytes']}")
            digest = sha256_file(p, chunk=HASH_CHUNK_BYTES)
            if digest != entry["sha256"]:
                self.fail(f"{root}: {_where(rel)}: sha256 mismatch (the file was altered): "
                          f"found {digest[:12]}..., expected {entry['sha256'][:12]}...")
        self._unlisted(prefix)

    def _unlisted(self, prefix):
        root, listed = self.root, self.m["files"]
        for dirpath, dirnames, filenames in os.walk(root):  # symbolic links not followed
            dirnames.sort()
            base = Path(dirpath)
            for name in [*dirnames, *sorted(filenames)]:
                p = base / name
                rel = p.relative_to(root).as_posix()
                link = p.is_symlink()
                if link:
                    real = os.path.realpath(p)
                    if not real.startswith(prefix):
                        self.fail(f"{root}: {_where(rel)}: a symbolic link to {real}, outside "
                                  f"the dataset folder; expected none")
                if name in dirnames and not link:
                    continue
                if rel == "manifest.json" or rel in listed:
                    continue
                if link and p.is_dir() and any(k.startswith(rel + "/") for k in listed):
                    continue
                self.fail(f"{root}: {_where(rel)}: not listed in manifest.json")

    # ------------------------------------------------------------------ 8. images

    def _images(self):
        """(rel, expect) of every image, frames first (a generator: no list of names)."""
        spec = self.ds.image_spec
        for i in range(self.T):
            for sub in _frame_dirs(self.m):
                yield f"{sub}/{frame_name(i)}", spec
            if self.masks:
                yield f"masks/{frame_name(i)}", (self.W, self.H, "gray")
        yield self.m["reference"]["image"], spec

    def images(self):
        n = 0
        for rel, expect in self._images():
            where = f"{self.root}: {_where(rel)}"
            header = read_image_header(self.root / rel, where)
            check_image_header(header, expect, where)
            limit = max_png_bytes(expect[0], expect[1], 1 if expect[2] == "gray" else 3)
            size = self.m["files"][rel]["bytes"]
            if size > limit:
                self.fail(f"{where}: {size} bytes, expected at most {limit} for "
                          f"{header.describe()}")
            n += 1
        for rel, expect in self._images():
            img = read_image(self.root / rel, expect, where=f"{self.root}: {_where(rel)}")
            if rel.startswith("masks/"):
                bad = (img != 0) & (img != 255)
                if bad.any():
                    v, u = np.argwhere(bad)[0]
                    self.fail(f"{self.root}: {_where(rel)}: pixel ({u}, {v}): expected 0 or "
                              f"255, found {img[v, u]}")
        return n


def validate_dataset(ds):
    """Check a :class:`~vsreplay.dataset.reader.Dataset` completely: its files and the
    meaning of its truth (see the module docstring for every check, in order).

    Returns
    -------
    dict
        ``files`` (hashed), ``frames``, ``images`` (decoded), ``truth_columns`` and
        ``max_residuals`` (the largest residual of each kind of consistency check, in
        the units of its tolerance: ``projection_px``, ``homography_px``, ``depth_m``,
        ``pose``, ``time_s``, ``fraction``, ``plane_m``).

    Raises
    ------
    DatasetError
        At the first failure, naming the file and the field, column, frame or sample,
        what was expected and what was found.
    """
    v = _Validation(ds)
    v.manifest()
    v.listing()
    v.files()
    v.arrays()
    v.reference()
    v.truth()
    v.contours()
    n_images = v.images()
    return {"files": len(ds.manifest["files"]), "frames": v.T, "images": n_images,
            "truth_columns": len(v.table.columns), "max_residuals": dict(v.residuals)}
