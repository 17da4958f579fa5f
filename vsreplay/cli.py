"""Command line: parse, call one library function, write, map errors to exit codes.

Exit status: 0 success, 1 a failed gate (later issues), 2 bad input (one line
on stderr naming the file, field or frame).
"""

import argparse
import json
import os
import sys
from pathlib import Path

from vsreplay.errors import InputError, VsreplayError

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


def _parser():
    p = argparse.ArgumentParser(
        prog="vsreplay", description="Offline dataset-replay evaluator for contour trackers "
        "and visual servoing: generate datasets with exact ground truth, score trackers, "
        "write reports, gate CI. Exit status: 0 success, 1 failed gate, 2 bad input.")
    sub = p.add_subparsers(dest="command", required=True)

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
    tr = sub.add_parser("trackers", help="list every tracker that can be named: built in, "
                        "installed plug-ins, the trackers file's TraX trackers")
    _trackers_file(tr)
    rp = sub.add_parser("report", help="write an HTML report of run folders")
    rp.add_argument("runs", type=Path, nargs="+", help="run folders, or roots holding them")
    rp.add_argument("--out", type=Path, required=True, help="the HTML file to write")
    gt = sub.add_parser("gate", help="check run folders against thresholds (exit 1 on fail)")
    gt.add_argument("runs", type=Path, nargs="+", help="run folders, or roots holding them")
    gt.add_argument("--config", type=Path, required=True,
                    help="TOML thresholds: [metrics.NAME] max/min/max_relative/min_relative")
    gt.add_argument("--baseline", type=Path, help="run folder for the relative thresholds")
    gt.add_argument("--any-baseline", action="store_true", help="allow a baseline of another "
                    "tracker or dataset than the run's")
    gt.add_argument("--junit", type=Path, help="write JUnit XML here")
    gt.add_argument("--markdown", type=Path, help="write a Markdown summary here")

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

    ex = sub.add_parser("export", help="rerun recordings and TUM trajectories of run "
                        "folders and datasets; 'export vot DATASET ... OUT': a VOT toolkit "
                        "dataset")
    ex.add_argument("paths", type=Path, nargs="+", help="replay run folders, servo run "
                    "folders or dataset folders; or the word vot, dataset folders and the "
                    "VOT dataset folder to write")
    ex.add_argument("--out", type=Path, help="folder to write NAME.rrd (runs) and NAME.tum "
                    "(servo runs, datasets: the camera trajectory) into")
    ex.add_argument("--force", action="store_true", help="replace existing files")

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
    return p


def _print_summary(s):
    width = max(len(k) for k in s)
    for k, v in s.items():
        if isinstance(v, float):
            v = f"{v:.3f}"
        print(f"  {k:<{width}}  {v}")


def _load(args):
    from vsreplay.synth.generate import with_image_size
    from vsreplay.synth.scenarios import load_scenario

    overrides = list(args.overrides)
    if args.frames is not None:
        overrides.append(f"frames={args.frames}")
    if args.seed is not None:
        overrides.append(f"seed={args.seed}")
    spec, path = load_scenario(args.scenario, overrides)
    if args.size is not None:
        spec = with_image_size(spec, *args.size)
    return spec, path


def _generate(spec, path, out, force=False, quiet=False, allow_outside=False):
    from tqdm import tqdm

    from vsreplay.synth.generate import generate
    from vsreplay.synth.scenarios import default_output_root

    out = out or default_output_root() / spec.name
    with tqdm(total=spec.frames, desc=f"generate {spec.name}", unit="frame",
              disable=True if quiet else None, file=sys.stderr, leave=False) as bar:
        return generate(spec, out, base_dir=path.parent, force=force, inputs=[path],
                        progress=lambda n: bar.update(n - bar.n), allow_outside=allow_outside)


def cmd_list(args):
    from vsreplay.synth.scenarios import list_scenarios

    for name, desc, _ in list_scenarios():
        print(f"{name:<24} {desc}")


def cmd_generate(args):
    from vsreplay.dataset import dataset_summary, open_dataset

    spec, path = _load(args)
    out = _generate(spec, path, args.out, force=args.force, quiet=args.quiet,
                    allow_outside=args.allow_outside_files)
    print(f"wrote {out}")
    _print_summary(dataset_summary(open_dataset(out)))


