"""Reading a dataset: the manifest, the truth table, contours and frames, streamed.

Everything read is checked where it is read: the manifest's structure (every field
the package uses, its type and its limits, :mod:`vsreplay.dataset.format`) when the
dataset is opened; a ``.npy`` array's header (dtype, shape, order, size; never
unpickled) before it is memory-mapped; an image's header (size, bit depth, colour
type) before it is decoded; the truth table's row count and column types when it is
read. A file name taken from the manifest must stay inside the dataset folder. The
meaning of the data (the truth agreeing with itself) is checked by
:func:`vsreplay.dataset.validate_dataset`.
"""

import json
import math
import os
import re
import stat
import struct
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from vsreplay.dataset.format import (
    BASE_COLUMNS,
    CHANNELS,
    CONTOUR_DTYPES,
    FORMAT,
    FORMAT_VERSION,
    H_COLUMNS,
    MANIFEST_FIELDS,
    MAX_CONTOUR_SAMPLES,
    MAX_FRAMES,
    MAX_IMAGE_SIDE,
    MAX_MANIFEST_BYTES,
    MAX_POINTS,
    PNG_COLOR_TYPES,
    PNG_MAX_EXPANSION,
    PNG_SLACK_BYTES,
    frame_name,
)
from vsreplay.errors import DatasetError, InputError
from vsreplay.fileio import nesting_depth
from vsreplay.geometry.camera import PinholeCamera, StereoRig
from vsreplay.limits import MAX_NESTING, READ_MAX_PIXELS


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


# ------------------------------------------------------------------------------ manifest


def read_manifest(path):
    """Read and check ``manifest.json`` of dataset folder ``path``; returns a dict.

    Checks every field the package uses (presence, JSON type, limits, file names
    inside the folder), not whether the numbers agree with the files (see
    :func:`vsreplay.dataset.validate_dataset`).

    Raises
    ------
    DatasetError
        Naming the manifest, the field, what was expected and what was found.
    """
    path = Path(path)
    mpath = path / "manifest.json"
    if not path.is_dir():
        raise DatasetError(f"{path}: not a folder")
    if not mpath.is_file():
        raise DatasetError(f"{mpath}: missing; {path} is not a complete vsreplay dataset")
    if not resolves_inside(path, "manifest.json"):
        raise DatasetError(f"{mpath}: resolves to {os.path.realpath(mpath)}, outside the "
                           f"dataset folder")
    size = mpath.stat().st_size
    if size > MAX_MANIFEST_BYTES:
        raise DatasetError(f"{mpath}: {size} bytes, expected at most {MAX_MANIFEST_BYTES}")
    try:
        m = json.loads(mpath.read_text())
    except (OSError, UnicodeDecodeError, json.JSONDecodeError) as e:
        raise DatasetError(f"{mpath}: not valid JSON: {e}") from None
    except RecursionError:
        raise DatasetError(f"{mpath}: not valid JSON: nested deeper than Python can "
                           f"parse") from None
    if not isinstance(m, dict):
        raise DatasetError(f"{mpath}: expected a JSON object, found {type(m).__name__}")
    if nesting_depth(m) > MAX_NESTING:
        raise DatasetError(f"{mpath}: nested deeper than {MAX_NESTING} levels")
    if m.get("format") != FORMAT:
        raise DatasetError(f"{mpath}: field 'format': expected {FORMAT!r}, "
                           f"found {m.get('format')!r}")
    if m.get("format_version") != FORMAT_VERSION:
        raise DatasetError(f"{mpath}: field 'format_version': this vsreplay reads version "
                           f"{FORMAT_VERSION}, found {m.get('format_version')!r}")
    for key, typ in MANIFEST_FIELDS.items():
        if key not in m:
            raise DatasetError(f"{mpath}: field '{key}' missing")
        if not isinstance(m[key], typ) or (isinstance(m[key], bool) and typ is int):
            raise DatasetError(f"{mpath}: field '{key}': expected {_type_name(typ)}, found "
                               f"{type(m[key]).__name__}")
    _Fields(mpath).check(m)
    if not resolves_inside(path, m["reference"]["image"]):
        raise DatasetError(f"{mpath}: field 'reference.image': {m['reference']['image']!r} "
                           f"resolves to {os.path.realpath(path / m['reference']['image'])}, "
                           f"outside the dataset folder")
    return m


