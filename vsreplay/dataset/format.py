"""The dataset format, version 1: its identity, file names, flag bits, schema and units.

Everything the writer, the reader, ``validate`` and the reports agree on lives here.
"""

import numpy as np

from vsreplay import limits

FORMAT = "vsreplay-dataset"
FORMAT_VERSION = 1

#: Bits of the per-sample contour flags (``contours/flags.npy``).
OCCLUDED = 1
OUTSIDE = 2
FLAG_BITS = OCCLUDED | OUTSIDE

#: Truth columns of every dataset (planar targets add ``H_ij``).
BASE_COLUMNS = ["frame", "t_s", *[f"cam2world_{i}{j}" for i in range(3) for j in range(4)],
                *[f"obj2cam_{i}{j}" for i in range(3) for j in range(4)],
                "occluded_fraction", "inview_fraction", "visible_fraction",
                "flag_occluded_half", "flag_out_of_view_half"]
H_COLUMNS = [f"H_{i}{j}" for i in range(3) for j in range(3)]

#: Top-level manifest fields and their JSON types.
MANIFEST_FIELDS = {
    "format": str, "format_version": int, "generator": dict, "scenario": str, "spec": dict,
    "seed": int, "frames": int, "fps": (int, float), "camera": dict, "stereo": (dict, type(None)),
    "target": dict, "reference": dict, "truth": dict, "files": dict,
}


def frame_name(index):
    """File name of frame ``index`` (``000123.png``)."""
    return f"{index:06d}.png"


def truth_units(columns):
    """Unit of each truth column (for the manifest and reports)."""
    units = {}
    for c in columns:
        if c == "frame":
            units[c] = "index"
        elif c == "t_s":
            units[c] = "s"
        elif c.startswith(("cam2world_", "obj2cam_")):
            units[c] = "m" if c.endswith("3") else "1"
        elif c.startswith("H_"):
            units[c] = "px (desired -> current, H_22 = 1)"
        elif c.endswith("_fraction"):
            units[c] = "fraction of contour samples (of points for point targets)"
        elif c.startswith(("flag_",)) or "visible" in c:
            units[c] = "bool"
        elif "_z" in c:
            units[c] = "m (depth along the optical axis)"
        else:
            units[c] = "px"
    return units


# ---------------------------------------------------------------------- limits
# What a manifest may claim, checked when it is read: before any list of names is
# built or any file is opened, so an absurd count is refused at once.

# The numbers are stated once, in vsreplay.limits (what is read may be larger than what
# vsreplay generates: datasets made elsewhere).
MAX_FRAMES = limits.READ_MAX_FRAMES
MAX_IMAGE_SIDE = limits.READ_MAX_IMAGE_SIDE
MAX_CONTOUR_SAMPLES = limits.READ_MAX_CONTOUR_SAMPLES
MAX_POINTS = limits.MAX_POINTS
MAX_MANIFEST_BYTES = limits.MAX_MANIFEST_BYTES
PNG_MAX_EXPANSION = limits.PNG_MAX_EXPANSION
PNG_SLACK_BYTES = limits.PNG_SLACK_BYTES

#: PNG colour types (IHDR) of the frames, by ``camera.color``; masks are gray.
PNG_COLOR_TYPES = {"gray": 0, "rgb": 2}
#: Channels of a decoded frame, by ``camera.color``.
CHANNELS = {"gray": 1, "rgb": 3}

#: The contour arrays (``.npy``, little-endian, C order, never pickled) and their dtypes.
CONTOUR_DTYPES = {"contours/samples_obj.npy": "<f8", "contours/uv.npy": "<f8",
                  "contours/flags.npy": "|u1", "contours/reference_uv.npy": "<f8"}


def pose_columns(table, prefix="cam2world"):
    """Poses ``(K, 4, 4)`` from the columns ``{prefix}_ij`` (i < 3, j < 4) of a table; the
    last row is ``0 0 0 1``. KeyError if a column is missing."""
    P = np.tile(np.eye(4), (len(table), 1, 1))
    for i in range(3):
        for j in range(4):
            P[:, i, j] = table[f"{prefix}_{i}{j}"].to_numpy(dtype=np.float64)
    return P