def cmd_validate(args):
    from vsreplay.dataset import open_dataset, validate_dataset

    report = validate_dataset(open_dataset(args.dataset))
    print(f"{args.dataset}: valid ({report['frames']} frames, {report['files']} files hashed, "
          f"{report['images']} images decoded, {report['truth_columns']} truth columns)")


def cmd_info(args):
    from vsreplay.dataset import dataset_summary, open_dataset

    ds = open_dataset(args.dataset)
    s = dataset_summary(ds)
    if args.json:
        print(json.dumps(s, indent=1))
    else:
        print(f"{args.dataset}:")
        _print_summary(s)
    if args.sheet:
        _write_sheet(ds, args.sheet)
        print(f"contact sheet: {args.sheet}")


def _write_sheet(ds, path):
    from vsreplay.dataset import encode_png
    from vsreplay.outputs import check_destination, write_file_atomic
    from vsreplay.synth.sheet import contact_sheet

    if Path(path).suffix.lower() != ".png":
        raise InputError(f"--sheet {path}: expected a .png file name, found "
                         f"{Path(path).suffix or 'no suffix'!r}")
    check_destination(path, [ds.path], "--sheet")
    write_file_atomic(path, encode_png(contact_sheet(ds), 6, "default"), inputs=[ds.path],
                      what="contact sheet")


def cmd_demo(args):
    from vsreplay.dataset import dataset_summary, open_dataset, validate_dataset
    from vsreplay.outputs import digest_problem, record_digest
    from vsreplay.reports.html import write_report
    from vsreplay.synth.scenarios import default_output_root, load_scenario

    spec, path = load_scenario(args.scenario, [f"frames={args.frames}"])
    out = args.out or default_output_root() / spec.name
    changed = _same_dataset(out, spec) and digest_problem(out)
    if not args.force and _same_dataset(out, spec) and not changed:
        print(f"dataset: {out} exists, generated from the same spec, its files as they "
              f"were written (use --force to render it again)")
    else:
        if changed:
            print(f"dataset: {out} rendered again: {changed}")
        out = _generate(spec, path, out, force=args.force or bool(changed))
        record_digest(out)
    ds = open_dataset(out)
    validate_dataset(ds)
    runs_root = out.parent / "runs" if args.runs is None else args.runs
    sheet = out.parent / f"{out.name}-sheet.png"
    _write_sheet(ds, sheet)
    print(f"dataset: {out} (validated)")
    _print_summary(dataset_summary(ds))
    print(f"contact sheet: {sheet}")
    card, run_dirs = _score_all([out], ["seed", "ecc"], runs_root, replace=True, record=True)
    _print_scorecard(card)
    servo_dir = _demo_servo(spec, path, runs_root / "servo")
    report = runs_root / f"{spec.name}-report.html"
    write_report(run_dirs + ([servo_dir] if servo_dir else []), report)
    print(f"report: {report}")


DEMO_SERVO = {"law": "hybrid", "source": "rendered:seed",
              "control": {"gain": 1.0, "tolerance": 2e-3, "converge_steps": 10,
                          "max_steps": 250}}


def _demo_servo(spec, path, root):
    """The demo's rendered servo run: the hybrid law on the scenario's scene, each step
    rendered and tracked by the seed tracker, from the trajectory's first pose to its
    desired one; None (said) when the scenario's trajectory has no such ends."""
    from tqdm import tqdm

    from vsreplay.servo.runs import run_to_folder
    from vsreplay.servo.spec import parse_servo_spec

    if spec.trajectory.kind not in ("geodesic", "keyframes"):
        print(f"servo: skipped (scenario '{spec.name}' has a '{spec.trajectory.kind}' "
              f"trajectory, no initial and desired poses)")
        return None
    sspec = parse_servo_spec({"name": f"{spec.name}-hybrid-rendered", "scenario": str(path),
                              "description": "vsreplay demo: the hybrid law (Li, Chaumette "
                              "& Tahri) on the demo scene, every step rendered and tracked",
                              **DEMO_SERVO}, "the demo's servo run")
    out = root / sspec.name
    with tqdm(total=sspec.control.max_steps, desc=f"servo {sspec.name}", unit="step",
              disable=None, file=sys.stderr, leave=False) as bar:
        result, summary, _ = run_to_folder(sspec, path.parent, out, replace=True,
                                           progress=bar.update,
                                           before_commit=_servo_recorder(out, True))
    _print_servo(sspec, result, summary, out)
    return out