def _type_name(typ):
    names = {str: "a string", int: "an integer", dict: "an object", float: "a number"}
    if isinstance(typ, tuple):
        return " or ".join(names.get(t, "null") for t in typ)
    return names[typ]


def _json_type(value):
    if value is None:
        return "null"
    return {bool: "a boolean", int: "an integer", float: "a number", str: "a string",
            list: "an array", dict: "an object"}.get(type(value), type(value).__name__)


_SHA256 = re.compile(r"[0-9a-f]{64}")


def _is_number(x):
    return isinstance(x, (int, float)) and not isinstance(x, bool)


class _Fields:
    """Checks of the nested manifest fields; every failure names the field."""

    def __init__(self, mpath):
        self.mpath = mpath

    def fail(self, field, expected, found):
        raise DatasetError(f"{self.mpath}: field '{field}': expected {expected}, found {found}")

    def get(self, obj, key, field):
        if key not in obj:
            raise DatasetError(f"{self.mpath}: field '{field}' missing")
        return obj[key]

    def obj(self, parent, key, field, nullable=False):
        value = self.get(parent, key, field)
        if value is None and nullable:
            return None
        if not isinstance(value, dict):
            self.fail(field, "an object" + (" or null" if nullable else ""), _json_type(value))
        return value

    def integer(self, value, field, lo, hi):
        if not isinstance(value, int) or isinstance(value, bool):
            self.fail(field, f"an integer in [{lo}, {hi}]", _json_type(value))
        if not lo <= value <= hi:
            self.fail(field, f"an integer in [{lo}, {hi}]", value)
        return value

    def number(self, value, field, positive=False):
        what = "a finite number" + (" > 0" if positive else "")
        if not _is_number(value):
            self.fail(field, what, _json_type(value))
        if not math.isfinite(value) or (positive and not value > 0):
            self.fail(field, what, value)
        return float(value)

    def string(self, value, field, choices=None):
        if not isinstance(value, str) or (choices is not None and value not in choices):
            want = "a string" if choices is None else " or ".join(repr(c) for c in choices)
            self.fail(field, want, repr(value) if isinstance(value, str) else _json_type(value))
        return value

    def boolean(self, value, field):
        if not isinstance(value, bool):
            self.fail(field, "true or false", _json_type(value))
        return value

    def matrix(self, value, field, rows, cols, max_rows=None):
        """A list of ``rows`` (or 1 to ``max_rows``) lists of ``cols`` finite numbers."""
        shape = f"({rows}, {cols})" if max_rows is None else f"(1 to {max_rows}, {cols})"
        want = f"an array of shape {shape} of finite numbers"
        n = len(value) if isinstance(value, list) else None
        if n is None or (n != rows if max_rows is None else not 1 <= n <= max_rows):
            self.fail(field, want, _json_type(value) if n is None else f"{n} rows")
        for i, row in enumerate(value):
            if not isinstance(row, list) or len(row) != cols:
                self.fail(f"{field}[{i}]", f"an array of {cols} finite numbers",
                          f"{len(row)} entries" if isinstance(row, list) else _json_type(row))
            for j, x in enumerate(row):
                if not _is_number(x) or not math.isfinite(x):
                    self.fail(f"{field}[{i}][{j}]", "a finite number",
                              x if _is_number(x) else _json_type(x))
        return np.array(value, dtype=np.float64)

    def check(self, m):
        self.integer(m["frames"], "frames", 1, MAX_FRAMES)
        self.number(m["fps"], "fps", positive=True)
        self._camera(m["camera"])
        if m["stereo"] is not None:
            st = m["stereo"]
            self.number(self.get(st, "baseline_m", "stereo.baseline_m"), "stereo.baseline_m",
                        positive=True)
            self.matrix(self.get(st, "right2left", "stereo.right2left"), "stereo.right2left",
                        4, 4)
        self._target(m["target"])
        self._reference(m, m["reference"])
        units = self.obj(m["truth"], "units", "truth.units")
        for k, v in units.items():
            self.string(v, f"truth.units.{k}")
        self._files(m["files"])

    def _camera(self, cam):
        K = self.matrix(self.get(cam, "K", "camera.K"), "camera.K", 3, 3)
        structure = [K[0, 1], K[1, 0], K[2, 0], K[2, 1]] == [0, 0, 0, 0] and K[2, 2] == 1
        if not structure or not (K[0, 0] > 0 and K[1, 1] > 0):
            self.fail("camera.K", "[[fx, 0, cx], [0, fy, cy], [0, 0, 1]] with fx, fy > 0 px",
                      K.tolist())
        for key in ("width", "height"):
            self.integer(self.get(cam, key, f"camera.{key}"), f"camera.{key}", 1,
                         MAX_IMAGE_SIDE)
        if cam["width"] * cam["height"] > READ_MAX_PIXELS:
            self.fail("camera.width, camera.height", f"frames of at most {READ_MAX_PIXELS} px "
                      f"(4096 x 4096)", f"{cam['width']} x {cam['height']}")
        self.string(self.get(cam, "color", "camera.color"), "camera.color", list(CHANNELS))

    def _target(self, t):
        self.string(self.get(t, "kind", "target.kind"), "target.kind")
        self.boolean(self.get(t, "planar", "target.planar"), "target.planar")
        self.integer(self.get(t, "contour_samples", "target.contour_samples"),
                     "target.contour_samples", 0, MAX_CONTOUR_SAMPLES)
        self.matrix(self.get(t, "obj2world", "target.obj2world"), "target.obj2world", 4, 4)
        plane = self.obj(t, "plane_obj", "target.plane_obj", nullable=True)
        if plane is not None:
            normal = self.get(plane, "normal", "target.plane_obj.normal")
            ok = isinstance(normal, list) and len(normal) == 3 and \
                all(_is_number(x) and math.isfinite(x) for x in normal)
            if not ok or not np.linalg.norm(normal) > 0:
                self.fail("target.plane_obj.normal", "a non-zero vector of 3 finite numbers",
                          normal if isinstance(normal, list) else _json_type(normal))
            self.number(self.get(plane, "offset_m", "target.plane_obj.offset_m"),
                        "target.plane_obj.offset_m")
        corners = self.get(t, "corners_obj_m", "target.corners_obj_m")
        if corners is not None:
            self.matrix(corners, "target.corners_obj_m", 4, 3)
        symmetry = t.get("symmetry")  # optional: datasets before it have none
        if symmetry is not None:
            self.string(symmetry, "target.symmetry", ["rotation"])
        points = self.get(t, "points_obj_m", "target.points_obj_m")
        if points is not None:
            self.matrix(points, "target.points_obj_m", None, 3, max_rows=MAX_POINTS)
        n, has_plane = t["contour_samples"], plane is not None
        if t["planar"] and (not has_plane or n < 3):
            raise DatasetError(
                f"{self.mpath}: field 'target.planar': true, but target.plane_obj is "
                f"{'set' if has_plane else 'null'} and target.contour_samples = {n}: a planar "
                f"target has a plane and at least 3 contour samples")
        if not t["planar"] and (has_plane or n != 0 or points is None):
            raise DatasetError(
                f"{self.mpath}: field 'target.planar': false, but target.plane_obj is "
                f"{'set' if has_plane else 'null'}, target.contour_samples = {n} and "
                f"target.points_obj_m is {'null' if points is None else 'set'}: a non-planar "
                f"target has points, no plane and no contour samples")

    def _reference(self, m, ref):
        image = self.get(ref, "image", "reference.image")
        check_relative(image, "reference.image", self.mpath)
        self.matrix(self.get(ref, "cam2world", "reference.cam2world"), "reference.cam2world",
                    4, 4)
        truth = self.obj(ref, "truth", "reference.truth")
        for col, dtype in truth_columns(m).items():
            if col in ("frame", "t_s"):
                continue
            field = f"reference.truth.{col}"
            value = self.get(truth, col, field)
            if dtype == "bool":
                self.boolean(value, field)
            elif not _is_number(value):
                self.fail(field, "a number", _json_type(value))

    def _files(self, files):
        for rel, entry in files.items():
            check_relative(rel, "files", self.mpath)
            field = f"files.{rel}"
            if not isinstance(entry, dict):
                self.fail(field, "an object {sha256, bytes}", _json_type(entry))
            digest = self.get(entry, "sha256", f"{field}.sha256")
            if not (isinstance(digest, str) and _SHA256.fullmatch(digest)):
                self.fail(f"{field}.sha256", "64 lowercase hex digits",
                          repr(digest) if isinstance(digest, str) else _json_type(digest))
            self.integer(self.get(entry, "bytes", f"{field}.bytes"), f"{field}.bytes", 0,
                         2**63 - 1)


