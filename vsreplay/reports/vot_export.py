"""Datasets as a VOT toolkit dataset: one sequence folder per dataset and ``list.txt``.

Each sequence holds ``color/00000001.png ...`` (the dataset's own PNG frames, copied byte
for byte; VOT numbers frames from 1), ``groundtruth.txt`` (the true region per frame: the
four corners of a quadrilateral target, else the contour's samples, as a polygon
``x1,y1,...,xn,yn`` in VOT's pixel convention, :mod:`vsreplay.dataset.vot`, at full
precision), ``occlusion.tag`` (1 where an occluder hides part of the target) and
``out_of_view.tag`` (1 where part of it is outside the image), one line per frame, and the
``sequence`` metadata file.
"""

from pathlib import Path

import numpy as np

from vsreplay.dataset import open_dataset, validate_dataset, vot
from vsreplay.errors import InputError
from vsreplay.outputs import AtomicDir, replace_if, single_component

MARKER = ".vsreplay-vot"


def is_vot_export(path):
    """Whether ``path`` is a VOT dataset folder written by vsreplay."""
    path = Path(path)
    return path.is_dir() and not path.is_symlink() and (path / MARKER).is_file()


def true_regions(ds):
    """The region of every frame (T, n, 2) px: a quadrilateral's four corners, else the
    contour's samples."""
    truth = ds.truth()
    if "corner0_u" in truth.columns:
        cols = [f"corner{i}_{c}" for i in range(4) for c in "uv"]
        return truth[cols].to_numpy(dtype=np.float64).reshape(-1, 4, 2)
    uv, _ = ds.contours()
    return np.array(uv, dtype=np.float64)


def frame_tags(ds):
    """Per-frame tags (T,) bool: ``occlusion`` (a sample hidden by an occluder),
    ``out_of_view`` (a sample outside the image)."""
    truth = ds.truth()
    return {"occlusion": truth["occluded_fraction"].to_numpy() > 0,
            "out_of_view": truth["inview_fraction"].to_numpy() < 1}


def _write_sequence(ds, folder, name):
    def frames():
        for k in range(ds.n_frames):
            yield k, ds.frame_path(k).read_bytes()

    return vot.write_sequence(folder / name, name, frames(), true_regions(ds), frame_tags(ds),
                              ds.fps, (ds.camera.width, ds.camera.height))


def export_vot(dataset_paths, out_dir, *, replace=False):
    """Write ``out_dir`` as a VOT dataset of the given datasets (each validated first),
    whole or not at all.

    Returns
    -------
    list of (str, int)
        Each sequence's name and frame count.
    """
    datasets = []
    for path in dataset_paths:
        ds = open_dataset(path)
        validate_dataset(ds)
        if ds.stereo is not None:
            raise InputError(f"{path}: a stereo dataset; a VOT sequence has one colour "
                             f"channel (export the left camera's frames is not supported)")
        datasets.append(ds)
    names = [single_component(Path(ds.path).resolve().name, f"folder name of {ds.path}:")
             for ds in datasets]
    if len(set(names)) != len(names):
        raise InputError(f"export vot: two datasets share the folder name {names}; their "
                         f"sequences would collide")
    out = []
    with AtomicDir(out_dir, inputs=[ds.path for ds in datasets],
                   replace=replace_if(replace, is_vot_export, "VOT dataset folder"),
                   what="VOT dataset folder", exists_hint="use --force to replace it") as tmp:
        for ds, name in zip(datasets, names, strict=True):
            out.append((name, _write_sequence(ds, tmp.tmp, name)))
        (tmp.tmp / "list.txt").write_text("".join(f"{n}\n" for n in names))
        (tmp.tmp / MARKER).write_text("a VOT dataset written by vsreplay export vot\n")
        tmp.commit()
    return out


def read_vot_groundtruth(sequence_dir):
    """The regions of a sequence's ``groundtruth.txt`` (T, n, 2) in vsreplay px (a
    polygon per line; the tests' round trip)."""
    rows = []
    path = Path(sequence_dir) / "groundtruth.txt"
    for i, line in enumerate(vot.read_lines(path), start=1):
        kind, value = vot.parse_region(line, f"{path}:{i}")
        rows.append(vot.from_vot_px(vot.region_points(kind, value)))
    return np.stack(rows)

