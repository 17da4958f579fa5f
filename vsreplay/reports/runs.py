"""The run folders of a report, loaded and grouped by dataset."""

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vsreplay.errors import InputError
from vsreplay.replay.runfolder import read_run
from vsreplay.reports.figures import tracker_colors


@dataclass
class _Run:
    path: Path
    run: dict
    df: object
    contours: np.ndarray | None
    contours_note: str | None
    tracker: str
    dataset_key: tuple
    label: str = ""
    color: str = ""


@dataclass
class _Dataset:
    key: tuple
    label: str
    info: dict
    runs: list = field(default_factory=list)


def _need(run, path, *keys, typ=None):
    """``run[k0][k1]...``; InputError naming ``run.json`` and the field when missing."""
    x = run
    for i, k in enumerate(keys):
        if not isinstance(x, dict) or k not in x:
            where = ".".join(keys[: i + 1])
            raise InputError(f"{path / 'run.json'}: field '{where}' missing")
        x = x[k]
    if typ is not None and not isinstance(x, typ):
        raise InputError(f"{path / 'run.json'}: field '{'.'.join(keys)}': expected "
                         f"{typ.__name__ if isinstance(typ, type) else 'a value'}, found "
                         f"{type(x).__name__}")
    return x


def load_run(path):
    path = Path(path)
    run, df = read_run(path)
    if not isinstance(run, dict):
        raise InputError(f"{path / 'run.json'}: expected a JSON object, found "
                         f"{type(run).__name__}")
    tracker = _need(run, path, "tracker", "name", typ=str)
    ds = _need(run, path, "dataset", typ=dict)
    summary = _need(run, path, "summary", typ=dict)
    for k, v in summary.items():
        if not isinstance(v, dict) or "value" not in v:
            raise InputError(f"{path / 'run.json'}: field 'summary.{k}': expected an object "
                             f"with 'value' and 'unit', found {json.dumps(v)[:60]}")
    for col in ("frame", "event"):
        if col not in df:
            raise InputError(f"{path / 'frames.parquet'}: column {col!r} missing; found "
                             f"{', '.join(map(str, df.columns))}")
    contours, note = None, None
    cpath = path / "contours.npy"
    if cpath.is_file():
        try:
            contours = np.load(cpath, mmap_mode="r", allow_pickle=False)
        except (OSError, ValueError) as e:
            note = f"{cpath}: cannot read: {e}"
        else:
            if contours.ndim != 3 or contours.shape[2] != 2:
                note = f"{cpath}: expected shape (T, N, 2), found {contours.shape}"
                contours = None
    else:
        note = f"{cpath}: missing"
    key = (str(ds.get("path", "")), str(ds.get("manifest_sha256", "")),
           str(ds.get("scenario", "")), str(ds.get("seed", "")))
    return _Run(path, run, df, contours, note, tracker, key)


def group_runs(runs):
    """Datasets in order of first appearance, with labels and tracker labels/colours."""
    datasets = {}
    for r in runs:
        if r.dataset_key not in datasets:
            info = r.run["dataset"]
            datasets[r.dataset_key] = _Dataset(r.dataset_key, "", info)
        datasets[r.dataset_key].runs.append(r)
    labels = {}
    for d in datasets.values():
        base = f"{d.info.get('scenario', '?')} " + (
            "(recording)" if is_recording(d) else f"(seed {d.info.get('seed', '?')})")
        labels[base] = labels.get(base, 0) + 1
        d.label = base if labels[base] == 1 else f"{base} #{labels[base]}"
    # a tracker run twice on one dataset (two configurations): name its folders
    for d in datasets.values():
        names = [r.tracker for r in d.runs]
        for r in d.runs:
            r.label = r.tracker if names.count(r.tracker) == 1 else f"{r.tracker} [{r.path.name}]"
    order = []
    for r in runs:
        if r.label not in order:
            order.append(r.label)
    colors = tracker_colors(order)
    for r in runs:
        r.color = colors[r.label]
    return list(datasets.values()), order, colors


def is_recording(d):
    """Whether the runs of ``d`` were scored on an image folder (a recording: no truth but
    its corner file, no failure check, no re-initialisation)."""
    return d.info.get("kind") == "image folder"