def check_relative(rel, field, mpath):
    """Refuse a file name of the manifest that is not a plain relative path inside the
    dataset: absolute, with ``..`` or ``.`` components, empty components, backslashes
    or NUL (by its text alone; :func:`resolves_inside` follows symbolic links)."""
    ok = isinstance(rel, str) and not rel.startswith("/") and "\\" not in rel and \
        "\0" not in rel and all(p not in ("", ".", "..") for p in rel.split("/"))
    if not ok:
        found = repr(rel) if isinstance(rel, str) else _json_type(rel)
        raise DatasetError(f"{mpath}: field '{field}': expected a relative path inside the "
                           f"dataset folder ('/'-separated, not absolute, no '..' or '.' "
                           f"components), found {found}")
    return rel


def resolves_inside(root, rel):
    """Whether ``root / rel``, symbolic links followed, lies inside folder ``root``."""
    top = os.path.realpath(root)
    real = os.path.realpath(os.path.join(top, rel))
    return real.startswith(top.rstrip(os.sep) + os.sep)


def truth_columns(manifest):
    """The truth columns the manifest calls for, in the writer's order, with their dtype
    (``"int64"``, ``"float64"`` or ``"bool"``).

    ``frame``, ``t_s``, the poses; ``H_ij`` for planar targets; ``corner{i}_u/v`` when
    the target has corners; ``point{i}_u/v/z/visible`` (then ``..._r`` for stereo) when
    it has points; the fractions and half flags.
    """
    t = manifest["target"]
    head = [c for c in BASE_COLUMNS if not c.endswith("_fraction") and
            not c.startswith("flag_")]
    tail = [c for c in BASE_COLUMNS if c not in head]
    names = list(head)
    if t.get("planar") is True:
        names += H_COLUMNS
    corners = t.get("corners_obj_m")
    if isinstance(corners, list):
        names += [f"corner{i}_{a}" for i in range(len(corners)) for a in "uv"]
    points = t.get("points_obj_m")
    if isinstance(points, list):
        sides = ["", "_r"] if manifest.get("stereo") is not None else [""]
        names += [f"point{i}_{a}{s}" for s in sides for i in range(len(points))
                  for a in ("u", "v", "z", "visible")]
    names += tail

    def dtype(c):
        if c == "frame":
            return "int64"
        return "bool" if c.startswith("flag_") or "_visible" in c else "float64"

    return {c: dtype(c) for c in names}


