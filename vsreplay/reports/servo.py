"""The servo part of the HTML report: a table of runs and, per run, the feature errors and
the screw against time (mm/s, deg/s), the image-plane trajectories inside the image border,
the 3-D camera path against the straight line, and the joints against their limits; for a
measuring source (noise, rendered + tracker) the tracking error, occlusion and in-view
fractions against time, the measured-minus-true features, and (rendered) a strip of frames
with the true and the tracked contour. Runs of one scenario are compared as the seed paper
plots them: feature error norms and speeds against time per law, image trajectories and
camera paths."""

import base64
from pathlib import Path

import cv2
import numpy as np
from matplotlib.figure import Figure

from vsreplay.reports.figures import (
    MISSING,
    REFERENCE,
    inline_svg,
    mpl_text,
    series_color,
    style_axes,
)
from vsreplay.servo import metrics as servo_metrics

#: The servo table, in two parts (metric, header): one table of 16 columns does not fit a
#: screen.
COLUMN_GROUPS = (
    ("outcome", (
        ("converged", "converged"), ("steps_to_converge", "steps to converge"),
        ("final_position_error_mm", "final position error"),
        ("final_orientation_error_deg", "final orientation error"),
        ("path_length_ratio", "camera path ratio"), ("max_path_deviation_mm", "path deviation"),
        ("peak_linear_speed_mm_s", "peak speed"),
        ("peak_angular_speed_deg_s", "peak rotation speed"))),
    ("image, joints and measurement", (
        ("centroid_max_deviation_px", "centroid deviation"),
        ("min_border_margin_px", "border margin"), ("steps_out_of_view", "steps out of view"),
        ("min_joint_margin", "joint margin"),
        ("tracking_error_median_px", "tracking error (median)"),
        ("steps_lost", "steps lost"), ("steps_partly_occluded", "steps partly occluded"),
        ("steps_partly_out_of_view", "steps partly out of view"))),
)
COLUMNS = tuple(c for _, group in COLUMN_GROUPS for c in group)
#: A speed curve is drawn on an axis clipped at this many times its 99th percentile when its
#: peak is beyond (one transient would flatten every other curve); the peak is written.
CLIP_FACTOR = 3.0
STRIP_FRAMES = 5


def _fmt(value):
    if value is None:
        return MISSING
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, int):
        return str(value)
    return f"{value:.3g}" if abs(value) < 1e4 else f"{value:.0f}"


def _cols(df, prefix, suffix=""):
    names = sorted((c for c in df.columns if c.startswith(prefix) and c.endswith(suffix)
                    and c[len(prefix):len(c) - len(suffix)].isdigit()),
                   key=lambda c: int(c[len(prefix):len(c) - len(suffix)]))
    return names


def _time_figure(run, df, prefix):
    t = df["t_s"].to_numpy()
    fig = Figure(figsize=(11.5, 3.3), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3)
    names = feature_names(run, len(_cols(df, "e")))
    for c, name in zip(_cols(df, "e"), names, strict=True):
        ax1.plot(t, df[c], lw=1.1, label=mpl_text(name))
    ax1.set(xlabel="time (s)", ylabel=f"feature error ({mpl_text(run['law'].get('units', ''))})",
            title="feature errors e = s - s*")
    if len(_cols(df, "e")) <= 10:
        ax1.legend(fontsize=7, ncols=2)
    # the last row is the final state: no screw was applied from it
    tv = t[:-1] if len(t) > 1 else t
    lin = df[["vx_m_s", "vy_m_s", "vz_m_s"]].to_numpy()[:len(tv)] * 1e3
    ang = np.rad2deg(df[["wx_rad_s", "wy_rad_s", "wz_rad_s"]].to_numpy()[:len(tv)])
    for i, n in enumerate("xyz"):
        ax2.plot(tv, lin[:, i], lw=1.1, label=f"v{n}")
        ax3.plot(tv, ang[:, i], lw=1.1, label=f"ω{n}")
    ax2.set(xlabel="time (s)", ylabel="linear speed (mm/s)", title="camera screw, translation")
    ax3.set(xlabel="time (s)", ylabel="angular speed (deg/s)", title="camera screw, rotation")
    _clip(ax2, tv, lin, "mm/s")
    _clip(ax3, tv, ang, "deg/s")
    for ax in (ax1, ax2, ax3):
        style_axes(ax)
    ax2.legend(fontsize=8)
    ax3.legend(fontsize=8)
    return inline_svg(fig, prefix)