def _same_dataset(out, spec):
    """Whether ``out`` is a dataset generated from exactly ``spec`` with the package
    versions installed now (the same bytes a new generation would write)."""
    from vsreplay.dataset import is_dataset, open_dataset
    from vsreplay.synth.generate import generator_packages

    if not is_dataset(out):
        return False
    m = open_dataset(out).manifest
    return m["spec"] == spec.resolved() and \
        m["generator"].get("packages") == generator_packages()


def _score_all(datasets, trackers, out_root, *, external=None, replace=False, record=False,
               trackers_file=None, timeout_s=None):
    """Score ``trackers`` (and an external results file ``(path, name, format)`` on the
    first dataset) into ``out_root/<dataset folder>/<tracker>``; every destination is
    checked before any work, so a refusal leaves everything as it was."""
    from tqdm import tqdm

    from vsreplay.dataset import open_dataset, validate_dataset
    from vsreplay.outputs import check_destination
    from vsreplay.replay.scoring import (
        check_run_destination,
        check_scorable,
        score_dataset,
        score_external,
        write_scorecard,
    )

    entries = _resolve_trackers(trackers, trackers_file, timeout_s)  # bad names fail first
    labels = _run_labels(datasets)
    inputs = [*datasets] + ([external[0]] if external else [])
    check_destination(out_root, inputs, "--out")
    jobs = [(path, label, entry) for path, label in zip(datasets, labels, strict=True)
            for entry in entries]
    if external:
        jobs.insert(0, (datasets[0], labels[0], None))
    for _, label, entry in jobs:
        name = external[1] if entry is None else entry.label
        check_run_destination(out_root / label / name, inputs, replace)
    opened = {path: open_dataset(path) for path in datasets}
    for ds in opened.values():
        check_scorable(ds)
    _say_if_compiling(entries)
    run_dirs, validated = [], set()
    for path, label, entry in jobs:
        ds = opened[path]
        out = out_root / label / (external[1] if entry is None else entry.label)
        if path not in validated:
            validate_dataset(ds)
            validated.add(path)
        if entry is None:
            score_external(ds, external[0], external[1], out, replace=replace,
                           fmt=external[2])
        else:
            with tqdm(total=ds.n_frames, desc=f"score {entry.label} on {label}", disable=None,
                      unit="frame", file=sys.stderr, leave=False) as bar:
                score_dataset(ds, entry, out, progress=lambda n: bar.update(n - bar.n),
                              replace=replace, before_commit=_replay_recorder(ds, out, record))
        run_dirs.append(out)
    return write_scorecard(out_root, run_dirs, inputs=inputs), run_dirs


def _resolve_trackers(names, trackers_file=None, timeout_s=None):
    """The registry entries of ``names``; two that would share a run folder are refused."""
    from vsreplay.replay.registry import resolve

    if timeout_s is not None and not (0 < timeout_s <= 86400):
        raise InputError(f"--tracker-timeout {timeout_s}: expected seconds in (0, 86400]")
    entries, seen = [], {}
    for name in names:
        entry = resolve(name, trackers_file, timeout_s=timeout_s)
        if entry.label in seen:
            raise InputError(f"--tracker {name!r}: its runs would share the folder "
                             f"'{entry.label}' with --tracker {seen[entry.label]!r}")
        seen[entry.label] = name
        entries.append(entry)
    return entries


def _replay_recorder(ds, out, record):
    """None, or the hook that adds ``recording.rrd`` to a replay run folder being written."""
    if not record:
        return None

    def hook(folder):
        from vsreplay.reports.recording import record_replay_run

        record_replay_run(folder, folder / "recording.rrd", ds.path, check=False,
                          name=Path(out).name, validate=False)
    return hook


