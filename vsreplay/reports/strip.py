"""The run report's frame strip: crops of a few frames with the true and tracked contours."""

import base64
from pathlib import Path

import cv2
import numpy as np

from vsreplay.dataset import OCCLUDED, OUTSIDE
from vsreplay.errors import VsreplayError
from vsreplay.fileio import sha256_file
from vsreplay.reports.figures import TRUTH_HIDDEN, TRUTH_VISIBLE
from vsreplay.reports.runs import is_recording

STRIP_FRAMES = 6
THUMB_WIDTH = 480  # px: width of the frame crops


def _hex_rgb(color):
    c = color.lstrip("#")
    return tuple(int(c[i:i + 2], 16) for i in (0, 2, 4))


def frame_strip(d):
    """``(thumbnails, note)``: frames with the truth and each tracker's contour drawn."""
    from vsreplay.dataset import open_dataset

    path = d.info.get("path")
    if not path:
        return [], "frames not shown: run.json has no dataset path"
    if is_recording(d):
        return _strip_recording(d, path)
    try:
        ds = open_dataset(path)
        sha = d.info.get("manifest_sha256")
        if sha and sha256_file(Path(path) / "manifest.json") != sha:
            return [], (f"frames not shown: the dataset at {path} is not the one scored "
                        f"(its manifest.json sha256 differs from run.json's)")
        uv, flags = ds.contours()
        T = ds.n_frames
        if T == 0:
            return [], "frames not shown: the dataset has no frames"
        ks = sorted({int(k) for k in np.linspace(0, T - 1, min(STRIP_FRAMES, T)).round()})
        thumbs = []
        for k in ks:
            frame = next(ds.frames(k, k + 1))
            img, zoom = _thumbnail(frame.image, np.asarray(uv[k]), np.asarray(flags[k]),
                                   d.runs, k)
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 90])
            if not ok:
                raise VsreplayError("JPEG encoding failed")
            occ = frame.truth.get("occluded_fraction")
            thumbs.append({
                "frame": k, "time_s": frame.time_s, "zoom": zoom,
                "occluded": None if occ is None or not np.isfinite(occ) else 100.0 * occ,
                "src": "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode(),
                "states": [s for r in d.runs if (s := _state(r, k))["state"]],
            })
    except (VsreplayError, OSError, StopIteration, IndexError) as e:
        return [], f"frames not shown: {e}"
    notes = [f"{r.label}: contour not drawn ({r.contours_note})" for r in d.runs
             if r.contours_note]
    return thumbs, "; ".join(notes) or None


def _strip_recording(d, path):
    """The thumbnails of a recording's runs: each tracker's contour, and the corner file's
    quadrilateral (green) where there is one."""
    from vsreplay.dataset import ImageFolder

    corners = d.info.get("corners_file")
    try:
        if corners and d.info.get("corners_sha256") and \
                sha256_file(corners) != d.info["corners_sha256"]:
            corners = None  # changed since the run: not the truth it was scored on
        folder = ImageFolder(path, corners=corners or None)
        T = len(folder)
        ks = sorted({int(k) for k in np.linspace(0, T - 1, min(STRIP_FRAMES, T)).round()})
        thumbs = []
        for k in ks:
            frame = next(folder.frames(k, k + 1))
            quad = folder.corners[k] if folder.corners is not None else np.zeros((0, 2))
            img, zoom = _thumbnail(frame.image, quad, np.zeros(len(quad), np.uint8),
                                   d.runs, k)
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(img, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 90])
            if not ok:
                raise VsreplayError("JPEG encoding failed")
            thumbs.append({
                "frame": k, "time_s": frame.time_s, "zoom": zoom, "occluded": None,
                "src": "data:image/jpeg;base64," + base64.b64encode(buf.tobytes()).decode(),
                "states": [s for r in d.runs if (s := _state(r, k))["state"]]})
    except (VsreplayError, OSError, StopIteration, IndexError) as e:
        return [], f"frames not shown: {e}"
    note = "the recording's frames: each tracker's contour" + (
        ", the corner file's quadrilateral in green" if folder.corners is not None else
        " (no corner file: no truth drawn)")
    return thumbs, note