def feature_names(run, k):
    """The names of a run's ``k`` features (run.json ``law.features``; else e0, e1, ...)."""
    names = run.get("law", {}).get("features")
    if isinstance(names, list) and len(names) == k and all(isinstance(n, str) for n in names):
        return names
    return [f"e{i}" for i in range(k)]


def _clip(ax, t, values, unit):
    """Clip the y axis at :data:`CLIP_FACTOR` x the 99th percentile of ``|values|`` when
    its peak is beyond, and say so on the axis."""
    v = np.abs(np.asarray(values, dtype=np.float64))
    v = v[np.isfinite(v)]
    if not len(v):
        return
    p99, peak = float(np.percentile(v, 99)), float(v.max())
    if p99 <= 0 or peak <= CLIP_FACTOR * p99:
        return
    lim = CLIP_FACTOR * p99
    ax.set_ylim(-1.05 * lim, 1.05 * lim)
    flat = np.abs(np.asarray(values, dtype=np.float64)).reshape(len(t), -1)
    k = int(np.nanargmax(np.nanmax(flat, axis=1)))
    ax.text(0.99, 0.02, f"axis clipped: peak {peak:.3g} {unit} at t = {t[k]:.2f} s",
            transform=ax.transAxes, ha="right", va="bottom", fontsize=7, color="0.3")


def _space_figure(run, df, prefix):
    fig = Figure(figsize=(11.5, 4.6), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    cam = run["camera"]
    w, h = cam["width"], cam["height"]
    ax.add_patch(_rect(w, h))
    us, vs = _cols(df, "p", "_u"), _cols(df, "p", "_v")
    for i, (cu, cv) in enumerate(zip(us, vs, strict=True)):
        u, v = df[cu].to_numpy(), df[cv].to_numpy()
        color = series_color(i) if len(us) <= 12 else series_color(0)
        ax.plot(u, v, lw=1.0, color=color)
        ax.plot(u[0], v[0], "o", ms=4, color=color)
        ax.plot(u[-1], v[-1], "x", ms=6, color=color)
    ax.plot(df["centroid_u"], df["centroid_v"], "--", lw=1.0, color="0.3", label="centroid")
    ax.set(xlim=(-0.1 * w, 1.1 * w), ylim=(1.1 * h, -0.1 * h), aspect="equal",
           xlabel="u (px)", ylabel="v (px)", title="image trajectories (o start, x end)")
    ax.legend(fontsize=8, loc="lower right")
    style_axes(ax)
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    p = df[["cam2world_03", "cam2world_13", "cam2world_23"]].to_numpy() * 1e3
    goal = np.asarray(run["desired_cam2world"])[:3, 3] * 1e3
    ax3.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.4, label="camera path")
    ax3.plot([p[0, 0], goal[0]], [p[0, 1], goal[1]], [p[0, 2], goal[2]], "--", color="0.4",
             label="straight line")
    ax3.scatter([0], [0], [0], marker="*", s=60, color=REFERENCE, label="target")
    ax3.set(xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)",
            title="camera centre in the target frame")
    ax3.legend(fontsize=8)
    return inline_svg(fig, prefix)


def _rect(w, h):
    from matplotlib.patches import Rectangle

    return Rectangle((-0.5, -0.5), w, h, fill=False, lw=1.2, ec="0.2")


def _joints_figure(run, df, prefix):
    qs = _cols(df, "q")
    lim = run.get("joint_limits")
    if not qs or not lim:
        return None
    qmin, qmax = np.asarray(lim["q_min"]), np.asarray(lim["q_max"])
    fig = Figure(figsize=(11.5, 2.8), layout="constrained")
    ax = fig.add_subplot()
    t = df["t_s"].to_numpy()
    names = run.get("joint_names") or qs
    for i, c in enumerate(qs):
        ax.plot(t, (df[c].to_numpy() - qmin[i]) / (qmax[i] - qmin[i]), lw=1.2,
                label=mpl_text(names[i]))
    ax.axhline(0.0, color=REFERENCE, lw=1)
    ax.axhline(1.0, color=REFERENCE, lw=1)
    ax.set(xlabel="time (s)", ylabel="joint position (fraction of range)", ylim=(-0.05, 1.05),
           title="joints against their limits (red)")
    ax.legend(fontsize=8, ncols=min(len(qs), 6))
    style_axes(ax)
    return inline_svg(fig, prefix)


