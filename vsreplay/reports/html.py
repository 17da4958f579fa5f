"""The HTML report: one self-contained offline file comparing trackers on datasets.

:func:`write_report` reads run folders (see :mod:`vsreplay.replay.scoring`) and writes
one HTML file with no external resource: figures are inline SVG drawn by matplotlib
(text kept as text), frames are base64 JPEG. It holds

* a scorecard (rows: trackers, columns grouped by dataset) of the key metrics;
* per dataset: contour error against frame with the occluded fraction shaded and the
  failures marked, precision curves, median time per stage, a strip of frames with the
  true contour and every tracker's contour drawn on them, and (collapsed) every summary
  metric and the error by occlusion bin;
* the metric spec version, the datasets' scenario and seed and the tracker
  configurations.

Every string read from the runs (tracker names, scenario names, paths, configuration
values) is escaped by jinja2's autoescaping; a Content-Security-Policy forbids any
script and any network fetch.
"""

import datetime as _dt
import json
import math
import os
from pathlib import Path

import jinja2
from markupsafe import Markup

from vsreplay.errors import InputError
from vsreplay.outputs import DestinationLock, check_destination, write_file_atomic
from vsreplay.replay import metrics
from vsreplay.reports.figures import (
    MISSING,
    TRUTH_HIDDEN,
    TRUTH_VISIBLE,
)
from vsreplay.reports.run_figures import (
    PRECISION_MAX_PX,
    error_figure,
    precision_figure,
    timing_figure,
)
from vsreplay.reports.runs import group_runs, is_recording, load_run
from vsreplay.reports.servo import servo_context
from vsreplay.reports.strip import frame_strip
from vsreplay.reports.sweep import sweep_context

__all__ = ["SCORECARD", "build_report", "format_metric", "write_report"]

#: The scorecard columns: (summary metric, header, unit shown, format, better).
#: ``format`` turns the run.json value into the printed text; ``better`` is "low"
#: or "high" (the best value of a dataset is shown in bold).
SCORECARD = (
    ("contour_error_mean_px", "contour error mean", "px", "{:.3f}", "low"),
    ("corner_rms_mean_px", "corner RMS mean", "px", "{:.3f}", "low"),
    ("precision_at_2px", "P@2 px", "% of scored frames", "pct", "high"),
    ("precision_at_5px", "P@5 px", "% of scored frames", "pct", "high"),
    ("failures_per_100_frames", "failures", "per 100 frames", "{:.2f}", "low"),
    ("time_median_ms", "median time", "ms/frame", "{:.2f}", "low"),
    ("fps", "throughput", "frames/s", "{:.1f}", "high"),
)
_FORMATS = {m: fmt for m, _, _, fmt, _ in SCORECARD}

_TEMPLATE = "report.html.j2"  # package data: vsreplay/reports/templates/


def format_metric(name, value):
    """The text the report prints for summary metric ``name`` of value ``value``.

    Scorecard metrics use their column's format (precisions as percentages with one
    decimal); others 4 significant digits; None or NaN prints as an em dash.
    """
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return MISSING if value is None or not isinstance(value, str) else value
    if not math.isfinite(value):
        return MISSING
    fmt = _FORMATS.get(name)
    if fmt == "pct":
        return f"{100.0 * value:.1f}"
    if fmt is not None:
        return fmt.format(value)
    if isinstance(value, int):
        return str(value)
    return f"{value:.4g}"


# --------------------------------------------------------------------------- tables


def _value(r, metric):
    v = r.run["summary"].get(metric, {}).get("value")
    if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
        return None
    return float(v)


def _scorecard(datasets, order):
    header = [{"label": d.label, "span": len(SCORECARD)} for d in datasets]
    columns = [{"header": h, "unit": u, "metric": m} for m, h, u, _, _ in SCORECARD]
    best = {}
    for d in datasets:
        for m, _, _, _, better in SCORECARD:
            vals = [v for r in d.runs if (v := _value(r, m)) is not None]
            if len(d.runs) > 1 and vals:
                best[(d.key, m)] = min(vals) if better == "low" else max(vals)
    rows = []
    for label in order:
        cells = []
        color = None
        for d in datasets:
            r = next((r for r in d.runs if r.label == label), None)
            for m, *_ in SCORECARD:
                if r is None:
                    cells.append({"text": "", "best": False, "title": "not run"})
                    continue
                color = r.color
                v = _value(r, m)
                cells.append({"text": format_metric(m, v), "title": f"{m} = {v!r}",
                              "best": v is not None and best.get((d.key, m)) == v})
        rows.append({"label": label, "color": color, "cells": cells})
    return {"datasets": header, "columns": columns, "rows": rows}