# ------------------------------------------------------------------------------ arrays


def _dtype_name(dt):
    if dt.hasobject:
        return f"{dt.str} (Python objects: a pickle)"
    if dt.names is not None:
        return f"a structured dtype {dt.descr}"
    return f"{dt.name} ({dt.str})"


def _read_npy_header(path, what, error):
    """``(shape, fortran, dtype, data offset, file size)`` of a regular ``.npy`` file."""
    try:
        fd = os.open(path, os.O_RDONLY | os.O_NONBLOCK | os.O_CLOEXEC)
    except OSError as e:
        raise error(f"{path}: cannot read {what}: {e.strerror or e}") from None
    with os.fdopen(fd, "rb") as f:
        size = os.fstat(f.fileno()).st_size
        if not stat.S_ISREG(os.fstat(f.fileno()).st_mode):
            raise error(f"{path}: cannot read {what}: expected a regular file")
        try:
            version = np.lib.format.read_magic(f)
            if version == (1, 0):
                shape, fortran, dt = np.lib.format.read_array_header_1_0(f)
            elif version in ((2, 0), (3, 0)):
                shape, fortran, dt = np.lib.format.read_array_header_2_0(f)
            else:
                raise ValueError(f"unknown .npy format version {version}")
        except (ValueError, SyntaxError, TypeError) as e:  # a bad magic string or header
            raise error(f"{path}: not a .npy array file: {e}") from None
        except OSError as e:
            raise error(f"{path}: cannot read {what}: {e.strerror or e}") from None
        return tuple(shape), fortran, dt, f.tell(), size