def _measured_figure(run, df, prefix):
    """Tracking error, occlusion and in-view fractions, and s - s_true against time; None
    for a run without a measuring source."""
    if run.get("source") == "truth" or ("src_tracking_error_px" not in df.columns
                                         and not _cols(df, "s_true")):
        return None
    t = df["t_s"].to_numpy()
    fig = Figure(figsize=(11.5, 3.3), layout="constrained")
    ax1, ax2 = fig.subplots(1, 2)
    if "src_tracking_error_px" in df.columns:
        err = df["src_tracking_error_px"].to_numpy()
        ax1.plot(t, np.where(np.isfinite(err), err, np.nan), lw=1.1, color=REFERENCE,
                 label="tracking error")
        ax1.set(xlabel="time (s)", ylabel="px", title="tracking error along the servo path")
        axf = ax1.twinx()
        for col, label, color in (("src_occluded_fraction", "occluded", "0.5"),
                                  ("src_inview_fraction", "in view", "#2ca02c")):
            if col in df.columns:
                axf.plot(t, df[col], lw=0.9, ls="--", color=color, label=f"{label} fraction")
        axf.set(ylim=(-0.02, 1.05), ylabel="fraction of the outline")
        lost = df.get("src_tracker_lost")
        if lost is not None and np.nansum(lost) > 0:
            ax1.plot(t[lost.to_numpy() > 0], np.zeros(int(np.nansum(lost))), "|", ms=10,
                     color="k", label="lost")
        h1, l1 = ax1.get_legend_handles_labels()
        h2, l2 = axf.get_legend_handles_labels()
        ax1.legend(h1 + h2, l1 + l2, fontsize=7)
    for i, (c, ct) in enumerate(zip(_cols(df, "s"), _cols(df, "s_true"), strict=False)):
        ax2.plot(t, df[c] - df[ct], lw=1.0, label=f"s{i}")
    ax2.set(xlabel="time (s)", ylabel=f"({mpl_text(run['law'].get('units', ''))})",
            title="measured minus true features")
    if _cols(df, "s_true"):
        ax2.legend(fontsize=7, ncols=2)
    for ax in (ax1, ax2):
        style_axes(ax)
    return inline_svg(fig, prefix)