def _all_metrics(d):
    names = []
    for r in d.runs:
        for k in r.run["summary"]:
            if k not in names:
                names.append(k)
    known = [k for k in metrics.UNITS if k in names]
    names = known + [k for k in names if k not in metrics.UNITS]
    rows = []
    for k in names:
        unit = next((r.run["summary"][k].get("unit") for r in d.runs
                     if k in r.run["summary"]), "")
        rows.append({"metric": k, "unit": unit or metrics.UNITS.get(k, ""),
                     "cells": [_raw(r.run["summary"].get(k, {}).get("value"))
                               for r in d.runs]})
    return rows


def _occlusion_table(d):
    """Error and failure rate per occluded-fraction bin: ``{"bins": [...], "rows": [...]}``
    (rows: trackers; cells: error mean px, failure %, frames)."""
    bins = []
    for r in d.runs:
        for b in r.run.get("occlusion_bins") or []:
            key = (b.get("occluded_from"), b.get("occluded_to"))
            if key not in bins:
                bins.append(key)
    rows = []
    for r in d.runs:
        by_bin = {(b.get("occluded_from"), b.get("occluded_to")): b
                  for b in r.run.get("occlusion_bins") or []}
        cells = []
        for key in bins:
            b = by_bin.get(key, {})
            fr = b.get("failure_rate")
            cells.append({"frames": b.get("frames", MISSING),
                          "error": _raw(b.get("contour_error_mean_px")),
                          "fail": MISSING if fr is None else f"{100.0 * fr:.0f}"})
        rows.append({"label": r.label, "color": r.color, "cells": cells})
    labels = [f"{100 * lo:.0f}–{100 * hi:.0f}" if isinstance(lo, int | float)
              and isinstance(hi, int | float) else f"{lo}–{hi}" for lo, hi in bins]
    return {"bins": labels, "rows": rows} if bins else None


def _raw(value):
    """A run.json value as the tables of all metrics print it (4 significant digits)."""
    if value is None or isinstance(value, bool) or not isinstance(value, int | float):
        return MISSING if value is None else str(value)
    if not math.isfinite(value):
        return MISSING
    return str(value) if isinstance(value, int) else f"{value:.4g}"


def _configs(runs, datasets):
    """One entry per tracker label and configuration, with the datasets it ran on."""
    out = []
    for r in runs:
        cfg = r.run.get("tracker", {}).get("config", {})
        key = (r.label, json.dumps(cfg, sort_keys=True, default=str))
        ds = next(d.label for d in datasets if d.key == r.dataset_key)
        for c in out:
            if c["key"] == key:
                c["datasets"].append(ds)
                break
        else:
            out.append({"key": key, "label": r.label, "color": r.color, "datasets": [ds],
                        "rows": _config_rows(cfg)})
    return out


def _config_rows(cfg):
    if not isinstance(cfg, dict):
        return [{"key": "(config)", "value": json.dumps(cfg, default=str)}]
    return [{"key": str(k), "value": v if isinstance(v, str) else json.dumps(v, default=str)}
            for k, v in cfg.items()]


# --------------------------------------------------------------------------- page