def _servo_recorder(out, record):
    """None, or the hook that adds ``recording.rrd`` and ``trajectory.tum`` to a servo run
    folder being written."""
    if not record:
        return None

    def hook(folder):
        from vsreplay.reports.exports import servo_tum
        from vsreplay.reports.recording import record_servo_run

        frames = folder / "frames" if (folder / "frames" / "manifest.json").is_file() else None
        record_servo_run(folder, folder / "recording.rrd", frames, check=False,
                         name=Path(out).name, validate=False)
        servo_tum(folder, folder / "trajectory.tum", into_run=True)
    return hook


def _say_if_compiling(entries):
    from vsreplay.replay.scoring import kernels_cached

    if any(e.name == "seed" for e in entries) and not kernels_cached():
        print("vsreplay: compiling the seed tracker's kernels (first run only, about 10 s)",
              file=sys.stderr)


def _run_labels(datasets):
    """The run folder of each dataset: its folder's name (the same whatever else is
    scored, in this call or another); InputError when two datasets share one."""
    from vsreplay.outputs import single_component

    seen = {}
    for path in datasets:
        label = single_component(Path(path).resolve().name, f"dataset folder name of {path}:")
        if label in seen:
            raise InputError(f"{path}: its runs would go to the same folder '{label}' as "
                             f"those of {seen[label]}; rename one, or score them with "
                             f"different --out")
        seen[label] = path
    return list(seen)


_SCORECARD_COLUMNS = [("contour_error_mean_px", "contour", "px", ".3f"),
                      ("corner_rms_mean_px", "corner RMS", "px", ".3f"),
                      ("precision_at_2px", "P@2", "%", ".1%"),
                      ("failures_per_100_frames", "failures", "/100 frames", ".2f"),
                      ("time_median_ms", "median step", "ms", ".2f")]


def _print_scorecard(card):
    """The scorecard as aligned columns with units; "—" where a metric has no value."""
    rows = [(Path(r["path"]).parent.name, r["tracker"], r["summary"]) for r in card["runs"]]
    rows += [("(pooled)", name, s) for name, s in card["pooled"].items()]

    def cell(v, fmt):
        if v is None or (isinstance(v, float) and v != v):
            return "—"
        return format(v, fmt).replace("%", "") if fmt.endswith("%") else format(v, fmt)

    table = [[d, t, *(cell(s.get(k), f) for k, _, _, f in _SCORECARD_COLUMNS)]
             for d, t, s in rows]
    heads = ["dataset", "tracker", *(h for _, h, _, _ in _SCORECARD_COLUMNS)]
    units = ["", "", *(f"({u})" for _, _, u, _ in _SCORECARD_COLUMNS)]
    widths = [max(len(x) for x in col) for col in zip(heads, units, *table, strict=True)]

    def line(cells):
        return "  ".join(c.ljust(w) if i < 2 else c.rjust(w)
                         for i, (c, w) in enumerate(zip(cells, widths, strict=True))).rstrip()
    print(line(heads))
    print(line(units))
    for r in table:
        print(line(r))