def _frame_strip(folder, df):
    """Thumbnails (JPEG data URIs) of a few rendered steps with the true outline (green)
    and the tracked one (red); [] when the run has no rendered frames."""
    from vsreplay.dataset import open_dataset
    from vsreplay.errors import VsreplayError

    if folder is None or not (Path(folder) / "frames" / "manifest.json").is_file():
        return []
    try:
        ds = open_dataset(Path(folder) / "frames")
        uv, _ = ds.contours()
        tracked_path = Path(folder) / "tracked_contours.npy"
        tracked = np.load(tracked_path, allow_pickle=False) if tracked_path.is_file() else None
        T = ds.n_frames
        ks = sorted({int(k) for k in np.linspace(0, T - 1, min(STRIP_FRAMES, T)).round()})
        out = []
        for k in ks:
            frame = next(ds.frames(k, k + 1))
            img = frame.image if frame.image.ndim == 3 else cv2.cvtColor(frame.image,
                                                                         cv2.COLOR_GRAY2RGB)
            img = np.ascontiguousarray(img)
            _poly(img, np.asarray(uv[k]), (40, 200, 60))
            if tracked is not None and k < len(tracked):
                _poly(img, tracked[k], (230, 40, 40))
            small = cv2.resize(img, (img.shape[1] * 220 // img.shape[0], 220),
                               interpolation=cv2.INTER_AREA)
            ok, buf = cv2.imencode(".jpg", cv2.cvtColor(small, cv2.COLOR_RGB2BGR),
                                   [cv2.IMWRITE_JPEG_QUALITY, 88])
            if ok:
                occ = float(df["src_occluded_fraction"].iloc[k]) \
                    if "src_occluded_fraction" in df.columns and k < len(df) else np.nan
                out.append({"step": k, "time_s": frame.time_s,
                            "occluded": None if not np.isfinite(occ) else 100.0 * occ,
                            "src": "data:image/jpeg;base64,"
                                   + base64.b64encode(buf.tobytes()).decode()})
        return out
    except (VsreplayError, OSError, StopIteration, IndexError, ValueError):
        return []


def _poly(img, uv, color):
    ok = np.all(np.isfinite(uv), axis=1)
    if ok.sum() < 2:
        return
    pts = np.round(uv[ok] * 4).astype(np.int32).reshape(-1, 1, 2)
    cv2.polylines(img, [pts], True, color, 2, cv2.LINE_AA, shift=2)


def _law_comparison_figure(loaded, prefix):
    """The seed paper's plots of a scenario: ‖e‖ / ‖e(0)‖ (log) and the camera's linear and
    angular speeds against time, one colour per run."""
    fig = Figure(figsize=(11.5, 3.3), layout="constrained")
    ax1, ax2, ax3 = fig.subplots(1, 3)
    for i, (run, df) in enumerate(loaded):
        color, label = series_color(i), mpl_text(run["name"])
        t, en = df["t_s"].to_numpy(), df["error_norm"].to_numpy()
        e0 = en[0] if np.isfinite(en[0]) and en[0] > 0 else 1.0
        ax1.semilogy(t, en / e0, lw=1.2, color=color, label=label)
        n = max(len(t) - 1, 1)  # the last row is the final state: no screw applied from it
        v = df[["vx_m_s", "vy_m_s", "vz_m_s"]].to_numpy()[:n]
        w = df[["wx_rad_s", "wy_rad_s", "wz_rad_s"]].to_numpy()[:n]
        ax2.plot(t[:n], 1e3 * np.linalg.norm(v, axis=1), lw=1.1, color=color, label=label)
        ax3.plot(t[:n], np.rad2deg(np.linalg.norm(w, axis=1)), lw=1.1, color=color,
                 label=label)
    ax1.set(xlabel="time (s)", ylabel="‖e‖ / ‖e(0)‖", title="feature error norm")
    ax2.set(xlabel="time (s)", ylabel="mm/s", title="camera linear speed")
    ax3.set(xlabel="time (s)", ylabel="deg/s", title="camera angular speed")
    for ax, unit in ((ax2, "mm/s"), (ax3, "deg/s")):
        lines = [ln.get_ydata() for ln in ax.get_lines()]
        times = [ln.get_xdata() for ln in ax.get_lines()]
        if lines:
            _clip(ax, np.concatenate(times), np.concatenate(lines), unit)
    for ax in (ax1, ax2, ax3):
        style_axes(ax)
    ax1.legend(fontsize=7)
    return inline_svg(fig, prefix)


def _comparison_figure(loaded, prefix):
    if len(loaded) < 2:
        return None
    fig = Figure(figsize=(11.5, 4.4), layout="constrained")
    ax = fig.add_subplot(1, 2, 1)
    w, h = loaded[0][0]["camera"]["width"], loaded[0][0]["camera"]["height"]
    ax.add_patch(_rect(w, h))
    ax3 = fig.add_subplot(1, 2, 2, projection="3d")
    for i, (run, df) in enumerate(loaded):
        color = series_color(i)
        for j, (cu, cv) in enumerate(zip(_cols(df, "p", "_u"), _cols(df, "p", "_v"),
                                         strict=True)):
            ax.plot(df[cu], df[cv], lw=0.9, color=color, label=mpl_text(run["name"]) if j == 0
                    else None)
        p = df[["cam2world_03", "cam2world_13", "cam2world_23"]].to_numpy() * 1e3
        ax3.plot(p[:, 0], p[:, 1], p[:, 2], lw=1.3, color=color, label=mpl_text(run["name"]))
    ax.set(xlim=(-0.1 * w, 1.1 * w), ylim=(1.1 * h, -0.1 * h), aspect="equal",
           xlabel="u (px)", ylabel="v (px)", title="image trajectories")
    ax.legend(fontsize=7)
    style_axes(ax)
    ax3.set(xlabel="x (mm)", ylabel="y (mm)", zlabel="z (mm)", title="camera paths")
    return inline_svg(fig, prefix)


def servo_context(loaded, folders=None, report_dir=None, progress=None):
    """Template variables of the servo section for ``[(run dict, steps DataFrame), ...]``.

    Parameters
    ----------
    loaded : list of (dict, DataFrame)
    folders : list of Path, optional
        The run folders (for rendered frames and recordings).
    report_dir : Path, optional
        Folder of the report file: links to the runs' recordings are relative to it.
    progress : callable, optional
        Called with 1 as each run's figures are drawn.
    """
    folders = list(folders) if folders is not None else [None] * len(loaded)
    rows = []
    for i, ((run, df), folder) in enumerate(zip(loaded, folders, strict=True)):
        s = {k: v.get("value") for k, v in run.get("summary", {}).items()}
        control = run.get("spec", {}).get("control", {})
        if progress is not None:
            progress(1)
        rows.append({
            "id": f"servo{i}", "name": run.get("name", "?"), "color": series_color(i),
            "gain": control.get("gain"), "dt_s": control.get("dt_s"),
            "source_parameters": _source_parameters(run),
            "groups": [[_fmt(s.get(m)) for m, _ in group] for _, group in COLUMN_GROUPS],
            "description": run.get("spec", {}).get("description", ""),
            "law": run["law"]["name"], "reference": run["law"].get("reference", ""),
            "interaction": run["law"].get("interaction", ""), "source": run.get("source"),
            "robot": run.get("robot"), "stop": run.get("stop_reason"),
            "steps": s.get("steps"), "cells": [_fmt(s.get(m)) for m, _ in COLUMNS],
            "time_svg": _time_figure(run, df, f"s{i}t"),
            "space_svg": _space_figure(run, df, f"s{i}s"),
            "joints_svg": _joints_figure(run, df, f"s{i}j"),
            "measured_svg": _measured_figure(run, df, f"s{i}m"),
            "strip": _frame_strip(folder, df),
            "recording": _recording_link(folder, report_dir),
        })
    columns = [{"metric": m, "header": h, "unit": servo_metrics.UNITS.get(m, "")}
               for m, h in COLUMNS]
    tables = [{"title": title, "columns": [{"metric": m, "header": h,
                                            "unit": servo_metrics.UNITS.get(m, "")}
                                           for m, h in group]}
              for title, group in COLUMN_GROUPS]
    groups = {}
    for run, df in loaded:
        groups.setdefault(run.get("spec", {}).get("scenario", "?"), []).append((run, df))
    comparisons = [{"scenario": name, "svg": _comparison_figure(items, f"scmp{i}"),
                    "laws_svg": _law_comparison_figure(items, f"slaw{i}")}
                   for i, (name, items) in enumerate(groups.items()) if len(items) > 1]
    return {"runs": rows, "columns": columns, "tables": tables, "comparisons": comparisons,
            "versions": sorted({str(r.get("servo_metric_version")) for r, _ in loaded})}


def _source_parameters(run):
    """A few words on what the source was set to: the noise model's sigma and dropout, the
    replay error model's run, the rendered source's tracker."""
    source = str(run.get("source", ""))
    spec = run.get("spec", {})
    if source.startswith("noise:"):
        n = spec.get("noise", {})
        return f"σ {n.get('sigma_px')} px, dropout {n.get('dropout')}"
    if source.startswith("replay:"):
        model = run.get("error_model") or {}
        return f"fitted on {model.get('frames', '?')} frames of {model.get('tracker', '?')}"
    if source.startswith("rendered"):
        return f"tracker {source.split(':', 1)[1] if ':' in source else 'default'}"
    return ""


def _recording_link(folder, report_dir):
    """Relative link from the report to the run's ``recording.rrd``, or None."""
    import os

    if folder is None or not (Path(folder) / "recording.rrd").is_file():
        return None
    target = (Path(folder) / "recording.rrd").resolve()
    base = Path(report_dir).resolve() if report_dir is not None else Path.cwd()
    return Path(os.path.relpath(target, base)).as_posix()
