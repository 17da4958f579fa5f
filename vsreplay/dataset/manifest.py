"""Reading ``manifest.json``: every field the package uses checked, file names kept inside."""

import json
import math
import os
import re
from pathlib import Path

import numpy as np

from vsreplay.dataset.format import (
    BASE_COLUMNS,
    CHANNELS,
    FORMAT,
    FORMAT_VERSION,
    H_COLUMNS,
    MANIFEST_FIELDS,
    MAX_CONTOUR_SAMPLES,
    MAX_FRAMES,
    MAX_IMAGE_SIDE,
    MAX_MANIFEST_BYTES,
    MAX_POINTS,
)
from vsreplay.errors import DatasetError
from vsreplay.fileio import nesting_depth
from vsreplay.limits import MAX_NESTING, READ_MAX_PIXELS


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