def cmd_score(args):
    from vsreplay.dataset import ImageFolder
    from vsreplay.outputs import check_destination, single_component
    from vsreplay.replay.scoring import (
        check_run_destination,
        read_init_contour,
        score_images,
        write_scorecard,
    )

    trackers = args.trackers or ["seed", "ecc"]
    if args.images is not None:
        entries = _resolve_trackers(trackers, args.trackers_file, args.tracker_timeout)
        if args.init is None:
            raise InputError("--images needs --init CONTOUR.txt (one 'u v' line per point)")
        label = single_component(args.images.resolve().name,
                                 f"folder name of --images {args.images}:")
        inputs = [p for p in (args.images, args.init, args.corners) if p is not None]
        check_destination(args.out, inputs, "--out")
        folder = ImageFolder(args.images, corners=args.corners, fps=args.fps)
        contour = read_init_contour(args.init, args.init_kind, size=folder.size)
        for entry in entries:
            check_run_destination(args.out / label / entry.label, inputs, args.force)
        _say_if_compiling(entries)
        outs = []
        for entry in entries:
            out = args.out / label / entry.label
            score_images(folder, contour, entry, out, fps=args.fps, replace=args.force,
                         inputs=inputs)
            outs.append(out)
        _print_image_runs(outs)
        write_scorecard(args.out, outs, inputs=inputs)
        print(f"runs: {args.out} (scorecard.json)")
        return
    if not args.datasets:
        raise InputError("score: give dataset folders, or --images DIR --init CONTOUR.txt")
    external = None
    if args.external is not None:
        if len(args.datasets) != 1:
            raise InputError(f"--external: give exactly one dataset, found "
                             f"{len(args.datasets)}")
        name = single_component(args.name, "--name")
        trackers = args.trackers or []
        if name in [e.label for e in _resolve_trackers(trackers, args.trackers_file)]:
            raise InputError(f"--name {name!r}: also given as --tracker; the runs would share "
                             f"one folder, choose another --name")
        external = (args.external, name, args.results_format)
    card, _ = _score_all(args.datasets, trackers, args.out, external=external,
                         replace=args.force, record=args.record,
                         trackers_file=args.trackers_file, timeout_s=args.tracker_timeout)
    _print_scorecard(card)
    print(f"runs: {args.out} (scorecard.json)")


def cmd_sweep(args):
    from tqdm import tqdm

    from vsreplay.sweeps.run import check_sweep_destination, estimate, plan_sweep, run_sweep
    from vsreplay.sweeps.spec import load_sweep_spec

    if args.workers < 1:
        raise InputError(f"--workers: expected at least 1, found {args.workers}")
    spec, base = load_sweep_spec(args.spec)
    from vsreplay.outputs import single_component

    out = args.out or Path("sweeps") / single_component(spec.name, "sweep name")
    if args.verify:
        return _verify_sweep(spec, base, out, args.allow_outside_files)
    jobs = plan_sweep(spec, base, args.allow_outside_files)
    check_sweep_destination(out, spec, [args.spec])
    plan = estimate(jobs)
    print(f"sweep {spec.name}: {plan['sequences']} sequences ({plan['frames']} frames), "
          f"{plan['render_units']} render, {plan['score_units']} score and "
          f"{plan['servo_units']} servo units; estimated "
          f"{plan['estimated_render_s'] / 60:.1f} min of rendering and "
          f"{plan['estimated_track_s'] / 60:.1f} min of tracking (one core's time; divide by "
          f"the workers), before reuse")
    if args.dry_run:
        for j in jobs:
            labels = ", ".join(f"{k}={v}" for k, v in j["labels"].items())
            print(f"  {j['render_key']}  seed {j['seed']}  {labels}  -> "
                  f"{', '.join([*j['trackers'], *(s['law'] for s in j['servo'])])}")
        if args.scheduler:
            _print_workers(args.scheduler, jobs, out)
        return
    with tqdm(total=len(jobs), desc=f"sweep {spec.name}", unit="sequence",
              disable=True if args.quiet else None, file=sys.stderr) as bar:
        doc = run_sweep(spec, base, out, workers=args.workers, scheduler=args.scheduler,
                        progress=lambda rows: bar.update(1), inputs=[args.spec],
                        allow_outside=args.allow_outside_files)
    c = doc["counts"]
    print(f"sweep {spec.name}: {c.get('computed', 0)} computed, {c.get('reused', 0)} reused, "
          f"{c.get('failed', 0)} failed units in {doc['wall_time_s']:.1f} s -> {out}")
    if c.get("recomputed"):
        n = c["recomputed"]
        print(f"  recomputed {n} unit{'s' if n != 1 else ''} whose files changed:")
        for r in doc.get("recomputed", [])[:5]:
            print(f"    {r['unit']} {r['sequence']} {r['tracker']}: {r['message']}")
    for f in doc["failures"][:5]:
        print(f"  failed: {f['sequence']} {f['unit']} {f['tracker']}: {f['message']}")


def _export_vot(args):
    from vsreplay.reports.vot_export import export_vot

    if args.out is not None or len(args.paths) < 3:
        raise InputError("export vot: expected 'vsreplay export vot DATASET ... OUT' (the "
                         "VOT dataset folder to write last, no --out)")
    *datasets, out = args.paths[1:]
    for name, frames in export_vot(datasets, out, replace=args.force):
        print(f"vot {name}: {frames} frames -> {out / name}")
    print(f"VOT dataset: {out} (list.txt)")