def _check_npy_size(path, shape, dt, offset, size, what, error):
    n_bytes = offset + math.prod(shape) * dt.itemsize
    if size != n_bytes:
        state = "truncated" if size < n_bytes else "longer than its header says"
        raise error(f"{path}: {state}: {size} bytes, expected {n_bytes} for {what}")


def npy_header(path, what="array", error=InputError):
    """The ``(shape, dtype)`` of a ``.npy`` file read elsewhere, from its header, after
    checking that it is one, holds numbers (no Python objects, no structure), is in C
    order and is exactly as long as its header says: a header promising terabytes is
    refused before anything is allocated. ``error`` names the file and what was found."""
    path = Path(path)
    shape, fortran, dt, offset, size = _read_npy_header(path, what, error)
    if dt.hasobject or dt.names is not None:
        raise error(f"{path}: {what}: expected a numeric array, found {_dtype_name(dt)}")
    if fortran and len(shape) > 1:
        raise error(f"{path}: {what}: expected C order, found Fortran order")
    _check_npy_size(path, shape, dt, offset, size, f"{what} {shape} {dt.name}", error)
    return shape, dt


def open_npy(path, dtype, shape):
    """Memory-map a ``.npy`` file after checking its header, never unpickling it.

    Parameters
    ----------
    path : Path
    dtype : str
        The only dtype accepted (``"<f8"``, ``"|u1"``).
    shape : tuple of int
        The only shape accepted.

    Returns
    -------
    numpy.memmap (read-only)

    Raises
    ------
    DatasetError
        Naming the file and what was found: not a ``.npy`` file, a pickle (object
        dtype), a structured, bool, complex or other dtype, another shape, Fortran
        order, or a file size that does not match the header.
    """
    path = Path(path)
    want = np.dtype(dtype)
    found_shape, fortran, dt, offset, size = _read_npy_header(path, "array", DatasetError)
    what = f"{want.name} ({want.str}), shape {tuple(shape)}, C order"
    if dt != want or dt.hasobject or dt.names is not None:
        raise DatasetError(f"{path}: dtype: expected {what}, found {_dtype_name(dt)}")
    if found_shape != tuple(shape):
        raise DatasetError(f"{path}: shape: expected {what}, found {found_shape}")
    if fortran and len(shape) > 1:
        raise DatasetError(f"{path}: expected {what}, found Fortran order")
    _check_npy_size(path, shape, dt, offset, size, what, DatasetError)
    try:
        return np.load(path, mmap_mode="r", allow_pickle=False)
    except (OSError, ValueError) as e:
        raise DatasetError(f"{path}: cannot read: {e}") from None


