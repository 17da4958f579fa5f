"""The command line's arguments: one parser function per command."""

import argparse
import os
from pathlib import Path

#: The demo's default scenario and length.
DEFAULT_SCENARIO = "book-clutter-shadows"
DEFAULT_DEMO_FRAMES = 50


def _size(text):
    try:
        w, h = (int(x) for x in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"expected WIDTHxHEIGHT like 640x480, got {text!r}") from None
    return w, h


def _contour_builtins():
    from vsreplay.replay.registry import BUILTINS

    return [n for n, e in BUILTINS.items() if e.capabilities.output != "points"]


def _trackers_file(parser):
    parser.add_argument("--trackers-file", type=Path, metavar="FILE",
                        help="the file defining trax:NAME trackers (default: trackers.toml "
                        "in the working folder, if there is one)")


def add_demo(sub):
    """``vsreplay demo``: the demo: generate, score, servo, report."""
    demo = sub.add_parser("demo", help="the main job on its default: generate the default "
                          "scenario, score the seed tracker and ECC on it, write the report")
    demo.add_argument("--scenario", default=DEFAULT_SCENARIO,
                      help=f"catalogue scenario (default {DEFAULT_SCENARIO})")
    demo.add_argument("--frames", type=int, default=DEFAULT_DEMO_FRAMES,
                      help=f"frames to generate (default {DEFAULT_DEMO_FRAMES})")
    demo.add_argument("--out", type=Path, help="dataset folder (default datasets/out/NAME)")
    demo.add_argument("--runs", type=Path, help="root of the run folders (default: a runs/ "
                      "folder beside the dataset); the demo replaces its own earlier runs")
    demo.add_argument("--force", action="store_true", help="render the dataset again even "
                      "if one from the same spec exists (replaces only a vsreplay dataset)")


def add_score(sub):
    """``vsreplay score``: score trackers on datasets or an image folder."""
    sc = sub.add_parser("score", help="run trackers over datasets and score them")
    sc.add_argument("datasets", type=Path, nargs="*", help="dataset folders")
    sc.add_argument("--tracker", action="append", dest="trackers", metavar="TRACKER",
                    help=f"a tracker, repeatable (default: seed and ecc): built in "
                    f"({', '.join(_contour_builtins())}), an installed plug-in, "
                    f"package.module:Factory or trax:NAME, each with options as "
                    f"NAME?key=value&key=value; 'vsreplay trackers' lists them")
    _trackers_file(sc)
    sc.add_argument("--tracker-timeout", type=float, metavar="SECONDS",
                    help="per-frame time limit of the plug-in and TraX trackers (default "
                    "30 s, or the trackers file's timeout_s): a call past it is a failure")
    sc.add_argument("--out", type=Path, default=Path("runs"), help="root of the run folders")
    sc.add_argument("--images", type=Path, help="score a plain image folder instead")
    sc.add_argument("--init", type=Path, help="initial contour of --images (u v per line; a "
                    "'# kind: polygon|points|bspline' line or --init-kind says how to read "
                    "it)")
    sc.add_argument("--init-kind", choices=["polygon", "points", "bspline"],
                    help="the --init points are polygon vertices, points on a smooth outline "
                    "or B-spline control points (default: the file's '# kind:' line, else "
                    "polygon below 8 points, points from 8)")
    sc.add_argument("--corners", type=Path, help="corner file of --images (8 numbers a line)")
    sc.add_argument("--fps", type=float, default=25.0, help="frame rate of --images")
    sc.add_argument("--external", type=Path, help="score an external tracker's results file "
                    "(corners or homography per line, or a (T, N, 2) .npy of contours)")
    sc.add_argument("--name", default="external", help="name of the --external tracker (a "
                    "plain name: it becomes the run folder's name)")
    sc.add_argument("--force", action="store_true", help="replace existing run folders "
                    "(only vsreplay run folders, once the new ones are complete)")
    sc.add_argument("--record", action="store_true", help="add a rerun recording "
                    "(recording.rrd: frames, true and tracked contours, camera, errors) to "
                    "each dataset run folder")
    sc.add_argument("--results-format", default="auto",
                    choices=["auto", "corners", "homography", "contours", "vot"],
                    help="the --external file's format (default auto: .npy contours; text "
                    "of 8 numbers a line corners, 9 a homography; a VOT results file by its "
                    "special codes and regions)")