def _verify_sweep(spec, base, out, allow_outside):
    """``sweep --verify``: each unit against its digest; exit 1 if any is not as written."""
    from vsreplay.sweeps.run import verify_sweep

    if not out.is_dir():
        raise InputError(f"sweep folder {out}: does not exist; nothing to verify")
    results = verify_sweep(spec, base, out, allow_outside)
    bad = [(kind, key, p) for kind, key, p in results if p is not None]
    print(f"sweep {spec.name}: {len(results) - len(bad)} of {len(results)} units as they "
          f"were written")
    for kind, key, problem in bad:
        print(f"  {kind} {key}: {problem}")
    return 1 if bad else 0


def _print_workers(address, jobs, out):
    """The workers the scheduler sees and whether each can run this sweep."""
    from vsreplay.sweeps.run import cluster_workers, connect

    client = connect(address)
    try:
        root = (out / "units") if (out / ".vsreplay-sweep").is_file() else None
        workers = cluster_workers(client, jobs[0]["versions"] if jobs else None, root)
    finally:
        client.close()
    print(f"the scheduler sees {len(workers)} worker{'s' if len(workers) != 1 else ''}:")
    for name, addr, problem in workers:
        if root is None and problem and problem.startswith("does not see"):
            problem = None  # (no sweep folder yet: the run checks it)
        print(f"  {name}  {addr}  {problem or 'ready'}")


def cmd_export(args):
    if str(args.paths[0]) == "vot":
        return _export_vot(args)
    if args.out is None:
        raise InputError("export: --out DIR is required (or 'export vot DATASET ... OUT')")
    from vsreplay.reports.exports import export_files

    for kind, path, target in export_files(args.paths, args.out, replace=args.force):
        print(f"{kind} {path} -> {target}")


def _runs_and_sweeps(paths):
    """Sweep folders as they are, and the run folders given or below the other paths."""
    from vsreplay.replay.scoring import find_runs
    from vsreplay.sweeps.run import is_sweep

    sweeps = [p for p in paths if is_sweep(p)]
    others = [p for p in paths if not is_sweep(p)]
    return (find_runs(others) if others else []), sweeps


def _print_image_runs(outs):
    """A recording's runs: frames, frames reported lost, the longest lost spell, the
    median step time."""
    from vsreplay.replay.scoring import lost_summary, read_run

    loaded = [read_run(out) for out in outs]
    summaries = [lost_summary(df) for _, df in loaded]
    corners = any(s["corner_rms_mean_px"] is not None for s in summaries)
    width = max(10, *(len(run["tracker"]["name"]) + 2 for run, _ in loaded))
    print(f"{'tracker':<{width}}{'frames':>8}{'lost':>8}{'longest lost':>14}"
          f"{'median step':>13}" + (f"{'corner RMS':>12}" if corners else ""))
    print(f"{'':<{width}}{'':>8}{'(frames)':>8}{'(frames)':>14}{'(ms)':>13}"
          + (f"{'(px)':>12}" if corners else ""))
    for (run, _), s in zip(loaded, summaries, strict=True):
        step = "—" if s["median_step_ms"] is None else f"{s['median_step_ms']:.2f}"
        corner = "" if not corners else "—".rjust(12) if s["corner_rms_mean_px"] is None \
            else f"{s['corner_rms_mean_px']:12.3f}"
        print(f"{run['tracker']['name']:<{width}}{s['frames']:>8}{s['frames_lost']:>8}"
              f"{s['longest_lost_spell']:>14}{step:>13}{corner}")


def cmd_report(args):
    from tqdm import tqdm

    from vsreplay.reports.html import write_report

    runs, sweeps = _runs_and_sweeps(args.runs)
    with tqdm(total=len(runs), desc=f"report {args.out.name}", unit="run", disable=None,
              file=sys.stderr, leave=False) as bar:
        write_report([*runs, *sweeps], args.out, progress=bar.update)
    what = [f"{len(runs)} runs"] if runs else []
    what += [f"{len(sweeps)} sweep" + ("s" if len(sweeps) != 1 else "")] if sweeps else []
    print(f"report: {args.out} ({', '.join(what)})")