def release_pages(*arrays):
    """Drop the resident pages of memory-mapped arrays (written pages are flushed first):
    loops over long datasets call it every few dozen frames, so that their resident
    memory stays flat in the dataset's size. Other arrays are left alone."""
    import mmap

    for a in arrays:
        base = a
        while base is not None and not isinstance(getattr(base, "_mmap", None), mmap.mmap):
            base = getattr(base, "base", None)
        if base is None:
            continue
        if base._mmap is not None and not base._mmap.closed:
            if getattr(base, "mode", "r") != "r":
                base.flush()
            base._mmap.madvise(mmap.MADV_DONTNEED)


# ------------------------------------------------------------------------------ images

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_COLOR_NAMES = {0: "gray", 2: "RGB", 3: "palette", 4: "gray + alpha", 6: "RGBA"}
_PNG_CHANNELS = {0: 1, 2: 3, 3: 3, 4: 2, 6: 4}
_HEADER_BYTES = 1024


@dataclass(frozen=True)
class ImageHeader:
    """What an image file's header declares.

    Attributes
    ----------
    kind : {"PNG", "PNM"}
    width, height : int
        px.
    bit_depth : int
        Bits per sample.
    color_type : int or None
        The PNG colour type (0 gray, 2 RGB, 3 palette, 4 gray + alpha, 6 RGBA).
    channels : int
    """

    kind: str
    width: int
    height: int
    bit_depth: int
    color_type: int | None
    channels: int

    def describe(self):
        kind = self.kind if self.color_type is None else \
            f"{self.kind} colour type {self.color_type} " \
            f"({_PNG_COLOR_NAMES.get(self.color_type, 'invalid')})"
        return f"a {self.width}x{self.height} {self.bit_depth}-bit {kind}"


def _png_header(head):
    if len(head) < 33 or head[12:16] != b"IHDR" or struct.unpack(">I", head[8:12])[0] != 13:
        return None
    width, height = struct.unpack(">II", head[16:24])
    depth, ctype = head[24], head[25]
    return ImageHeader("PNG", width, height, depth, ctype, _PNG_CHANNELS.get(ctype, 0))


def _pnm_header(head):
    magic = head[:2]
    need = 2 if magic in (b"P1", b"P4") else 3
    tokens, i = [], 2
    while len(tokens) < need and i < len(head):
        c = head[i:i + 1]
        if c == b"#":
            j = head.find(b"\n", i)
            i = len(head) if j < 0 else j + 1
        elif c.isspace():
            i += 1
        else:
            j = i
            while j < len(head) and head[j:j + 1].isdigit():
                j += 1
            if j == i:
                return None
            tokens.append(int(head[i:j]))
            i = j
    if len(tokens) < need:
        return None
    maxval = tokens[2] if need == 3 else 1
    depth = 1 if maxval == 1 and need == 2 else (8 if maxval < 256 else 16)
    channels = 3 if magic in (b"P3", b"P6") else 1
    return ImageHeader("PNM", tokens[0], tokens[1], depth, None, channels)


def read_image_header(path, where=None):
    """The header of a PNG or PNM (PGM, PPM) file, read without decoding the image.

    Raises
    ------
    DatasetError
        If the file cannot be read, is neither PNG nor PNM, or its header is broken.
    """
    where = where or str(path)
    try:
        with open(path, "rb") as f:
            head = f.read(_HEADER_BYTES)
    except OSError as e:
        raise DatasetError(f"{where}: cannot read image: {e.strerror or e}") from None
    return _parse_header(head, where)


def _parse_header(head, where):
    if head.startswith(PNG_SIGNATURE):
        header = _png_header(head)
        what = "PNG"
    elif head[:1] == b"P" and head[1:2] in b"123456" and len(head) > 2 and \
            head[2:3].isspace():
        header = _pnm_header(head)
        what = "PNM"
    else:
        kind = "a JPEG" if head[:3] == b"\xff\xd8\xff" else "no PNG or PNM signature"
        raise DatasetError(f"{where}: not a decodable image (expected a PNG or PNM file, "
                           f"found {kind})")
    if header is None:
        raise DatasetError(f"{where}: not a decodable image (a {what} file with a broken "
                           f"header)")
    return header