def _run_contour(r, k):
    if r.contours is None or k >= len(r.contours):
        return None
    c = np.asarray(r.contours[k], dtype=np.float64)
    c = c[np.all(np.isfinite(c), axis=1)]
    return c if len(c) >= 2 else None


def _crop_box(shape, truth_uv, flags, contours):
    """A crop around the target and the tracked contours, 4:3 where the image allows:
    ``((x0, y0, x1, y1) integer px, (w, h) unrounded size)``."""
    H, W = shape[:2]
    pts = [truth_uv[(flags & OUTSIDE) == 0]] + [c for c in contours if c is not None]
    pts = np.concatenate([p for p in pts if len(p)]) if any(len(p) for p in pts) else None
    if pts is None:
        return (0, 0, W, H), (float(W), float(H))
    pts = np.clip(pts, [0, 0], [W - 1, H - 1])
    (x0, y0), (x1, y1) = pts.min(axis=0), pts.max(axis=0)
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    w = max(x1 - x0, 16.0) * 1.3 + 16
    h = max(y1 - y0, 16.0) * 1.3 + 16
    w, h = max(w, h * 4 / 3), max(h, w * 3 / 4)
    w, h = min(w, W), min(h, H)
    x0 = round(min(max(cx - w / 2, 0), W - w))
    y0 = round(min(max(cy - h / 2, 0), H - h))
    return (x0, y0, min(x0 + round(w), W), min(y0 + round(h), H)), (w, h)


def _thumbnail(image, truth_uv, flags, runs, k):
    """The frame cropped around the target: the true contour as a translucent band
    (green visible, red hidden), each tracker's contour as a 2 px line over it."""
    contours = [_run_contour(r, k) for r in runs]
    (x0, y0, x1, y1), (w, h) = _crop_box(image.shape, truth_uv, flags, contours)
    crop = image[y0:y1, x0:x1]
    scale = min(THUMB_WIDTH / w, 3.0)
    size = (round(w * scale), round(h * scale))  # the aspect ratio of the unrounded box
    img = cv2.resize(crop if crop.ndim == 3 else cv2.cvtColor(crop, cv2.COLOR_GRAY2RGB), size,
                     interpolation=cv2.INTER_AREA if scale < 1 else cv2.INTER_LINEAR)
    img = np.ascontiguousarray(img)
    offset = np.array([x0, y0], dtype=np.float64)
    s = np.array([size[0] / crop.shape[1], size[1] / crop.shape[0]])

    def to_px(uv):
        return np.round(((uv - offset + 0.5) * s - 0.5) * 16).astype(np.int32)

    band = img.copy()
    pts = to_px(truth_uv)
    for p, q, f in zip(pts, np.roll(pts, -1, axis=0), flags, strict=True):
        if not f & OUTSIDE:
            cv2.line(band, tuple(map(int, p)), tuple(map(int, q)),
                     _hex_rgb(TRUTH_HIDDEN if f & OCCLUDED else TRUTH_VISIBLE), 6,
                     cv2.LINE_AA, shift=4)
    img = cv2.addWeighted(band, 0.6, img, 0.4, 0.0)
    for r, c in zip(runs, contours, strict=True):
        if c is not None:
            cv2.polylines(img, [to_px(c).reshape(-1, 1, 2)], True, _hex_rgb(r.color), 2,
                          cv2.LINE_AA, shift=4)
    full = (x0, y0, x1, y1) == (0, 0, image.shape[1], image.shape[0])
    return img, None if full else scale


def _state(r, k):
    rows = r.df[r.df["frame"] == k]
    state = ""
    if r.contours is None or k >= len(r.contours) or not np.isfinite(r.contours[k]).any():
        state = "no contour"
    if len(rows):
        row = rows.iloc[0]
        if row.get("event") == "skip":
            state = "skipped"
        elif bool(row.get("failure", False)):
            state = "failed"
        elif row.get("status") == "lost":
            state = "reports lost"
        elif row.get("event") == "init":
            state = "re-initialised" if k > 0 else ""
    return {"label": r.label, "color": r.color, "state": state}