def build_report(run_dirs, title=None, report_dir=None, progress=None):
    """The report's HTML text (see :func:`write_report`); links are relative to
    ``report_dir`` (default: the working folder). Sweep folders among ``run_dirs`` get a
    sweep section each (alone: a sweep report)."""
    from vsreplay.sweeps.run import is_sweep

    if isinstance(run_dirs, str | os.PathLike):
        run_dirs = [run_dirs]
    run_dirs = list(run_dirs)
    sweeps = [_sweep_section(p, i) for i, p in enumerate(x for x in run_dirs if is_sweep(x))]
    run_dirs = [p for p in run_dirs if not is_sweep(p)]
    if sweeps and not run_dirs:
        return _environment().get_template("sweep.html.j2").render(
            title=title or "vsreplay sweep report: " + ", ".join(s["name"] for s in sweeps),
            generated=_now(), svg=Markup, sweeps=sweeps)
    sweep_html = "".join(_environment().get_template("sweep_section.html.j2").render(
        svg=Markup, s=s) for s in sweeps)
    if not run_dirs:
        raise InputError("report: no run folder given; expected one or more run folders "
                         "written by score_dataset")
    from vsreplay.servo.runs import is_servo_run

    servo_dirs = [p for p in run_dirs if is_servo_run(p)]
    run_dirs = [p for p in run_dirs if not is_servo_run(p)]
    servo = _servo_section(servo_dirs, report_dir, progress) if servo_dirs else None
    if not run_dirs:
        return _environment().get_template("servo.html.j2").render(
            title=title or f"vsreplay servo report: {len(servo['runs'])} run" + (
                "s" if len(servo["runs"]) != 1 else ""), generated=_now(), svg=Markup,
            sweep_sections=sweep_html, **servo)
    runs = [load_run(p) for p in run_dirs]
    datasets, order, colors = group_runs(runs)
    versions = sorted({str(r.run.get("metric_spec_version")) for r in runs})
    sections = []
    for i, d in enumerate(datasets):
        if progress is not None:
            progress(len(d.runs))
        thumbs, note = frame_strip(d)
        sections.append({
            "id": f"ds{i}", "label": d.label, "info": d.info, "recording": is_recording(d),
            "protocol": d.runs[0].run.get("protocol", {}),
            "trackers": [{"label": r.label, "color": r.color} for r in d.runs],
            "error_svg": error_figure(d, f"f{i}a"),
            "precision_svg": precision_figure(d, f"f{i}b"),
            "timing_svg": timing_figure(d, f"f{i}c"),
            "thumbs": thumbs, "strip_note": note,
            "all_metrics": _all_metrics(d), "occlusion": _occlusion_table(d),
        })
    run_rows = [{
        "label": r.label, "color": r.color, "tracker": r.tracker, "path": str(r.path),
        "dataset": next(d.label for d in datasets if d.key == r.dataset_key),
        "vsreplay_version": r.run.get("vsreplay_version", MISSING),
    } for r in runs]
    if title is None:
        title = "vsreplay report: " + ", ".join(d.label for d in datasets)
    return _environment().get_template(_TEMPLATE).render(
        title=title, generated=_now(),
        metric_spec_versions=versions, n_runs=len(runs), trackers=order,
        colors=colors, datasets=sections, scorecard=_scorecard(datasets, order),
        runs=run_rows, configs=_configs(runs, datasets),
        truth_visible=TRUTH_VISIBLE, truth_hidden=TRUTH_HIDDEN,
        precision_max=PRECISION_MAX_PX, svg=Markup,
        servo_section=None if servo is None else _environment().get_template(
            "servo_section.html.j2").render(svg=Markup, **servo),
        sweep_sections=sweep_html)


def _now():
    return _dt.datetime.now().astimezone().strftime("%Y-%m-%d %H:%M %Z")


def _sweep_section(path, i):
    from vsreplay.sweeps.run import read_domain, read_sweep

    return sweep_context(read_sweep(path)[0], prefix=f"sw{i}", domain=read_domain(path))


def _servo_section(paths, report_dir=None, progress=None):
    from vsreplay.servo.runs import read_servo_run

    return servo_context([read_servo_run(p) for p in paths], [Path(p) for p in paths],
                         report_dir, progress)


def _environment():
    """The jinja2 environment of the package's templates (autoescaping on)."""
    env = jinja2.Environment(loader=jinja2.PackageLoader("vsreplay.reports", "templates"),
                             autoescape=True, undefined=jinja2.StrictUndefined,
                             trim_blocks=True, lstrip_blocks=True)
    env.filters["pct"] = lambda v: MISSING if v is None else f"{v:.0f} %"
    return env


def write_report(run_dirs, out_html, title=None, progress=None):
    """Write one self-contained HTML report of the run folders ``run_dirs``.

    Parameters
    ----------
    run_dirs : path or sequence of paths
        Run folders written by :func:`vsreplay.replay.scoring.score_dataset`; they may
        be of several trackers and several datasets.
    out_html : path
        The HTML file to write (its folder is created); written atomically.
    title : str, optional
        The page title (default: the datasets' names).
    progress : callable, optional
        Called with the number of run folders whose part is being drawn.

    Returns
    -------
    Path
        ``out_html``.

    Raises
    ------
    InputError
        A folder that is not a run folder, a run.json missing a field, an unwritable
        ``out_html``.
    """
    runs = [run_dirs] if isinstance(run_dirs, str | Path) else list(run_dirs)
    out = Path(out_html)
    check_destination(out, runs, "report")
    # locked from the start: a second report to the same file fails at once, instead of
    # building its own and replacing this one
    with DestinationLock(out, "report"):
        return write_file_atomic(out, build_report(runs, title, out.parent, progress),
                                 inputs=runs, what="report", locked=True)