def add_trackers(sub):
    """``vsreplay trackers``: list the trackers."""
    tr = sub.add_parser("trackers", help="list every tracker that can be named: built in, "
                        "installed plug-ins, the trackers file's TraX trackers")
    _trackers_file(tr)


def add_report(sub):
    """``vsreplay report``: an HTML report of run and sweep folders."""
    rp = sub.add_parser("report", help="write an HTML report of run folders")
    rp.add_argument("runs", type=Path, nargs="+", help="run folders, or roots holding them")
    rp.add_argument("--out", type=Path, required=True, help="the HTML file to write")


def add_gate(sub):
    """``vsreplay gate``: thresholds on run folders."""
    gt = sub.add_parser("gate", help="check run folders against thresholds (exit 1 on fail)")
    gt.add_argument("runs", type=Path, nargs="+", help="run folders, or roots holding them")
    gt.add_argument("--config", type=Path, required=True,
                    help="TOML thresholds: [metrics.NAME] max/min/max_relative/min_relative")
    gt.add_argument("--baseline", type=Path, help="run folder for the relative thresholds")
    gt.add_argument("--any-baseline", action="store_true", help="allow a baseline of another "
                    "tracker or dataset than the run's")
    gt.add_argument("--junit", type=Path, help="write JUnit XML here")
    gt.add_argument("--markdown", type=Path, help="write a Markdown summary here")


def add_servo(sub):
    """``vsreplay servo``: servo tasks in the kinematic twin."""
    sv = sub.add_parser("servo", help="run servo tasks in the kinematic twin ('servo list': "
                        "laws, robots, sources, noise models, servo scenarios)")
    sv.add_argument("scenarios", nargs="+", metavar="SCENARIO",
                    help="servo scenarios (names from 'servo list', wildcards such as "
                    "'table1-*', '!PATTERN' to drop matches, or SPEC.toml), or a synth "
                    "scenario with --law; 'list' lists what there is")
    sv.add_argument("--law", help="the control law (overrides the spec's)")
    sv.add_argument("--source", help="feature source: truth, noise:MODEL, rendered[:TRACKER] "
                    "(each step rendered and tracked by any tracker 'vsreplay trackers' "
                    "lists, a plug-in or trax:NAME; default seed, dots for point targets), "
                    "or replay:RUN_DIR (the errors of a replay run)")
    _trackers_file(sv)
    sv.add_argument("--robot", help="free, gantry, arm, or a URDF file")
    sv.add_argument("--gain", type=float, help="λ, 1/s")
    sv.add_argument("--dt", type=float, help="control period, s")
    sv.add_argument("--steps", type=int, help="step cap")
    sv.add_argument("--interaction", choices=["current", "desired", "mean"],
                    help="where the interaction matrix is evaluated")
    sv.add_argument("--set", dest="overrides", action="append", default=[],
                    metavar="KEY=VALUE", help="override a servo spec field, e.g. --set "
                    "control.tolerance=1e-6")
    sv.add_argument("--out", type=Path, default=Path("servo-runs"),
                    help="root of the servo run folders, one per scenario (default "
                    "./servo-runs)")
    sv.add_argument("--force", action="store_true", help="replace existing servo run folders")
    sv.add_argument("--quiet", action="store_true", help="no progress bar (rendered sources)")
    sv.add_argument("--record", action="store_true", help="add a rerun recording "
                    "(recording.rrd: camera path and frustum, features, errors, screw, joints, "
                    "rendered frames) and the camera trajectory in TUM format "
                    "(trajectory.tum) to each servo run folder")