def cmd_gate(args):
    from vsreplay.outputs import check_destination
    from vsreplay.reports.gate import load_gate_config, run_gate, write_junit, write_markdown

    found, sweeps = _runs_and_sweeps(args.runs)
    runs = [*found, *sweeps]
    inputs = [*runs, args.config] + ([args.baseline] if args.baseline else [])
    outs = [(p, w) for p, w in ((args.junit, "--junit"), (args.markdown, "--markdown")) if p]
    for p, what in outs:
        check_destination(p, inputs, what)
    if len(outs) == 2 and outs[0][0].resolve() == outs[1][0].resolve():
        raise InputError(f"--junit and --markdown: both are {args.junit}; give two files")
    config = load_gate_config(args.config)
    result = run_gate(runs, config, baseline_dir=args.baseline, any_baseline=args.any_baseline)
    if args.junit:
        write_junit(result, args.junit, inputs)
    if args.markdown:
        write_markdown(result, args.markdown, inputs)
    from vsreplay.reports.gate import format_text

    print(format_text(result))
    return result.exit_code


def cmd_servo(args):
    if args.scenarios == ["list"]:
        return _servo_list()
    from vsreplay.outputs import check_destination, single_component
    from vsreplay.servo.runs import prepare, run_to_folder
    from vsreplay.servo.spec import load_servo_spec

    specs = []
    for name in _expand_servo_names(args.scenarios):
        overrides = list(args.overrides)
        for flag, key in ((args.source, "source"), (args.robot, "robot")):
            if flag is not None:
                overrides.append(f"{key}={json.dumps(flag)}")
        for flag, key in ((args.gain, "control.gain"), (args.dt, "control.dt_s"),
                          (args.steps, "control.max_steps")):
            if flag is not None:
                overrides.append(f"{key}={flag!r}")
        if args.interaction:
            overrides.append(f"control.interaction={json.dumps(args.interaction)}")
        if args.trackers_file is not None:
            overrides.append(f"trackers_file={json.dumps(str(args.trackers_file.resolve()))}")
        spec, base = load_servo_spec(name, overrides, law=args.law)
        label = single_component(spec.name, "servo scenario name")
        prepare(spec, base)  # every bad input fails before any run
        specs.append((spec, base, args.out / label))
    from vsreplay.servo.runs import replay_run_dir

    check_destination(args.out, [replay_run_dir(sp.source) for sp, *_ in specs
                                 if sp.source.startswith("replay:")], "--out")
    names = [out.name for *_, out in specs]
    if len(set(names)) != len(names):
        raise InputError(f"servo: two scenarios share the name {names}; their runs would share "
                         f"a folder")
    from tqdm import tqdm

    for spec, base, out in specs:
        quiet = args.quiet or not spec.source.startswith("rendered")
        with tqdm(total=spec.control.max_steps, desc=f"servo {spec.name}", unit="step",
                  disable=True if quiet else None, file=sys.stderr, leave=False) as bar:
            result, summary, _ = run_to_folder(spec, base, out, replace=args.force,
                                               progress=bar.update,
                                               before_commit=_servo_recorder(out, args.record))
        _print_servo(spec, result, summary, out)
    print(f"servo runs: {args.out} ({len(specs)} run folder{'s' if len(specs) != 1 else ''}"
          f"; vsreplay report {args.out} --out REPORT.html draws them)")


def _expand_servo_names(names):
    """Names with shell wildcards (``table1-*``) matched against the servo catalogue; a
    name ``!PATTERN`` drops what it matches from those before it (``'!*-rendered'``)."""
    import fnmatch

    from vsreplay.servo.catalogue import list_servo_scenarios

    known = [n for n, _, _ in list_servo_scenarios()]
    out = []
    for name in names:
        if name.startswith("!"):
            dropped = [n for n in out if fnmatch.fnmatch(n, name[1:])]
            if not dropped:
                raise InputError(f"servo scenario pattern {name!r}: drops none of "
                                 f"{', '.join(out) or 'the names before it'}")
            out = [n for n in out if n not in dropped]
            continue
        if any(c in name for c in "*?[") and not Path(name).exists():
            hits = fnmatch.filter(known, name)
            if not hits:
                raise InputError(f"servo scenario pattern {name!r}: matches none of "
                                 f"{', '.join(known)}")
            out += hits
        else:
            out.append(name)
    return out