def check_image_header(header, expect, where):
    """Refuse an image whose header differs from what the dataset says, or that is larger
    than :data:`~vsreplay.dataset.format.MAX_IMAGE_SIDE`, before it is decoded.

    Parameters
    ----------
    header : ImageHeader
    expect : tuple (width, height, color) or None
        ``color`` is ``"rgb"`` or ``"gray"``: the file must then be an 8-bit PNG of
        exactly that size and PNG colour type. None: only the size limit.
    where : str
        The file (and frame), for messages.
    """
    if expect is None:
        if not (1 <= header.width <= MAX_IMAGE_SIDE and 1 <= header.height <= MAX_IMAGE_SIDE):
            raise DatasetError(f"{where}: expected an image of at most {MAX_IMAGE_SIDE} px a "
                               f"side, found {header.describe()} (not decoded)")
        if header.width * header.height > READ_MAX_PIXELS:
            raise DatasetError(f"{where}: expected an image of at most {READ_MAX_PIXELS} px "
                               f"(4096 x 4096), found {header.describe()}: "
                               f"{header.width * header.height} px (not decoded)")
        return
    w, h, color = expect
    ok = (header.kind, header.width, header.height, header.bit_depth, header.color_type) == \
        ("PNG", w, h, 8, PNG_COLOR_TYPES[color])
    if not ok:
        ctype = PNG_COLOR_TYPES[color]
        raise DatasetError(f"{where}: expected a {w}x{h} 8-bit PNG colour type {ctype} "
                           f"({_PNG_COLOR_NAMES[ctype]}), found {header.describe()} "
                           f"(refused from its header, not decoded)")


def max_png_bytes(width, height, channels):
    """Largest PNG file accepted for an image of this size (see ``PNG_MAX_EXPANSION``)."""
    return PNG_MAX_EXPANSION * height * (width * channels + 1) + PNG_SLACK_BYTES


def read_image(path, expect=None, where=None):
    """Read an image file as uint8 RGB (H, W, 3) or gray (H, W).

    The header is checked before the image is decoded (see
    :func:`check_image_header`): a file declaring an image larger than the dataset's,
    or than :data:`~vsreplay.dataset.format.MAX_IMAGE_SIDE`, is never decoded.

    Parameters
    ----------
    path : str or Path
        A PNG or PNM (PGM, PPM) file.
    expect : tuple (width, height, color) or None
        What a dataset's frame must be: an 8-bit PNG of this size, ``color`` ``"rgb"`` or
        ``"gray"``.
    where : str, optional
        The file (and frame) for messages; the path by default.
    """
    path = Path(path)
    where = where or str(path)
    try:
        with open(path, "rb") as f:
            head = f.read(_HEADER_BYTES)
            header = _parse_header(head, where)
            check_image_header(header, expect, where)
            size = os.fstat(f.fileno()).st_size
            limit = max_png_bytes(header.width, header.height, max(header.channels, 1))
            if header.kind == "PNG" and size > limit:
                raise DatasetError(f"{where}: {size} bytes, expected at most {limit} for "
                                   f"{header.describe()}")
            data = head + f.read()
    except OSError as e:
        raise DatasetError(f"{where}: cannot read image: {e.strerror or e}") from None
    img = cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise DatasetError(f"{where}: not a decodable image (its {header.kind} data is "
                           f"damaged)")
    if img.dtype != np.uint8:
        raise DatasetError(f"{where}: expected an 8-bit image, found {img.dtype}")
    if img.ndim == 3 and img.shape[2] == 4:
        img = img[..., :3]
    if expect is not None:
        w, h, color = expect
        ch = 1 if img.ndim == 2 else img.shape[2]
        if img.shape[:2] != (h, w) or ch != CHANNELS[color]:
            raise DatasetError(f"{where}: expected {w}x{h} with {CHANNELS[color]} "
                               f"channel(s), decoded {img.shape[1]}x{img.shape[0]} with {ch}")
    return img if img.ndim == 2 else cv2.cvtColor(img, cv2.COLOR_BGR2RGB)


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