def add_sweep(sub):
    """``vsreplay sweep``: sweeps."""
    sw = sub.add_parser("sweep", help="run a sweep: scenarios x axes x seeds x trackers, on "
                        "local processes or a Dask cluster, with statistics")
    sw.add_argument("spec", type=Path, help="the sweep spec (TOML)")
    sw.add_argument("--workers", type=int, default=max(os.cpu_count() or 1, 1),
                    help="local worker processes (default: one per core)")
    sw.add_argument("--scheduler", help="a Dask scheduler address (tcp://host:port): run "
                    "the units on its workers instead (the --out folder on a shared file "
                    "system)")
    sw.add_argument("--out", type=Path, help="the sweep folder (default sweeps/NAME); an "
                    "existing one of the same sweep is resumed")
    sw.add_argument("--dry-run", action="store_true", help="print the plan and its estimated "
                    "cost, run nothing")
    sw.add_argument("--verify", action="store_true", help="check every finished unit of the "
                    "--out folder against its digest, compute nothing (exit 1 if one "
                    "changed or is missing)")
    sw.add_argument("--quiet", action="store_true", help="no progress bar")
    sw.add_argument("--allow-outside-files", action="store_true", help="let the sequences' "
                    "specs read files (a TUM trajectory) outside their own folders")


def add_export(sub):
    """``vsreplay export``: recordings, trajectories, VOT datasets."""
    ex = sub.add_parser("export", help="rerun recordings and TUM trajectories of run "
                        "folders and datasets; 'export vot DATASET ... OUT': a VOT toolkit "
                        "dataset")
    ex.add_argument("paths", type=Path, nargs="+", help="replay run folders, servo run "
                    "folders or dataset folders; or the word vot, dataset folders and the "
                    "VOT dataset folder to write")
    ex.add_argument("--out", type=Path, help="folder to write NAME.rrd (runs) and NAME.tum "
                    "(servo runs, datasets: the camera trajectory) into")
    ex.add_argument("--force", action="store_true", help="replace existing files")


def add_synth(sub):
    """``vsreplay synth``: datasets: generate, validate, inspect."""
    synth = sub.add_parser("synth", help="generate, validate and inspect datasets")
    ss = synth.add_subparsers(dest="synth_command", required=True)
    ss.add_parser("list", help="list the named scenarios")
    g = ss.add_parser("generate", help="render a scenario into a dataset folder")
    g.add_argument("scenario", help="a catalogue name (see 'synth list') or a SPEC.toml path")
    g.add_argument("--frames", type=int, help="frame count (overrides the spec's)")
    g.add_argument("--seed", type=int, help="master seed (overrides the spec's)")
    g.add_argument("--size", type=_size, help="WIDTHxHEIGHT; intrinsics are scaled to match")
    g.add_argument("--out", type=Path, help="dataset folder (default datasets/out/NAME)")
    g.add_argument("--set", dest="overrides", action="append", default=[], metavar="KEY=VALUE",
                   help="override a spec field, e.g. --set clutter.density_per_m2=40")
    g.add_argument("--force", action="store_true", help="replace an existing dataset")
    g.add_argument("--quiet", action="store_true", help="no progress bar")
    g.add_argument("--allow-outside-files", action="store_true", help="let the spec read files "
                   "(a TUM trajectory) outside its own folder")
    v = ss.add_parser("validate", help="re-hash and check a dataset folder")
    v.add_argument("dataset", type=Path, help="a dataset folder")
    i = ss.add_parser("info", help="summarise a dataset (and draw a contact sheet)")
    i.add_argument("dataset", type=Path, help="a dataset folder")
    i.add_argument("--sheet", type=Path, help="write a contact sheet PNG here")
    i.add_argument("--json", action="store_true", help="print the summary as JSON")


def build_parser():
    """The ``vsreplay`` argument parser."""
    p = argparse.ArgumentParser(
        prog="vsreplay", description="Offline dataset-replay evaluator for contour trackers "
        "and visual servoing: generate datasets with exact ground truth, score trackers, "
        "write reports, gate CI. Exit status: 0 success, 1 failed gate, 2 bad input.")
    sub = p.add_subparsers(dest="command", required=True)
    for add in (add_demo, add_score, add_trackers, add_report, add_gate, add_servo, add_sweep,
                add_export, add_synth):
        add(sub)
    return p