def _print_servo(spec, result, summary, out):
    def fmt(v, f):
        return "—" if v is None else format(v, f)
    when = (f"converged at step {summary['steps_to_converge']} ({result.steps} steps run)"
            if summary.get("steps_to_converge") is not None
            else f"{result.stop_reason} after {result.steps} steps")
    print(f"{spec.name}: {spec.law}, {when} "
          f"(final error {fmt(summary['final_position_error_mm'], '.3g')} mm, "
          f"{fmt(summary['final_orientation_error_deg'], '.3g')} deg; path ratio "
          f"{fmt(summary['path_length_ratio'], '.3f')}; min border margin "
          f"{fmt(summary['min_border_margin_px'], '.1f')} px) -> {out}")


def _servo_list():
    """The laws, robots, sources, noise models and servo scenarios, from plain data (no
    numerics imported: it answers at once)."""
    from vsreplay.servo.catalogue import (
        LAW_INFO,
        NOISE_MODELS,
        ROBOTS,
        SOURCES,
        list_servo_scenarios,
    )

    print("laws:")
    for name, (needs, desc, ref, _, _) in sorted(LAW_INFO.items()):
        print(f"  {name:<12} needs {needs:<7} {desc} [{ref}]")
    print("robots:")
    print(f"  {'free':<12} a free-flying camera (the screw applied exactly on SE(3))")
    for name, desc in ROBOTS.items():
        print(f"  {name:<12} {desc}")
    print("  FILE.urdf    your own robot")
    print("sources:")
    for name, desc in SOURCES.items():
        print(f"  {name:<20} {desc}")
    print("noise models:")
    for name, desc in NOISE_MODELS.items():
        print(f"  {name:<12} {desc}")
    print("servo scenarios:")
    for name, desc, _ in list_servo_scenarios():
        print(f"  {name:<24} {desc}")


def cmd_trackers(args):
    from vsreplay.replay.registry import OUTPUTS, list_trackers

    entries = list_trackers(args.trackers_file)
    width = max(len(e.name) for e in entries)
    for e in entries:
        print(f"{e.name:<{width}}  {e.capabilities.summary():<32}  {e.origin}")
        if e.description:
            print(f"{'':<{width}}  {e.description}")
    print("\noutputs: " + "; ".join(f"{k}: {v}" for k, v in OUTPUTS.items()))
    print("also: package.module:Factory (a Python factory), trax:NAME (a trackers file's), "
          "any with options NAME?key=value&key=value (see docs/trackers.md)")


_COMMANDS = {"demo": cmd_demo, "trackers": cmd_trackers, "score": cmd_score,
             "report": cmd_report, "gate": cmd_gate,
             "servo": cmd_servo, "export": cmd_export, "sweep": cmd_sweep,
             "list": cmd_list, "generate": cmd_generate,
             "validate": cmd_validate, "info": cmd_info}


def main(argv=None):
    """Entry point of the ``vsreplay`` command; returns the exit status."""
    args = _parser().parse_args(argv)
    from vsreplay.outputs import interrupt_on_sigterm, interrupted

    interrupt_on_sigterm()  # clean up partial output on kill -TERM
    name = args.synth_command if args.command == "synth" else args.command
    try:
        rc = _COMMANDS[name](args)
    except KeyboardInterrupt:
        print("vsreplay: interrupted", file=sys.stderr)
        return 130
    except BaseException as e:
        if interrupted():  # what the interruption broke on its way out
            print("vsreplay: interrupted", file=sys.stderr)
            return 130
        if isinstance(e, VsreplayError):
            print(f"vsreplay: error: {e}", file=sys.stderr)
            return 2
        raise
    return rc or 0


if __name__ == "__main__":
    sys.exit(main())
